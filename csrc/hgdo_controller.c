/*
 * hgdo_controller.c - parameter presets and validation, and the composite per-tick step that
 * schedules HGDO1 + SMC1 (outer) and HGDO2 + reference filter + SMC2 + mixer (inner) in the
 * fixed order of SPEC 6.
 */
#include <stddef.h>

#include "hgdo_modules.h"

/* Magnitudes beyond these are treated as corrupt input, like NaN: no valid flight state has
   them, and keeping every value in range keeps every product finite in float32. */
#define HGDO_LIMIT_POSITION_M 1.0e4f
#define HGDO_LIMIT_VELOCITY_MPS 1.0e3f
#define HGDO_LIMIT_ACCEL_MPS2 1.0e4f
#define HGDO_LIMIT_ANGLE_RAD 100.0f
#define HGDO_LIMIT_RATE_RADPS 1.0e3f
#define HGDO_LIMIT_THRUST_N 1.0e3f

static void hgdo_fill3(float v[3], float x, float y, float z)
{
    v[0] = x;
    v[1] = y;
    v[2] = z;
}

int32_t hgdo_params_preset(hgdo_params_t *p, int32_t preset)
{
    if (p == 0) {
        return HGDO_ERR_NULL;
    }
    if (preset != HGDO_PRESET_PAPER && preset != HGDO_PRESET_CRAZYFLIE) {
        return HGDO_ERR_PARAM;
    }
    /* Shared: the Crazyflie 2.1 airframe and firmware limits (platform_defaults_cf2.h). */
    p->gravity_mps2 = 9.81f;
    p->arm_length_m = 0.046f;
    p->thrust_to_torque_m = 0.0069929f;
    p->motor_thrust_max_n = 0.12f;
    p->motor_thrust_min_n = 0.0f;
    p->thrust_min_n = 0.0f;
    p->thrust_max_n = 0.48f;
    p->plus_thrust_coeff = 2.88e-8f;
    p->plus_torque_coeff = 7.24e-10f;
    p->plus_arm_m = 0.092f;
    p->uz_min_mps2 = 0.3f * 9.81f;
    p->tilt_max_rad = 30.0f * (HGDO_PI_F / 180.0f);
    p->ref_wn_radps = 40.0f;
    p->observer = HGDO_OBSERVER_HGDO;
    p->discretisation = HGDO_DISC_EXACT;
    p->mixer = HGDO_MIXER_X;
    p->tick_rate_hz = 1000;
    p->outer_rate_hz = 100;
    p->inner_rate_hz = 500;
    p->fault_hold_ticks = 50;
    if (preset == HGDO_PRESET_PAPER) {
        /* Table 1 with the signs resolved (SPEC 7); mu is not given in the paper: 1. */
        p->mass_kg = 0.028f;
        hgdo_fill3(p->inertia_kgm2, 1.4e-5f, 1.4e-5f, 2.17e-5f);
        hgdo_fill3(p->lambda1, 0.3580f, 0.5058f, 0.3405f);
        hgdo_fill3(p->k1, 5.2608f, 5.0176f, 5.4351f);
        hgdo_fill3(p->gain_l1, 2.6304f, 2.5088f, 2.7176f);
        hgdo_fill3(p->mu1, 1.0f, 1.0f, 1.0f);
        hgdo_fill3(p->lambda2, 0.3580f, 0.5058f, 0.3405f);
        hgdo_fill3(p->k2, 8.0568f, 13.6547f, 1.8914f);
        hgdo_fill3(p->gain_l2, 4.0284f, 6.8274f, 0.9457f);
        hgdo_fill3(p->mu2, 1.0f, 1.0f, 1.0f);
        p->eps1 = 0.01f;
        p->eps2 = 0.01f;
        p->dhat1_limit_mps2 = 0.0f;
        p->dhat2_limit_radps2 = 0.0f;
        p->motor_tau_s = 0.0f;
    } else {
        /* Firmware constants; roll/pitch inertia 1.2 x Foerster 2015 (centres J_law/J_plant
           over +-30 %); gains tuned over the envelope of issue 13 (motor lag 20-150 ms, mass
           +-20 %, inertia and kappa +-30 %, Dryden, lab sensing) by tools/tune_crazyflie.py
           --envelope (docs/tuning.md). PD equivalents, K = k/mu + L: roll/pitch (3, 4), yaw
           (4, 5), x/y (1.5, 2), z (4, 5); the observer's motor model 130 ms. */
        p->mass_kg = 0.029f;
        hgdo_fill3(p->inertia_kgm2, 19.886052e-6f, 19.986722e-6f, 29.261652e-6f);
        hgdo_fill3(p->lambda1, 1.5f, 1.5f, 4.0f);
        hgdo_fill3(p->k1, 0.4f, 0.4f, 0.4f);
        hgdo_fill3(p->gain_l1, 1.2f, 1.2f, 4.2f);
        hgdo_fill3(p->mu1, 0.5f, 0.5f, 0.5f);
        hgdo_fill3(p->lambda2, 3.0f, 3.0f, 4.0f);
        hgdo_fill3(p->k2, 1.6f, 1.6f, 2.0f);
        hgdo_fill3(p->gain_l2, 2.4f, 2.4f, 3.0f);
        hgdo_fill3(p->mu2, 1.0f, 1.0f, 1.0f);
        p->eps1 = 0.04f;
        p->eps2 = 0.01f;
        p->dhat1_limit_mps2 = 0.5f * 9.81f;
        p->dhat2_limit_radps2 = 200.0f;
        p->motor_tau_s = 0.13f;
        p->motor_thrust_min_n = 0.0128f; /* THRUST_MIN of platform_defaults_cf2.h */
    }
    return HGDO_OK;
}

/* A message under construction: appends truncate, the text is always NUL-terminated. */
typedef struct {
    char *text;
    uint32_t size;
    uint32_t length;
} hgdo_msg_t;

static void hgdo_msg_add(hgdo_msg_t *msg, const char *part)
{
    if (msg->text == 0 || msg->size == 0u) {
        return;
    }
    for (const char *ch = part; *ch != '\0' && msg->length + 1u < msg->size; ch++) {
        msg->text[msg->length++] = *ch;
    }
    msg->text[msg->length] = '\0';
}

/* x as "d.dde+XX" (3 significant digits), "0", "nan", "inf", "-inf", in float32 arithmetic
   (no printf: it would promote to double on the target); for messages only. */
static void hgdo_msg_add_float(hgdo_msg_t *msg, float x)
{
    if (x != x) {
        hgdo_msg_add(msg, "nan");
        return;
    }
    if (x < 0.0f) {
        hgdo_msg_add(msg, "-");
        x = -x;
    }
    if (x > 3.4028235e38f) {
        hgdo_msg_add(msg, "inf");
        return;
    }
    if (x == 0.0f) {
        hgdo_msg_add(msg, "0");
        return;
    }
    int32_t exponent = 0;
    while (x >= 10.0f) {
        x *= 0.1f;
        exponent++;
    }
    while (x < 1.0f) {
        x *= 10.0f;
        exponent--;
    }
    int32_t digits = (int32_t)(x * 100.0f + 0.5f); /* 100 .. 1000 */
    if (digits >= 1000) {
        digits /= 10;
        exponent++;
    }
    char buf[12];
    uint32_t e = (uint32_t)(exponent < 0 ? -exponent : exponent);
    buf[0] = (char)('0' + digits / 100);
    buf[1] = '.';
    buf[2] = (char)('0' + (digits / 10) % 10);
    buf[3] = (char)('0' + digits % 10);
    buf[4] = 'e';
    buf[5] = exponent < 0 ? '-' : '+';
    buf[6] = (char)('0' + e / 10u);
    buf[7] = (char)('0' + e % 10u);
    buf[8] = '\0';
    hgdo_msg_add(msg, buf);
}

/* Writes "field: reason" into message, truncated and always NUL-terminated. */
static int32_t hgdo_reject(char *message, uint32_t size, const char *field, const char *reason)
{
    hgdo_msg_t msg = {message, size, 0u};
    hgdo_msg_add(&msg, field);
    hgdo_msg_add(&msg, ": ");
    hgdo_msg_add(&msg, reason);
    return HGDO_ERR_PARAM;
}

/*
 * Plausible range of every float parameter for a Crazyflie-class vehicle (5 g .. 1 kg); the
 * header gives the same range beside each field, python/hgdo/params.py (PARAM_RANGES) mirrors
 * it and tests/test_params_properties.py checks that the two agree. A value outside its range
 * (NaN, Inf and denormals included: every range starts at 0 or at a normal number) is
 * rejected; zero_ok admits an exact 0 below lo (0 = "off" for limits and the motor model).
 * The bounds keep every derived coefficient and every product in the step finite in float32.
 */
typedef struct {
    const char *name;
    uint32_t offset;   /* of the first element in hgdo_params_t */
    uint32_t count;    /* 1 or 3 */
    float lo, hi;      /* lo <= x <= hi */
    int32_t zero_ok;   /* an exact 0 is also accepted */
    const char *range; /* the range as text, for the message */
} hgdo_param_range_t;

#define HGDO_RANGE(field, count, lo, hi, zero_ok, text)                                        \
    {#field, (uint32_t)offsetof(hgdo_params_t, field), count, lo, hi, zero_ok, text}

static const hgdo_param_range_t hgdo_param_ranges[] = {
    HGDO_RANGE(mass_kg, 1u, 0.005f, 1.0f, 0, "[0.005, 1] kg"),
    HGDO_RANGE(inertia_kgm2, 3u, 1.0e-7f, 1.0e-2f, 0, "[1e-7, 1e-2] kg m^2"),
    HGDO_RANGE(gravity_mps2, 1u, 1.0f, 20.0f, 0, "[1, 20] m/s^2"),
    HGDO_RANGE(arm_length_m, 1u, 0.01f, 0.5f, 0, "[0.01, 0.5] m"),
    HGDO_RANGE(thrust_to_torque_m, 1u, 1.0e-4f, 0.1f, 0, "[1e-4, 0.1] m"),
    HGDO_RANGE(motor_thrust_max_n, 1u, 0.01f, 20.0f, 0, "[0.01, 20] N"),
    HGDO_RANGE(motor_thrust_min_n, 1u, 0.0f, 20.0f, 0, "[0, 20] N"),
    HGDO_RANGE(thrust_min_n, 1u, 0.0f, 80.0f, 0, "[0, 80] N"),
    HGDO_RANGE(thrust_max_n, 1u, 0.01f, 80.0f, 0, "[0.01, 80] N"),
    HGDO_RANGE(plus_thrust_coeff, 1u, 1.0e-11f, 1.0e-5f, 0, "[1e-11, 1e-5] N s^2"),
    HGDO_RANGE(plus_torque_coeff, 1u, 1.0e-13f, 1.0e-6f, 0, "[1e-13, 1e-6] N m s^2"),
    HGDO_RANGE(plus_arm_m, 1u, 0.01f, 0.5f, 0, "[0.01, 0.5] m"),
    HGDO_RANGE(lambda1, 3u, 1.0e-3f, 1.0e3f, 0, "[1e-3, 1e3] 1/s"),
    HGDO_RANGE(k1, 3u, 0.0f, 1.0e3f, 0, "[0, 1e3] m/s^2"),
    HGDO_RANGE(gain_l1, 3u, 0.0f, 1.0e3f, 0, "[0, 1e3] 1/s"),
    HGDO_RANGE(mu1, 3u, 1.0e-3f, 1.0e3f, 0, "[1e-3, 1e3] m/s"),
    HGDO_RANGE(lambda2, 3u, 1.0e-3f, 1.0e3f, 0, "[1e-3, 1e3] 1/s"),
    HGDO_RANGE(k2, 3u, 0.0f, 1.0e4f, 0, "[0, 1e4] rad/s^2"),
    HGDO_RANGE(gain_l2, 3u, 0.0f, 1.0e3f, 0, "[0, 1e3] 1/s"),
    HGDO_RANGE(mu2, 3u, 1.0e-3f, 1.0e3f, 0, "[1e-3, 1e3] rad/s"),
    HGDO_RANGE(uz_min_mps2, 1u, 0.01f, 50.0f, 0, "[0.01, 50] m/s^2"),
    HGDO_RANGE(tilt_max_rad, 1u, 0.01f, 1.4f, 0, "[0.01, 1.4] rad"),
    HGDO_RANGE(ref_wn_radps, 1u, 0.1f, 1.0e4f, 0, "[0.1, 1e4] rad/s"),
    HGDO_RANGE(eps1, 1u, 1.0e-4f, 10.0f, 0, "[1e-4, 10] s"),
    HGDO_RANGE(eps2, 1u, 1.0e-4f, 10.0f, 0, "[1e-4, 10] s"),
    HGDO_RANGE(dhat1_limit_mps2, 1u, 1.0e-3f, 1.0e4f, 1, "0 (no clamp) or [1e-3, 1e4] m/s^2"),
    HGDO_RANGE(dhat2_limit_radps2, 1u, 1.0e-3f, 1.0e5f, 1,
               "0 (no clamp) or [1e-3, 1e5] rad/s^2"),
    HGDO_RANGE(motor_tau_s, 1u, 1.0e-4f, 1.0f, 1, "0 (off) or [1e-4, 1] s"),
};

/* The first element of the float fields of the table outside its range, or -1. */
static int32_t hgdo_check_ranges(const hgdo_params_t *p, hgdo_msg_t *msg)
{
    const unsigned char *base = (const unsigned char *)p;
    const uint32_t n = (uint32_t)(sizeof hgdo_param_ranges / sizeof hgdo_param_ranges[0]);
    for (uint32_t k = 0u; k < n; k++) {
        const hgdo_param_range_t *r = &hgdo_param_ranges[k];
        const float *v = (const float *)(const void *)(base + r->offset);
        for (uint32_t i = 0u; i < r->count; i++) {
            float x = v[i];
            /* false for NaN; +-Inf fall outside every range, denormals are rejected too */
            int denormal = x != 0.0f && fabsf(x) < 1.17549435e-38f;
            int ok = ((x >= r->lo && x <= r->hi) || (r->zero_ok && x == 0.0f)) && !denormal;
            if (!ok) {
                hgdo_msg_add(msg, r->name);
                hgdo_msg_add(msg, ": ");
                if (r->count > 1u) {
                    static const char *const element[3] = {"element 0 ", "element 1 ",
                                                           "element 2 "};
                    hgdo_msg_add(msg, element[i]);
                }
                hgdo_msg_add(msg, "must be ");
                hgdo_msg_add(msg, r->zero_ok ? "" : "in ");
                hgdo_msg_add(msg, r->range);
                hgdo_msg_add(msg, ", got ");
                hgdo_msg_add_float(msg, x);
                hgdo_msg_add(msg, denormal ? " (a denormal)" : "");
                return HGDO_ERR_PARAM;
            }
        }
    }
    return HGDO_OK;
}

/* Every one of n floats finite (|x| <= FLT_MAX; false for NaN). */
static int hgdo_all_finite(const float *v, uint32_t n)
{
    for (uint32_t i = 0u; i < n; i++) {
        if (!hgdo_is_finite(v[i])) {
            return 0;
        }
    }
    return 1;
}

static int32_t hgdo_derive(const hgdo_params_t *p, hgdo_derived_t *d);

#define HGDO_REQUIRE(cond, field, reason)                                                      \
    do {                                                                                       \
        if (!(cond)) {                                                                         \
            return hgdo_reject(message, message_size, field, reason);                         \
        }                                                                                      \
    } while (0)

/* Derive the coefficients of p into d and check them, each named by the parameter it comes
   from: finite, and the observer poles inside the unit circle. */
static int32_t hgdo_check_derived(const hgdo_params_t *p, char *message, uint32_t message_size,
                                  hgdo_derived_t *derived)
{
    const hgdo_derived_t *d = derived;
    int32_t status = hgdo_derive(p, derived);
    HGDO_REQUIRE(status == HGDO_OK, "eps1", "observer or reference filter coefficients invalid");
    const uint32_t obs_floats = (uint32_t)((sizeof d->obs1 - offsetof(hgdo_observer_coef_t, a)) /
                                           sizeof(float));
    HGDO_REQUIRE(hgdo_all_finite(&d->obs1.a, obs_floats) && d->obs1.a > -1.0f && d->obs1.a < 1.0f,
                 "eps1", "derived observer coefficients not finite or the pole unstable");
    HGDO_REQUIRE(hgdo_all_finite(&d->obs2.a, obs_floats) && d->obs2.a > -1.0f && d->obs2.a < 1.0f,
                 "eps2", "derived observer coefficients not finite or the pole unstable");
    HGDO_REQUIRE(hgdo_all_finite(&d->ref.phi11, 6u), "ref_wn_radps",
                 "derived reference filter coefficients (wn^2, exp(-wn dt)) not finite");
    HGDO_REQUIRE(hgdo_all_finite(d->inv_inertia, 3u) && hgdo_all_finite(d->f2_coef, 3u),
                 "inertia_kgm2", "derived 1/J or inertia ratios not finite");
    HGDO_REQUIRE(hgdo_all_finite(d->inv_mu1, 3u), "mu1", "derived 1/mu1 not finite");
    HGDO_REQUIRE(hgdo_all_finite(d->inv_mu2, 3u), "mu2", "derived 1/mu2 not finite");
    HGDO_REQUIRE(hgdo_is_finite(d->tan_tilt_max) && d->tan_tilt_max > 0.0f, "tilt_max_rad",
                 "derived tan(tilt_max) not finite and > 0");
    HGDO_REQUIRE(hgdo_is_finite(d->inv_4arm), "arm_length_m", "derived 1/(4a) not finite");
    HGDO_REQUIRE(hgdo_is_finite(d->inv_4kappa), "thrust_to_torque_m",
                 "derived 1/(4 kappa) not finite");
    HGDO_REQUIRE(hgdo_is_finite(d->inv_motor_thrust_max), "motor_thrust_max_n",
                 "derived 1/motor_thrust_max not finite");
    HGDO_REQUIRE(hgdo_is_finite(d->plus_collective_gain) && hgdo_is_finite(d->plus_arm_gain) &&
                     hgdo_is_finite(d->plus_yaw_gain) && hgdo_is_finite(d->plus_kq_over_kt),
                 "plus_thrust_coeff", "derived '+' mixer gains not finite");
    HGDO_REQUIRE(d->lag_end >= 0.0f && d->lag_end < 1.0f && d->lag_mean >= 0.0f &&
                     d->lag_mean <= 1.0f,
                 "motor_tau_s", "derived motor-model weights outside [0, 1]");
    return HGDO_OK;
}

/* hgdo_params_check, leaving the derived coefficients of a valid p in derived. */
static int32_t hgdo_validate(const hgdo_params_t *p, char *message, uint32_t message_size,
                             hgdo_derived_t *derived)
{
    if (p == 0) {
        return hgdo_reject(message, message_size, "params", "NULL pointer");
    }
    hgdo_msg_t msg = {message, message_size, 0u};
    if (hgdo_check_ranges(p, &msg) != HGDO_OK) {
        return HGDO_ERR_PARAM;
    }
    HGDO_REQUIRE(p->motor_thrust_min_n < p->motor_thrust_max_n, "motor_thrust_min_n",
                 "must be finite, >= 0 and < motor_thrust_max_n");
    HGDO_REQUIRE(p->thrust_max_n > p->thrust_min_n, "thrust_max_n",
                 "must be finite and > thrust_min_n");
    HGDO_REQUIRE(p->thrust_max_n <= 4.0f * p->motor_thrust_max_n, "thrust_max_n",
                 "must be <= 4 * motor_thrust_max_n");
    HGDO_REQUIRE(p->observer >= HGDO_OBSERVER_OFF && p->observer <= HGDO_OBSERVER_ESO,
                 "observer", "unknown observer (0 off, 1 hgdo, 2 ude, 3 ude_paper, 4 eso)");
    HGDO_REQUIRE(p->discretisation == HGDO_DISC_EXACT || p->discretisation == HGDO_DISC_EULER,
                 "discretisation", "unknown discretisation (0 exact, 1 euler)");
    HGDO_REQUIRE(p->mixer == HGDO_MIXER_X || p->mixer == HGDO_MIXER_PLUS_PAPER, "mixer",
                 "unknown mixer (0 x, 1 plus_paper)");
    HGDO_REQUIRE(p->tick_rate_hz > 0 && p->tick_rate_hz <= 100000, "tick_rate_hz",
                 "must be in 1..100000 (dt must be > 0)");
    HGDO_REQUIRE(p->outer_rate_hz > 0 && p->tick_rate_hz % p->outer_rate_hz == 0,
                 "outer_rate_hz", "must be > 0 (dt > 0) and divide tick_rate_hz");
    HGDO_REQUIRE(p->inner_rate_hz > 0 && p->tick_rate_hz % p->inner_rate_hz == 0,
                 "inner_rate_hz", "must be > 0 (dt > 0) and divide tick_rate_hz");
    HGDO_REQUIRE(p->inner_rate_hz % p->outer_rate_hz == 0, "outer_rate_hz",
                 "must divide inner_rate_hz (outer ticks fall on inner ticks)");
    HGDO_REQUIRE(p->fault_hold_ticks >= 0 && p->fault_hold_ticks <= p->tick_rate_hz,
                 "fault_hold_ticks", "must be in 0..tick_rate_hz (a hold of at most 1 s)");
    if (p->discretisation == HGDO_DISC_EULER) {
        /* Forward Euler pole 1 - dt/eps leaves the unit circle at dt/eps >= 2. */
        float dt_outer = 1.0f / (float)p->outer_rate_hz;
        float dt_inner = 1.0f / (float)p->inner_rate_hz;
        HGDO_REQUIRE(dt_outer < 2.0f * p->eps1, "eps1", "Euler needs eps1 > dt_outer/2");
        HGDO_REQUIRE(dt_inner < 2.0f * p->eps2, "eps2", "Euler needs eps2 > dt_inner/2");
    }
    if (hgdo_check_derived(p, message, message_size, derived) != HGDO_OK) {
        return HGDO_ERR_PARAM;
    }
    if (message != 0 && message_size > 0u) {
        message[0] = '\0';
    }
    return HGDO_OK;
}

int32_t hgdo_params_check(const hgdo_params_t *p, char *message, uint32_t message_size)
{
    hgdo_derived_t derived;
    return hgdo_validate(p, message, message_size, &derived);
}

/* Derived coefficients from range-checked parameters. */
static int32_t hgdo_derive(const hgdo_params_t *p, hgdo_derived_t *d)
{
    float dt_outer = 1.0f / (float)p->outer_rate_hz;
    float dt_inner = 1.0f / (float)p->inner_rate_hz;
    int32_t status = hgdo_observer_coef(&d->obs1, p->observer, p->eps1, dt_outer,
                                        p->discretisation);
    if (status == HGDO_OK) {
        status = hgdo_observer_coef(&d->obs2, p->observer, p->eps2, dt_inner,
                                    p->discretisation);
    }
    if (status == HGDO_OK) {
        status = hgdo_ref_coef(&d->ref, p->ref_wn_radps, dt_inner);
    }
    if (status != HGDO_OK) {
        return status;
    }
    const float *j = p->inertia_kgm2;
    for (int i = 0; i < 3; i++) {
        d->inv_inertia[i] = 1.0f / j[i];
        d->inv_mu1[i] = 1.0f / p->mu1[i];
        d->inv_mu2[i] = 1.0f / p->mu2[i];
    }
    d->f2_coef[0] = (j[1] - j[2]) / j[0];
    d->f2_coef[1] = (j[2] - j[0]) / j[1];
    d->f2_coef[2] = (j[0] - j[1]) / j[2];
    d->tan_tilt_max = tanf(p->tilt_max_rad);
    d->mix_arm = p->arm_length_m * 0.707106781186548f;
    d->inv_4arm = 1.0f / (4.0f * d->mix_arm);
    d->inv_4kappa = 1.0f / (4.0f * p->thrust_to_torque_m);
    d->inv_motor_thrust_max = 1.0f / p->motor_thrust_max_n;
    d->plus_collective_gain = 1.0f / (4.0f * p->plus_thrust_coeff);
    d->plus_arm_gain = 1.0f / (2.0f * p->plus_arm_m * p->plus_thrust_coeff);
    d->plus_yaw_gain = 1.0f / (4.0f * p->plus_torque_coeff);
    d->plus_kq_over_kt = p->plus_torque_coeff / p->plus_thrust_coeff;
    if (p->motor_tau_s > 0.0f) {
        /* Motor model y' = (u - y)/tau with u held over one inner step: the end value is
           u + (y - u) exp(-dt/tau); its mean over the step is u + (y - u) tau/dt (1 - e). */
        float ratio = dt_inner / p->motor_tau_s;
        d->lag_end = expf(-ratio);
        d->lag_mean = -expm1f(-ratio) / ratio;
    } else {
        d->lag_end = 0.0f;
        d->lag_mean = 0.0f;
    }
    d->ticks_per_outer = p->tick_rate_hz / p->outer_rate_hz;
    d->ticks_per_inner = p->tick_rate_hz / p->inner_rate_hz;
    /* per-tick constants of the step, the same bits as computed there: 2 wn is exact */
    d->ref_two_wn = 2.0f * d->ref.wn;
    d->dhat1_law_bits = hgdo_magnitude_bits(p->dhat1_limit_mps2);
    d->dhat2_law_bits = hgdo_magnitude_bits(p->dhat2_limit_radps2);
    return HGDO_OK;
}

/* Every integrating state to its start value: observers, reference filter, held commands,
   motor model, the applied-acceleration sum. The held output and the fault count are kept. */
static void hgdo_restart(hgdo_controller_t *c)
{
    hgdo_observer_reset(&c->obs1);
    hgdo_observer_reset(&c->obs2);
    for (int i = 0; i < 3; i++) {
        c->ref.value[i] = 0.0f;
        c->ref.rate[i] = 0.0f;
        c->eta_cmd_rad[i] = 0.0f;
        c->applied_torque_nm[i] = 0.0f;
        c->model_torque_nm[i] = 0.0f;
        c->accel_sum_mps2[i] = 0.0f;
    }
    c->ref.initialised = 0;
    c->thrust_cmd_n = 0.0f;
    c->have_outer_cmd = 0;
    c->applied_thrust_n = 0.0f;
    c->model_thrust_n = 0.0f;
    c->model_initialised = 0;
    c->accel_count = 0;
}

/* The held output (motors and wrench) to zero. */
static void hgdo_clear_held(hgdo_controller_t *c)
{
    for (int i = 0; i < 4; i++) {
        c->last_motor[i] = 0.0f;
    }
    c->held_thrust_n = 0.0f;
    c->held_thrust_cmd_n = 0.0f;
    for (int i = 0; i < 3; i++) {
        c->held_torque_nm[i] = 0.0f;
        c->held_torque_cmd_nm[i] = 0.0f;
    }
}

void hgdo_reset(hgdo_controller_t *c)
{
    if (c == 0) {
        return;
    }
    hgdo_restart(c);
    hgdo_clear_held(c);
    c->fault_ticks = 0;
}

/* Sum of every mutable float of the state: finite iff each one is (a NaN or Inf carries
   through the sum; a finite sum beyond FLT_MAX, i.e. a state near 1e38, counts as broken). */
static float hgdo_state_sum(const hgdo_controller_t *c)
{
    const hgdo_observer_t *o[2] = {&c->obs1, &c->obs2};
    float sum = c->thrust_cmd_n + c->applied_thrust_n + c->model_thrust_n + c->held_thrust_n +
                c->held_thrust_cmd_n;
    for (int k = 0; k < 2; k++) {
        for (int i = 0; i < 3; i++) {
            sum += o[k]->dhat[i] + o[k]->x_prev[i] + o[k]->aux[i] + o[k]->dhat_rate[i];
        }
    }
    for (int i = 0; i < 3; i++) {
        sum += c->ref.value[i] + c->ref.rate[i] + c->eta_cmd_rad[i] + c->applied_torque_nm[i] +
               c->model_torque_nm[i] + c->accel_sum_mps2[i] + c->held_torque_nm[i] +
               c->held_torque_cmd_nm[i];
    }
    for (int i = 0; i < 4; i++) {
        sum += c->last_motor[i];
    }
    return sum;
}

int32_t hgdo_state_finite(const hgdo_controller_t *c)
{
    return c != 0 && hgdo_is_finite(hgdo_state_sum(c));
}

/*
 * An observer that changes kind or time constant in flight starts its new state from the
 * current estimate at the last sample, so the estimate is continuous (no kick): the HGDO's
 * state is (dhat, x_prev) itself; the UDE's z = x - eps dhat; the ESO's x estimate = x,
 * d' = 0 (kept when it stays an ESO).
 */
static void hgdo_observer_carry_over(hgdo_observer_t *o, const hgdo_observer_coef_t *old_k,
                                     const hgdo_observer_coef_t *new_k)
{
    if (!o->initialised) {
        return;
    }
    int32_t kind = new_k->kind;
    int same_eso = kind == HGDO_OBSERVER_ESO && old_k->kind == HGDO_OBSERVER_ESO;
    for (int i = 0; i < 3; i++) {
        if (kind == HGDO_OBSERVER_UDE || kind == HGDO_OBSERVER_UDE_PAPER) {
            o->aux[i] = o->x_prev[i] - new_k->eps * o->dhat[i];
            o->dhat_rate[i] = 0.0f;
        } else if (kind == HGDO_OBSERVER_ESO) {
            o->aux[i] = o->x_prev[i];
            o->dhat_rate[i] = same_eso ? o->dhat_rate[i] : 0.0f;
        } else {
            o->aux[i] = 0.0f;
            o->dhat_rate[i] = 0.0f;
        }
    }
}

/* Validate p and derive its coefficients into derived; HGDO_OK or the error. */
static int32_t hgdo_prepare(const hgdo_controller_t *c, const hgdo_params_t *p,
                            hgdo_derived_t *derived)
{
    if (c == 0 || p == 0) {
        return HGDO_ERR_NULL;
    }
    return hgdo_validate(p, 0, 0u, derived);
}

int32_t hgdo_set_params(hgdo_controller_t *c, const hgdo_params_t *p)
{
    hgdo_derived_t derived;
    int32_t status = hgdo_prepare(c, p, &derived);
    if (status != HGDO_OK) {
        return status;
    }
    hgdo_observer_carry_over(&c->obs1, &c->derived.obs1, &derived.obs1);
    hgdo_observer_carry_over(&c->obs2, &c->derived.obs2, &derived.obs2);
    c->params = *p;
    c->derived = derived;
    if (!hgdo_state_finite(c)) {
        /* cannot happen with the step's own checks; a state written from outside is cleaned */
        hgdo_reset(c);
    }
    return HGDO_OK;
}

int32_t hgdo_init(hgdo_controller_t *c, const hgdo_params_t *p)
{
    hgdo_derived_t derived;
    int32_t status = hgdo_prepare(c, p, &derived);
    if (status != HGDO_OK) {
        return status;
    }
    c->params = *p;
    c->derived = derived;
    hgdo_reset(c);
    return HGDO_OK;
}

/* hgdo_vec_within on magnitude bits (hgdo_magnitude_bits): exact, and no FPU compare. */
HGDO_INLINE int hgdo_vec_within_bits(const float v[3], uint32_t limit_bits)
{
    return hgdo_magnitude_bits(v[0]) <= limit_bits && hgdo_magnitude_bits(v[1]) <= limit_bits &&
           hgdo_magnitude_bits(v[2]) <= limit_bits;
}

/*
 * What a tick reads (hgdo_step_reads): in position mode, with no fault pending and an attitude
 * command held, a tick where neither loop is due reads only the mode, and an inner-only tick
 * the mode and the attitude measurement (eta, gyro: H(eta), HGDO2, SMC2, b(eta)); every other
 * tick reads every field. Outer ticks fall on inner ticks (the rates divide each other).
 */
uint32_t hgdo_step_reads(const hgdo_controller_t *c, int32_t mode, uint32_t tick)
{
    return (c == 0) ? HGDO_READS_ALL : hgdo_reads_of(c, mode, tick);
}

/* Range/finiteness check of the gyro. An inner-only tick reads the attitude measurement
   (eta, gyro) and checks the gyro with this, eta in the inner tick (hgdo_trig_of_within, the
   same |eta| <= HGDO_LIMIT_ANGLE_RAD), both before it writes anything. */
HGDO_INLINE int hgdo_gyro_valid(const hgdo_measurement_t *m)
{
    return hgdo_vec_within_bits(m->gyro_radps, hgdo_magnitude_bits(HGDO_LIMIT_RATE_RADPS));
}

/* Range/finiteness check of the attitude measurement. */
HGDO_INLINE int hgdo_attitude_inputs_valid(const hgdo_measurement_t *m)
{
    return hgdo_vec_within_bits(m->eta_rad, hgdo_magnitude_bits(HGDO_LIMIT_ANGLE_RAD)) &&
           hgdo_gyro_valid(m);
}

/* Range/finiteness check of every field; false for any NaN or Inf. Every field is compared
   as |x| <= limit exactly (hgdo_within), on the bit patterns. */
static int hgdo_inputs_valid(const hgdo_measurement_t *m, const hgdo_setpoint_t *sp)
{
    const uint32_t position = hgdo_magnitude_bits(HGDO_LIMIT_POSITION_M);
    const uint32_t velocity = hgdo_magnitude_bits(HGDO_LIMIT_VELOCITY_MPS);
    const uint32_t accel = hgdo_magnitude_bits(HGDO_LIMIT_ACCEL_MPS2);
    const uint32_t angle = hgdo_magnitude_bits(HGDO_LIMIT_ANGLE_RAD);
    const uint32_t thrust = hgdo_magnitude_bits(HGDO_LIMIT_THRUST_N);
    return hgdo_vec_within_bits(m->position_m, position) &&
           hgdo_vec_within_bits(m->velocity_mps, velocity) && hgdo_attitude_inputs_valid(m) &&
           (sp->mode == HGDO_MODE_OFF || sp->mode == HGDO_MODE_POSITION ||
            sp->mode == HGDO_MODE_ATTITUDE) &&
           hgdo_vec_within_bits(sp->position_m, position) &&
           hgdo_vec_within_bits(sp->velocity_mps, velocity) &&
           hgdo_vec_within_bits(sp->acceleration_mps2, accel) &&
           hgdo_magnitude_bits(sp->yaw_rad) <= angle &&
           hgdo_vec_within_bits(sp->eta_rad, angle) && hgdo_magnitude_bits(sp->thrust_n) <= thrust;
}

/* One field of the input check: name, offset in its struct, element count, limit. */
typedef struct {
    const char *name;
    uint32_t offset;
    uint32_t count;
    float limit;
    const char *limit_text;
} hgdo_input_field_t;

#define HGDO_INPUT_FIELD(type, prefix, field, count, limit, text)                               \
    {prefix #field, (uint32_t)offsetof(type, field), count, limit, text}

static const hgdo_input_field_t hgdo_measurement_fields[] = {
    HGDO_INPUT_FIELD(hgdo_measurement_t, "measurement.", position_m, 3u, HGDO_LIMIT_POSITION_M,
                     "1e4"),
    HGDO_INPUT_FIELD(hgdo_measurement_t, "measurement.", velocity_mps, 3u,
                     HGDO_LIMIT_VELOCITY_MPS, "1e3"),
    HGDO_INPUT_FIELD(hgdo_measurement_t, "measurement.", eta_rad, 3u, HGDO_LIMIT_ANGLE_RAD,
                     "100"),
    HGDO_INPUT_FIELD(hgdo_measurement_t, "measurement.", gyro_radps, 3u, HGDO_LIMIT_RATE_RADPS,
                     "1e3"),
};

static const hgdo_input_field_t hgdo_setpoint_fields[] = {
    HGDO_INPUT_FIELD(hgdo_setpoint_t, "setpoint.", position_m, 3u, HGDO_LIMIT_POSITION_M, "1e4"),
    HGDO_INPUT_FIELD(hgdo_setpoint_t, "setpoint.", velocity_mps, 3u, HGDO_LIMIT_VELOCITY_MPS,
                     "1e3"),
    HGDO_INPUT_FIELD(hgdo_setpoint_t, "setpoint.", acceleration_mps2, 3u, HGDO_LIMIT_ACCEL_MPS2,
                     "1e4"),
    HGDO_INPUT_FIELD(hgdo_setpoint_t, "setpoint.", yaw_rad, 1u, HGDO_LIMIT_ANGLE_RAD, "100"),
    HGDO_INPUT_FIELD(hgdo_setpoint_t, "setpoint.", eta_rad, 3u, HGDO_LIMIT_ANGLE_RAD, "100"),
    HGDO_INPUT_FIELD(hgdo_setpoint_t, "setpoint.", thrust_n, 1u, HGDO_LIMIT_THRUST_N, "1e3"),
};

/* The first field of a table outside its limit: message "name[i]: |x| > limit limit". */
static int32_t hgdo_check_fields(const void *record, const hgdo_input_field_t *fields,
                                 uint32_t n, hgdo_msg_t *msg)
{
    const unsigned char *base = (const unsigned char *)record;
    for (uint32_t k = 0u; k < n; k++) {
        const float *v = (const float *)(const void *)(base + fields[k].offset);
        for (uint32_t i = 0u; i < fields[k].count; i++) {
            if (!hgdo_within(v[i], fields[k].limit)) {
                static const char *const index[3] = {"[0]", "[1]", "[2]"};
                hgdo_msg_add(msg, fields[k].name);
                hgdo_msg_add(msg, fields[k].count > 1u ? index[i] : "");
                if (v[i] != v[i]) {
                    hgdo_msg_add(msg, ": nan (not a number)");
                } else {
                    hgdo_msg_add(msg, ": |");
                    hgdo_msg_add_float(msg, fabsf(v[i]));
                    hgdo_msg_add(msg, "| > ");
                    hgdo_msg_add(msg, fields[k].limit_text);
                    hgdo_msg_add(msg, " limit");
                }
                return HGDO_ERR_INPUT;
            }
        }
    }
    return HGDO_OK;
}

/* The attitude measurement's rows of hgdo_measurement_fields (eta_rad, gyro_radps). */
#define HGDO_ATTITUDE_FIELDS_FIRST 2u
#define HGDO_ATTITUDE_FIELDS_COUNT 2u

int32_t hgdo_input_check_reads(const hgdo_measurement_t *m, const hgdo_setpoint_t *sp,
                               uint32_t reads, char *message, uint32_t message_size)
{
    hgdo_msg_t msg = {message, message_size, 0u};
    hgdo_msg_add(&msg, "");
    if (m == 0 || sp == 0) {
        hgdo_msg_add(&msg, m == 0 ? "measurement: NULL pointer" : "setpoint: NULL pointer");
        return HGDO_ERR_NULL;
    }
    const uint32_t n_meas =
        (uint32_t)(sizeof hgdo_measurement_fields / sizeof hgdo_measurement_fields[0]);
    const uint32_t n_sp = (uint32_t)(sizeof hgdo_setpoint_fields / sizeof hgdo_setpoint_fields[0]);
    int32_t status = HGDO_OK;
    if (reads == HGDO_READS_ATTITUDE) {
        status = hgdo_check_fields(m, hgdo_measurement_fields + HGDO_ATTITUDE_FIELDS_FIRST,
                                   HGDO_ATTITUDE_FIELDS_COUNT, &msg);
    } else if (reads != HGDO_READS_MODE) {
        status = hgdo_check_fields(m, hgdo_measurement_fields, n_meas, &msg);
    }
    if (status != HGDO_OK) {
        return HGDO_ERR_INPUT;
    }
    if (sp->mode != HGDO_MODE_OFF && sp->mode != HGDO_MODE_POSITION &&
        sp->mode != HGDO_MODE_ATTITUDE) {
        char code[12];
        uint32_t v = (uint32_t)(sp->mode < 0 ? -(int64_t)sp->mode : sp->mode), n = 0u;
        char digits[12];
        do {
            digits[n++] = (char)('0' + v % 10u);
            v /= 10u;
        } while (v > 0u);
        uint32_t len = 0u;
        if (sp->mode < 0) {
            code[len++] = '-';
        }
        while (n > 0u) {
            code[len++] = digits[--n];
        }
        code[len] = '\0';
        hgdo_msg_add(&msg, "setpoint.mode: unknown mode ");
        hgdo_msg_add(&msg, code);
        hgdo_msg_add(&msg, " (0 off, 1 position, 2 attitude)");
        return HGDO_ERR_INPUT;
    }
    if (reads == HGDO_READS_ATTITUDE || reads == HGDO_READS_MODE) {
        return HGDO_OK;
    }
    return hgdo_check_fields(sp, hgdo_setpoint_fields, n_sp, &msg);
}

int32_t hgdo_input_check(const hgdo_measurement_t *m, const hgdo_setpoint_t *sp, char *message,
                         uint32_t message_size)
{
    return hgdo_input_check_reads(m, sp, HGDO_READS_ALL, message, message_size);
}

/* What the law uses without an observer. */
static const float hgdo_zero3[3] = {0.0f, 0.0f, 0.0f};

/* dhat clamped to [-limit, limit] into clamped (at least one element is outside). */
static uint32_t hgdo_law_clamp(const float dhat[3], float limit, float clamped[3])
{
    uint32_t flags = 0u;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        float v = dhat[i];
        if (v > limit || v < -limit) {
            v = hgdo_clampf(v, -limit, limit);
            flags = HGDO_FLAG_DHAT_CLAMP;
        }
        clamped[i] = v;
    }
    return flags;
}

/* The law takes dhat as it is: every |dhat[i]| within the limit (limit_bits =
   hgdo_magnitude_bits(limit), derived: hgdo_derived_t.dhat1_law_bits / dhat2_law_bits; false
   for NaN, which then goes through the clamp and stays NaN), or no clamp (limit <= 0). The
   element test first (no side effects): the common case decides without the float compare. */
HGDO_INLINE int hgdo_law_needs_no_clamp(const float dhat[3], float limit, uint32_t limit_bits)
{
    return (hgdo_magnitude_bits(dhat[0]) <= limit_bits &&
            hgdo_magnitude_bits(dhat[1]) <= limit_bits &&
            hgdo_magnitude_bits(dhat[2]) <= limit_bits) ||
           !(limit > 0.0f);
}

/* Estimate handed to the control law (*used): zero without an observer, optionally clamped.
   dhat itself when no element needs the clamp (the common case: no copy); the test is
   |dhat[i]| <= limit on the bit patterns (hgdo_magnitude_bits), false for NaN, which then
   goes through the clamp as before (it leaves a NaN as it is). */
HGDO_INLINE uint32_t hgdo_law_estimate(const hgdo_controller_t *c, const float dhat[3],
                                       float limit, uint32_t limit_bits, float scratch[3],
                                       const float **used)
{
    if (c->params.observer == HGDO_OBSERVER_OFF) {
        *used = hgdo_zero3;
        return 0u;
    }
    if (hgdo_law_needs_no_clamp(dhat, limit, limit_bits)) {
        *used = dhat;
        return 0u;
    }
    *used = scratch;
    return hgdo_law_clamp(dhat, limit, scratch);
}

/* hgdo_law_estimate by value, for the inner tick: the estimate the law uses into used (zero,
   dhat, or dhat clamped), every value in locals. observer is c->params.observer, or the same
   derived.obs2.kind (hgdo_derive), which the inner tick has in a register. */
HGDO_INLINE uint32_t hgdo_law_estimate_to(int32_t observer, const float dhat[3], float limit,
                                          uint32_t limit_bits, float used[3])
{
    if (observer == HGDO_OBSERVER_OFF) {
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            used[i] = 0.0f;
        }
        return 0u;
    }
    if (hgdo_law_needs_no_clamp(dhat, limit, limit_bits)) {
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            used[i] = dhat[i];
        }
        return 0u;
    }
    /* out of line on copies: dhat and used stay out of memory on the common path */
    const float dhat_copy[3] = {dhat[0], dhat[1], dhat[2]};
    float clamped[3];
    const uint32_t flags = hgdo_law_clamp(dhat_copy, limit, clamped);
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        used[i] = clamped[i];
    }
    return flags;
}

/* Outer tick: HGDO1 on x2 with w1 = g - mean(b(eta) T_app/m), then SMC1. */
static uint32_t hgdo_outer_tick(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                const hgdo_setpoint_t *sp, int on_grid, hgdo_output_t *out)
{
    const hgdo_derived_t *d = &c->derived;
    if (on_grid) {
        /* w1 in registers (its address never escapes); the rare general update gets a copy */
        float w1[3] = {0.0f, 0.0f, c->params.gravity_mps2};
        if (c->accel_count > 0) {
            /* a true division, not a multiplication by the rounded 1/n: float32(0.2) is
               1.5e-8 high, a bias of 1.5e-7 m/s^2 on g that HGDO + SMC (an integrator while the
               plant is slow) would accumulate */
            float n = (float)c->accel_count;
            HGDO_UNROLL
            for (int i = 0; i < 3; i++) {
                w1[i] -= c->accel_sum_mps2[i] / n;
            }
        }
        if (!hgdo_observer_update_hgdo(&c->obs1, &d->obs1, m->velocity_mps, w1)) {
            const float w1_copy[3] = {w1[0], w1[1], w1[2]};
            hgdo_observer_update(&c->obs1, &d->obs1, m->velocity_mps, w1_copy);
        }
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            c->accel_sum_mps2[i] = 0.0f;
        }
        c->accel_count = 0;
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->dhat1_mps2[i] = c->obs1.dhat[i];
    }
    float clamped[3];
    const float *dhat_law;
    uint32_t flags =
        hgdo_law_estimate(c, out->dhat1_mps2, c->params.dhat1_limit_mps2,
                          d->dhat1_law_bits, clamped, &dhat_law);
    flags |= hgdo_smc_position_body(c, m, sp, dhat_law, out, 1); /* c's held command too */
    c->have_outer_cmd = 1;
    return flags | HGDO_FLAG_OUTER_RAN;
}

/*
 * After an inner tick: 1 if its output and the states that can hide from this tick's motors
 * (the law clamps or ignores dhat; the motor model only feeds the next tick) are finite (the
 * sum of them is: NaN/Inf carry through), and the output is then held for a fault (motors
 * and wrench) and the fault count cleared; else 0 and nothing is held or cleared. The values
 * are the inner tick's own locals, which it stored unchanged into out and c. The motors are
 * checked for [0, 1] on their own: the mixers already give [0, 1] or NaN (each force is in
 * [0, fmax] or NaN, and fmax * float32(1/fmax) rounds to at most 1 for every fmax of the
 * range: tests/test_core_safety.py), but the check is the last line before the motors and
 * does not lean on the mixers' code staying so. The rest is complete with fewer terms than
 * every value:
 *  - the applied thrust_n and torque_nm are sums of the motor forces, each in [0, fmax] or
 *    NaN, times finite coefficients: finite when the motors are valid;
 *  - the observers' aux and dhat_rate are only written by the UDE and the ESO (an HGDO, or
 *    observer OFF, leaves them as hgdo_reset or hgdo_set_params made them);
 *  - obs1 only changes on outer ticks (attitude mode resets it to zeros), and outer ticks
 *    are inner ticks: checked when the outer loop ran, unchanged and checked before otherwise.
 */
HGDO_INLINE int hgdo_commit_inner(hgdo_controller_t *c, const float motor[4], float thrust,
                                  const float torque[3], float thrust_cmd,
                                  const float torque_cmd[3], const float dhat2[3],
                                  float applied_thrust, const float applied_torque[3],
                                  float model_thrust, const float model_torque[3],
                                  uint32_t flags)
{
    /* every motor in [0, 1], false for NaN, on the bit patterns: 0 <= x <= 1 holds exactly for
       the patterns 0 .. bits(1.0f) and for -0.0 (0x80000000), which compares equal to 0 */
    const uint32_t one = hgdo_float_bits(1.0f);
    HGDO_UNROLL
    for (int i = 0; i < 4; i++) {
        const uint32_t bits = hgdo_float_bits(motor[i]);
        if (bits > one && bits != 0x80000000u) {
            return 0;
        }
    }
    float sum = thrust_cmd + applied_thrust + model_thrust;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        sum += torque_cmd[i] + dhat2[i] + applied_torque[i] + model_torque[i];
    }
    const int aux_used = c->params.observer > HGDO_OBSERVER_HGDO;
    if (aux_used) {
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            sum += c->obs2.aux[i] + c->obs2.dhat_rate[i];
        }
    }
    if (flags & HGDO_FLAG_OUTER_RAN) {
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            sum += c->obs1.dhat[i];
        }
        if (aux_used) {
            HGDO_UNROLL
            for (int i = 0; i < 3; i++) {
                sum += c->obs1.aux[i] + c->obs1.dhat_rate[i];
            }
        }
    }
    if (!hgdo_is_finite(sum)) {
        return 0;
    }
    HGDO_UNROLL
    for (int i = 0; i < 4; i++) {
        c->last_motor[i] = motor[i];
    }
    c->held_thrust_n = thrust;
    c->held_thrust_cmd_n = thrust_cmd;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        c->held_torque_nm[i] = torque[i];
        c->held_torque_cmd_nm[i] = torque_cmd[i];
    }
    c->fault_ticks = 0; /* here, not in hgdo_step: one branch fewer to a shared tail */
    return 1;
}

/* hgdo_inner_tick's result for an angle beyond HGDO_LIMIT_ANGLE_RAD (or NaN); a completed
   tick's flags have HGDO_FLAG_INNER_RAN, a rejected one is 0. */
#define HGDO_INNER_BAD_ANGLE 1u

/* Inner tick: x4, HGDO2 with w2 = -f2(x4_prev) - tau_app/J, reference filter, SMC2, mixer,
   then hgdo_commit_inner. Every input is read into locals and every output field stored from
   them (out's fields of the inner loop, c's states): the values stay in registers, no reload
   through out or c, which may alias each other and m for the compiler (and small arrays, not
   one struct: -Os scalarizes only small aggregates). outer_flags | its own flags |
   HGDO_FLAG_INNER_RAN, 0 when hgdo_commit_inner rejected the tick, HGDO_INNER_BAD_ANGLE (and
   nothing written) for an angle outside the input limit. */
HGDO_INLINE uint32_t hgdo_inner_tick(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                     hgdo_output_t *out, uint32_t outer_flags)
{
    const hgdo_params_t *p = &c->params;
    const hgdo_derived_t *d = &c->derived;
    const float eta[3] = {m->eta_rad[0], m->eta_rad[1], m->eta_rad[2]};
    const float gyro[3] = {m->gyro_radps[0], m->gyro_radps[1], m->gyro_radps[2]};
    hgdo_trig_t trig; /* shared by H(eta) and b(eta) */
    float eta_dot[3];
    if (hgdo_trig_all_k0(eta)) {
        /* every angle below 0.78 rad (normal flight): within the limit, no clamp of cos(theta)
           needed; the same bits as the general path below, fewer tests */
        hgdo_trig_k0(eta, &trig);
        hgdo_euler_rates_unclamped(&trig, trig.cth, gyro, eta_dot);
    } else {
        if (!hgdo_trig_of_within(eta, hgdo_magnitude_bits(HGDO_LIMIT_ANGLE_RAD), &trig)) {
            return HGDO_INNER_BAD_ANGLE; /* before anything is written */
        }
        hgdo_euler_rates_inline(&trig, gyro, eta_dot);
    }
    float b[3]; /* b(eta) now: 3 values live to the end of the tick instead of 6 */
    hgdo_thrust_direction(&trig, b);
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->eta_dot_radps[i] = eta_dot[i];
    }

    /* w2 over the interval that ends now: f2 at its start (x_prev), the torque applied then */
    const float *x4_prev = c->obs2.x_prev;
    const float f2_coef[3] = {d->f2_coef[0], d->f2_coef[1], d->f2_coef[2]}; /* also SMC2's */
    float w2[3];
    w2[0] = -f2_coef[0] * x4_prev[1] * x4_prev[2];
    w2[1] = -f2_coef[1] * x4_prev[0] * x4_prev[2];
    w2[2] = -f2_coef[2] * x4_prev[0] * x4_prev[1];
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        w2[i] -= c->applied_torque_nm[i] * d->inv_inertia[i];
    }
    float dhat[3];
    const int32_t observer = d->obs2.kind; /* = p->observer; read here by the step too */
    if (!hgdo_observer_step_hgdo(&c->obs2, &d->obs2, eta_dot, w2, dhat)) {
        /* copies: eta_dot and w2 stay out of memory on the common path */
        const float x_copy[3] = {eta_dot[0], eta_dot[1], eta_dot[2]};
        const float w_copy[3] = {w2[0], w2[1], w2[2]};
        hgdo_observer_update(&c->obs2, &d->obs2, x_copy, w_copy);
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            dhat[i] = c->obs2.dhat[i];
        }
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->dhat2_radps2[i] = dhat[i];
    }

    float ref[3], ref_dot[3], ref_ddot[3];
    hgdo_ref_step_inline(&c->ref, &d->ref, d->ref_two_wn, c->eta_cmd_rad, ref, ref_dot,
                         ref_ddot);
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->eta_ref_rad[i] = ref[i];
        out->eta_ref_dot_radps[i] = ref_dot[i];
        out->eta_ref_ddot_radps2[i] = ref_ddot[i];
    }

    uint32_t flags = 0u;
    float s2[3];
    float torque_cmd[3];
    if (observer != HGDO_OBSERVER_OFF && hgdo_vec_within_bits(dhat, d->dhat2_law_bits)) {
        /* the common case, the law on dhat itself: a law of its own, so that dhat needs no
           copy into the registers of the estimate the other cases give (no clamp at all,
           limit 0, takes the other branch, which gives dhat too) */
        hgdo_smc_attitude_to(c, f2_coef, eta, eta_dot, ref, ref_dot, ref_ddot, dhat, s2,
                             torque_cmd);
    } else {
        float dhat_law[3];
        flags = hgdo_law_estimate_to(observer, dhat, p->dhat2_limit_radps2, d->dhat2_law_bits,
                                     dhat_law);
        hgdo_smc_attitude_to(c, f2_coef, eta, eta_dot, ref, ref_dot, ref_ddot, dhat_law, s2,
                             torque_cmd);
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->s2[i] = s2[i];
        out->torque_cmd_nm[i] = torque_cmd[i];
    }

    const float thrust_cmd = c->thrust_cmd_n;
    float motor[4], thrust_app, torque_app[3];
    if (p->mixer != HGDO_MIXER_PLUS_PAPER) { /* the X mixer first: -Os lays it out inline */
        flags |= hgdo_mix_x_inline(c, thrust_cmd, torque_cmd, motor, &thrust_app, torque_app);
    } else {
        /* out of line: copies in and out, so that r stays in registers */
        const float torque_copy[3] = {torque_cmd[0], torque_cmd[1], torque_cmd[2]};
        float motor_copy[4], thrust_copy, wrench_copy[3];
        flags |= hgdo_mix_plus(c, thrust_cmd, torque_copy, motor_copy, &thrust_copy,
                               wrench_copy);
        HGDO_UNROLL
        for (int i = 0; i < 4; i++) {
            motor[i] = motor_copy[i];
        }
        thrust_app = thrust_copy;
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            torque_app[i] = wrench_copy[i];
        }
    }
    HGDO_UNROLL
    for (int i = 0; i < 4; i++) {
        out->motor[i] = motor[i];
    }
    out->thrust_n = thrust_app;
    out->thrust_cmd_n = thrust_cmd;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->torque_nm[i] = torque_app[i];
    }

    /* What the observers see of this interval: the applied wrench, optionally through the
       first-order motor model (its mean over the interval), SPEC 3. */
    float model_thrust = c->model_thrust_n;
    float model_torque[3] = {c->model_torque_nm[0], c->model_torque_nm[1],
                             c->model_torque_nm[2]};
    if (!c->model_initialised) {
        /* consistent start: the motors are taken to produce the first applied wrench (a
           vehicle handed over in flight does not see a phantom drop to 0 N) */
        model_thrust = thrust_app;
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            model_torque[i] = torque_app[i];
        }
        c->model_initialised = 1;
    }
    const float mean = d->lag_mean, end = d->lag_end;
    const float applied_thrust = thrust_app + (model_thrust - thrust_app) * mean;
    const float model_thrust_next = thrust_app + (model_thrust - thrust_app) * end;
    float applied_torque[3], model_torque_next[3];
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        applied_torque[i] = torque_app[i] + (model_torque[i] - torque_app[i]) * mean;
        model_torque_next[i] = torque_app[i] + (model_torque[i] - torque_app[i]) * end;
    }
    /* T/m by division: T = m |u| upstream, and float32(1/m) is 4.5e-8 off for m = 0.028, a
       constant bias on g - T/m that the observer-controller integrator would accumulate */
    float accel = applied_thrust / p->mass_kg;
    float accel_sum[3];
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        accel_sum[i] = c->accel_sum_mps2[i] + b[i] * accel;
    }

    c->applied_thrust_n = applied_thrust;
    c->model_thrust_n = model_thrust_next;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        c->applied_torque_nm[i] = applied_torque[i];
        c->model_torque_nm[i] = model_torque_next[i];
        c->accel_sum_mps2[i] = accel_sum[i];
    }
    c->accel_count += 1;
    if (!hgdo_commit_inner(c, motor, thrust_app, torque_app, thrust_cmd, torque_cmd, dhat,
                           applied_thrust, applied_torque, model_thrust_next, model_torque_next,
                           outer_flags)) {
        return 0u;
    }
    return outer_flags | flags | HGDO_FLAG_INNER_RAN;
}

HGDO_INLINE void hgdo_set_motors(float motor[4], const float value[4])
{
    HGDO_UNROLL
    for (int i = 0; i < 4; i++) {
        motor[i] = value[i];
    }
}

/* The wrench fields of out from the held wrench (what the held motors apply). */
HGDO_INLINE void hgdo_write_held_wrench(const hgdo_controller_t *c, hgdo_output_t *out)
{
    out->thrust_n = c->held_thrust_n;
    out->thrust_cmd_n = c->held_thrust_cmd_n;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->torque_nm[i] = c->held_torque_nm[i];
        out->torque_cmd_nm[i] = c->held_torque_cmd_nm[i];
    }
}

/* Bad input or output: hold the last valid motors and wrench for fault_hold_ticks, then cut
   both to zero and restart every integrating state (it is stale by then). */
static int32_t hgdo_fault(hgdo_controller_t *c, hgdo_output_t *out, int32_t status)
{
    c->fault_ticks += (c->fault_ticks < 0x7fffffff) ? 1 : 0;
    if (c->fault_ticks <= c->params.fault_hold_ticks) {
        out->event_flags = HGDO_FLAG_HOLD;
    } else {
        hgdo_restart(c);
        hgdo_clear_held(c);
        out->event_flags = HGDO_FLAG_CUT;
    }
    hgdo_set_motors(out->motor, c->last_motor);
    hgdo_write_held_wrench(c, out);
    out->status = status;
    return status;
}

/* Motors and wrench zero, the cut flag and status: the output of a null setpoint (mode OFF)
   and of a call without a controller, measurement or setpoint. */
HGDO_INLINE void hgdo_write_cut_output(hgdo_output_t *out, int32_t status)
{
    for (int i = 0; i < 4; i++) {
        out->motor[i] = 0.0f;
    }
    out->thrust_n = 0.0f;
    out->thrust_cmd_n = 0.0f;
    for (int i = 0; i < 3; i++) {
        out->torque_nm[i] = 0.0f;
        out->torque_cmd_nm[i] = 0.0f;
    }
    out->status = status;
    out->event_flags = HGDO_FLAG_CUT;
}

/* The part of hgdo_step before the inner loop on every tick that reads all (valid inputs):
   mode OFF, the resync after a hold, attitude mode's command or the outer loop. 1 when the
   inner loop is due (*flags holds the outer loop's), else 0 with out complete. */
HGDO_INLINE int hgdo_general_tick(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                  const hgdo_setpoint_t *sp, uint32_t tick, hgdo_output_t *out,
                                  uint32_t *flags_out)
{
    const uint32_t inner_phase = tick % (uint32_t)c->derived.ticks_per_inner;
    if (sp->mode == HGDO_MODE_OFF) {
        hgdo_reset(c);
        hgdo_write_cut_output(out, HGDO_OK);
        return 0;
    }

    if (c->fault_ticks > 0) {
        /* valid input after a hold: each observer's next sample re-anchors it (estimate
           kept, the increment across the gap dropped); after a cut they restart anyway */
        hgdo_observer_resync(&c->obs1);
        hgdo_observer_resync(&c->obs2);
    }
    const hgdo_derived_t *d = &c->derived;
    uint32_t flags = 0u;
    int outer_due = (tick % (uint32_t)d->ticks_per_outer) == 0u;
    int inner_due = inner_phase == 0u;
    if (sp->mode == HGDO_MODE_ATTITUDE) {
        /* inner loop only: the setpoint gives angles and thrust; the translational observer
           restarts consistently when position mode returns */
        hgdo_observer_reset(&c->obs1);
        c->accel_count = 0;
        for (int i = 0; i < 3; i++) {
            c->accel_sum_mps2[i] = 0.0f;
            c->eta_cmd_rad[i] = sp->eta_rad[i];
            out->eta_cmd_rad[i] = sp->eta_rad[i];
        }
        c->eta_cmd_rad[2] = hgdo_wrap_pi(sp->eta_rad[2]);
        c->thrust_cmd_n = hgdo_clampf(sp->thrust_n, 0.0f, c->params.thrust_max_n);
        c->have_outer_cmd = 1;
    } else if (outer_due || !c->have_outer_cmd) {
        /* off the grid (first tick in position mode) the loop runs but the observer waits
           for a grid tick, so its fixed dt stays exact */
        flags |= hgdo_outer_tick(c, m, sp, outer_due, out);
    }
    if (inner_due) {
        *flags_out = flags;
        return 1;
    }
    hgdo_set_motors(out->motor, c->last_motor);
    c->fault_ticks = 0;
    out->status = HGDO_OK;
    out->event_flags = flags;
    return 0;
}

/* The rest of hgdo_step from the inner tick on (outer_flags: the outer loop's, if it ran). */
HGDO_INLINE int32_t hgdo_step_inner_part(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                         hgdo_output_t *out, uint32_t outer_flags)
{
    const uint32_t flags = hgdo_inner_tick(c, m, out, outer_flags);
    if (flags < HGDO_FLAG_INNER_RAN) {
        if (flags == HGDO_INNER_BAD_ANGLE) {
            return hgdo_fault(c, out, HGDO_ERR_INPUT); /* only on an inner-only tick */
        }
        /* not seen with ranged inputs and parameters; if it happens, the state is
           suspect: restart it, and hold the last valid output (then cut) */
        hgdo_restart(c);
        return hgdo_fault(c, out, HGDO_ERR_OUTPUT);
    }
    out->status = HGDO_OK; /* c->fault_ticks = 0: hgdo_commit_inner */
    out->event_flags = flags;
    return HGDO_OK;
}

/* The steady inner-only tick (hgdo_reads_of: position mode, no fault pending, an attitude
   command held, the inner loop due and the outer not): straight to the inner loop, which is
   what hgdo_step's general path does on such a tick. hgdo_step comes here for it, and so does
   the adapter, which has worked out the schedule itself. */
int32_t hgdo_step_steady_inner(hgdo_controller_t *c, const hgdo_measurement_t *m,
                               hgdo_output_t *out)
{
    if (!hgdo_gyro_valid(m)) { /* eta: in the inner tick, before it writes anything */
        return hgdo_fault(c, out, HGDO_ERR_INPUT);
    }
    return hgdo_step_inner_part(c, m, out, 0u);
}

int32_t hgdo_step(hgdo_controller_t *c, const hgdo_measurement_t *m, const hgdo_setpoint_t *sp,
                  uint32_t tick, hgdo_output_t *out)
{
    if (out == 0) {
        return HGDO_ERR_NULL;
    }
    if (c == 0 || m == 0 || sp == 0) {
        hgdo_write_cut_output(out, HGDO_ERR_NULL);
        return HGDO_ERR_NULL;
    }
    /* Each tick checks what it reads (hgdo_step_reads): everything, or on the steady ticks of
       position mode only the attitude measurement or nothing. A bad field that this tick does
       not read cannot reach the motors or the state; the first tick that reads it faults. */
    const uint32_t reads = hgdo_reads_of(c, sp->mode, tick);
    if (reads == HGDO_READS_MODE) {
        return hgdo_hold_unread_tick(c, out); /* neither loop due, nothing to resync */
    }
    if (reads == HGDO_READS_ATTITUDE) {
        return hgdo_step_steady_inner(c, m, out);
    }
    if (!hgdo_inputs_valid(m, sp)) {
        return hgdo_fault(c, out, HGDO_ERR_INPUT);
    }
    uint32_t flags = 0u;
    if (!hgdo_general_tick(c, m, sp, tick, out, &flags)) {
        return HGDO_OK; /* mode OFF, or no inner loop due: out is complete */
    }
    return hgdo_step_inner_part(c, m, out, flags);
}

int32_t hgdo_run_batch(hgdo_controller_t *c, const hgdo_measurement_t *m,
                       const hgdo_setpoint_t *sp, uint32_t first_tick, uint32_t n,
                       hgdo_output_t *outputs)
{
    if (c == 0 || m == 0 || sp == 0 || outputs == 0) {
        return -1;
    }
    int32_t failures = 0;
    for (uint32_t i = 0; i < n; i++) {
        if (i > 0u) {
            outputs[i] = outputs[i - 1u]; /* skipped ticks keep the previous output */
        }
        if (hgdo_step(c, &m[i], &sp[i], first_tick + i, &outputs[i]) != HGDO_OK) {
            failures++;
        }
    }
    return failures;
}

uint32_t hgdo_struct_size(int32_t which)
{
    switch (which) {
    case HGDO_STRUCT_PARAMS:
        return (uint32_t)sizeof(hgdo_params_t);
    case HGDO_STRUCT_MEASUREMENT:
        return (uint32_t)sizeof(hgdo_measurement_t);
    case HGDO_STRUCT_SETPOINT:
        return (uint32_t)sizeof(hgdo_setpoint_t);
    case HGDO_STRUCT_OUTPUT:
        return (uint32_t)sizeof(hgdo_output_t);
    case HGDO_STRUCT_CONTROLLER:
        return (uint32_t)sizeof(hgdo_controller_t);
    default:
        return 0u;
    }
}

int32_t hgdo_layout_version(void)
{
    return HGDO_LAYOUT_VERSION;
}
