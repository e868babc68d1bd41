/*
 * hgdo_adapter.c - the hgdo controller as a Crazyflie out-of-tree controller.
 *
 * Everything firmware-specific lives here and nothing else: unit and frame conversion
 * (degrees, the legacy pitch sign, the x,y,z,w quaternion order, gyro in deg/s), setpoint
 * modes, output through controlModeForce (or ForceTorque), the param and log groups, and the
 * DWT cycle counter. Rate gating is the core's own, on stabilizerStep (100 Hz position,
 * 500 Hz attitude/mixer by default). Select it with stabilizer.controller = 6.
 *
 * The same file builds on a PC against the project's declarations in firmware_patch/host/
 * so the Python harness can run controllerOutOfTree tick by tick as stabilizer.c does.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "controller.h"
#include "log.h"
#include "param.h"
#include "stabilizer_types.h"

#include "hgdo.h"
#include "hgdo_adapter.h"

#define DEG_TO_RAD 0.0174532925199433f
#define LEGACY_THRUST_FULL_SCALE 65535.0f
#define MANUAL_THRUST_OFF 1.0f /* legacy thrust below this: motors off (as the PID does) */

/* ---- cycle counter ------------------------------------------------------------------------ */
#if defined(__ARM_ARCH_7EM__)
/* Cortex-M4 DWT (ARMv7-M ARM, C1.8): TRCENA in DEMCR, CYCCNTENA in DWT_CTRL, no CMSIS needed. */
#define HGDO_DEMCR (*(volatile uint32_t *)0xE000EDFCu)
#define HGDO_DWT_CTRL (*(volatile uint32_t *)0xE0001000u)
#define HGDO_DWT_CYCCNT (*(volatile uint32_t *)0xE0001004u)

static void cycle_counter_enable(void)
{
    HGDO_DEMCR |= (1u << 24);
    HGDO_DWT_CTRL |= 1u;
}

static inline uint32_t cycle_counter(void)
{
    return HGDO_DWT_CYCCNT;
}
#else
#include "hgdo_host_clock.h"

static void cycle_counter_enable(void)
{
}

static inline uint32_t cycle_counter(void)
{
    return hgdo_host_clock_ticks(); /* host: nanoseconds, not CPU cycles */
}
#endif

#ifdef CRAZYFLIE_FW
#include "FreeRTOS.h"
#include "app.h"
#include "task.h"

/* The app layer wants an entry point; the controller needs no task of its own. */
void appMain(void)
{
    while (1) {
        vTaskDelay(M2T(2000));
    }
}
#endif

/* ---- tunables (param group "hgdo") -------------------------------------------------------- */
typedef struct {
    uint8_t preset;        /* 0 paper, 1 crazyflie: writing it reloads every tunable */
    uint8_t observer;      /* HGDO_OBSERVER_*: 0 SMC only, 1 HGDO, 2 UDE, 3 UDE paper start, 4 ESO */
    uint8_t out_mode;      /* HGDO_OUT_* */
    uint8_t pos_500hz;     /* 1: position loop at 500 Hz too */
    float eps1, eps2;      /* s */
    float lambda1[3], k1[3], gain_l1[3], mu1;
    float lambda2[3], k2[3], gain_l2[3], mu2;
    float ref_wn;          /* rad/s */
    float mass;            /* kg */
    float motor_tau;       /* s */
    float tilt_max_deg;    /* deg */
    float dhat1_max;       /* m/s^2, 0 = no clamp */
    float dhat2_max;       /* rad/s^2, 0 = no clamp */
} adapter_tunables_t;

/* ---- logged values (log group "hgdo") ----------------------------------------------------- */
typedef struct {
    float dhat1[3], dhat2[3], s1[3], s2[3];
    float thrust, torque[3];
    int8_t status;
    uint8_t setpoint_kind;
    uint16_t flags;
    uint32_t bad_input_ticks, rejected_params, unsupported_ticks;
    uint32_t cycles_last, cycles_max;
    float cycles_mean;
} adapter_logs_t;

typedef struct {
    hgdo_controller_t ctrl;
    hgdo_params_t params;           /* applied */
    hgdo_measurement_t meas;
    hgdo_setpoint_t sp;
    hgdo_output_t out;
    uint8_t preset_loaded;
    bool params_loaded;
    volatile bool params_dirty;     /* set by the param task, consumed by the stabilizer task */
    volatile bool preset_dirty;     /* hgdo.preset was written: reload every tunable */
    bool yaw_target_valid;
    float yaw_target_rad;
    int32_t setpoint_kind;
    uint32_t cycles_count;
} adapter_t;

/* Tunables start "unset" (NaN, 0xFF): values the firmware loads from persistent storage
   before the first init are kept, the rest come from the default preset. */
#define UNSET_U8 0xFFu
static adapter_t adapter;
static adapter_tunables_t tunables = {
    UNSET_U8, UNSET_U8, UNSET_U8, UNSET_U8, NAN, NAN,
    {NAN, NAN, NAN}, {NAN, NAN, NAN}, {NAN, NAN, NAN}, NAN,
    {NAN, NAN, NAN}, {NAN, NAN, NAN}, {NAN, NAN, NAN}, NAN,
    NAN, NAN, NAN, NAN, NAN, NAN};
static adapter_logs_t logs;

static void copy3(float dst[3], const float src[3])
{
    dst[0] = src[0];
    dst[1] = src[1];
    dst[2] = src[2];
}

static void tunables_from_params(adapter_tunables_t *t, const hgdo_params_t *p, uint8_t preset)
{
    t->preset = preset;
    t->observer = (uint8_t)p->observer;
    t->pos_500hz = (p->outer_rate_hz == p->inner_rate_hz) ? 1u : 0u;
    t->eps1 = p->eps1;
    t->eps2 = p->eps2;
    copy3(t->lambda1, p->lambda1);
    copy3(t->k1, p->k1);
    copy3(t->gain_l1, p->gain_l1);
    t->mu1 = p->mu1[0];
    copy3(t->lambda2, p->lambda2);
    copy3(t->k2, p->k2);
    copy3(t->gain_l2, p->gain_l2);
    t->mu2 = p->mu2[0];
    t->ref_wn = p->ref_wn_radps;
    t->mass = p->mass_kg;
    t->motor_tau = p->motor_tau_s;
    t->tilt_max_deg = p->tilt_max_rad / DEG_TO_RAD;
    t->dhat1_max = p->dhat1_limit_mps2;
    t->dhat2_max = p->dhat2_limit_radps2;
}

static void params_from_tunables(hgdo_params_t *p)
{
    p->observer = tunables.observer; /* HGDO_OBSERVER_*, validated by the core */
    p->outer_rate_hz = tunables.pos_500hz ? p->inner_rate_hz : POSITION_RATE;
    p->eps1 = tunables.eps1;
    p->eps2 = tunables.eps2;
    copy3(p->lambda1, tunables.lambda1);
    copy3(p->k1, tunables.k1);
    copy3(p->gain_l1, tunables.gain_l1);
    copy3(p->lambda2, tunables.lambda2);
    copy3(p->k2, tunables.k2);
    copy3(p->gain_l2, tunables.gain_l2);
    for (int i = 0; i < 3; i++) {
        p->mu1[i] = tunables.mu1;
        p->mu2[i] = tunables.mu2;
    }
    p->ref_wn_radps = tunables.ref_wn;
    p->mass_kg = tunables.mass;
    p->motor_tau_s = tunables.motor_tau;
    p->tilt_max_rad = tunables.tilt_max_deg * DEG_TO_RAD;
    p->dhat1_limit_mps2 = tunables.dhat1_max;
    p->dhat2_limit_radps2 = tunables.dhat2_max;
}

/* Param task: only raise a flag; the stabilizer task applies it at its next step. */
static void on_param_write(void)
{
    adapter.params_dirty = true;
}

static void on_preset_write(void)
{
    adapter.preset_dirty = true;
    adapter.params_dirty = true;
}

/* Stabilizer task, start of a step: validate the written tunables and apply them, or reject
   them and put the previous values back (counted in hgdo.nRejPar). */
static void apply_pending_params(void)
{
    adapter.params_dirty = false;
    hgdo_params_t next = adapter.params;
    uint8_t preset = adapter.preset_loaded;
    if (adapter.preset_dirty) {
        adapter.preset_dirty = false;
        if (hgdo_params_preset(&next, tunables.preset) == HGDO_OK) {
            preset = tunables.preset;
        } else {
            next.eps1 = -1.0f; /* unknown preset: force the rejection below */
        }
    } else {
        params_from_tunables(&next);
    }
    if (tunables.out_mode > HGDO_OUT_FORCE_TORQUE) {
        tunables.out_mode = HGDO_OUT_FORCE;
        logs.rejected_params++;
    }
    if (hgdo_set_params(&adapter.ctrl, &next) == HGDO_OK) {
        adapter.params = next;
        adapter.preset_loaded = preset;
    } else {
        logs.rejected_params++;
    }
    uint8_t out_mode = tunables.out_mode;
    tunables_from_params(&tunables, &adapter.params, adapter.preset_loaded);
    tunables.out_mode = out_mode;
}

/* ---- conversions -------------------------------------------------------------------------- */

/* ZYX Euler angles from the firmware's body-to-world quaternion (stored x, y, z, w). */
static void euler_from_quaternion(const quaternion_t *q, float eta[3])
{
    float x = q->x, y = q->y, z = q->z, w = q->w;
    float sin_pitch = 2.0f * (w * y - z * x);
    sin_pitch = (sin_pitch > 1.0f) ? 1.0f : ((sin_pitch < -1.0f) ? -1.0f : sin_pitch);
    eta[0] = atan2f(2.0f * (w * x + y * z), 1.0f - 2.0f * (x * x + y * y));
    eta[1] = asinf(sin_pitch);
    eta[2] = atan2f(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z));
}

static void measurement_from_firmware(const state_t *state, const sensorData_t *sensors,
                                      hgdo_measurement_t *m)
{
    m->position_m[0] = state->position.x;
    m->position_m[1] = state->position.y;
    m->position_m[2] = state->position.z;
    m->velocity_mps[0] = state->velocity.x;
    m->velocity_mps[1] = state->velocity.y;
    m->velocity_mps[2] = state->velocity.z;
    /* the quaternion, not state->attitude: no legacy pitch sign, full precision */
    euler_from_quaternion(&state->attitudeQuaternion, m->eta_rad);
    m->gyro_radps[0] = sensors->gyro.x * DEG_TO_RAD;
    m->gyro_radps[1] = sensors->gyro.y * DEG_TO_RAD;
    m->gyro_radps[2] = sensors->gyro.z * DEG_TO_RAD;
}

/* Yaw target from the setpoint: absolute, integrated rate, or held. */
static float yaw_target(const setpoint_t *setpoint, const hgdo_measurement_t *m, float dt_s)
{
    if (!adapter.yaw_target_valid) {
        adapter.yaw_target_rad = m->eta_rad[2];
        adapter.yaw_target_valid = true;
    }
    if (setpoint->mode.yaw == modeAbs) {
        adapter.yaw_target_rad = setpoint->attitude.yaw * DEG_TO_RAD;
    } else if (setpoint->mode.yaw == modeVelocity) {
        float next = adapter.yaw_target_rad + setpoint->attitudeRate.yaw * DEG_TO_RAD * dt_s;
        /* keep it bounded: wrap to [-pi, pi] (the core wraps the yaw error itself) */
        if (next > 3.14159265f) {
            next -= 6.28318531f;
        } else if (next < -3.14159265f) {
            next += 6.28318531f;
        }
        adapter.yaw_target_rad = next;
    }
    return adapter.yaw_target_rad;
}

static int32_t classify(const setpoint_t *s)
{
    const setpoint_mode_t *md = &s->mode;
    if (md->x == modeDisable && md->y == modeDisable && md->z == modeDisable &&
        md->roll == modeDisable && md->pitch == modeDisable && md->yaw == modeDisable &&
        md->quat == modeDisable) {
        return HGDO_SP_OFF;
    }
    bool attitude_abs = (md->roll == modeAbs && md->pitch == modeAbs) || md->quat == modeAbs;
    bool no_attitude = md->roll == modeDisable && md->pitch == modeDisable &&
                       md->quat == modeDisable;
    if (md->z != modeDisable && no_attitude) {
        return HGDO_SP_POSITION;
    }
    if (md->z == modeDisable && attitude_abs) {
        return (s->thrust < MANUAL_THRUST_OFF) ? HGDO_SP_OFF : HGDO_SP_ATTITUDE;
    }
    return HGDO_SP_UNSUPPORTED;
}

/*
 * Position setpoint per axis: modeAbs tracks position with the velocity/acceleration
 * feed-forward the high-level commander sends; modeVelocity (or modeDisable on x/y) tracks
 * velocity only (the position target follows the vehicle, so e = 0).
 */
static void position_setpoint(const setpoint_t *s, const hgdo_measurement_t *m,
                              hgdo_setpoint_t *sp)
{
    const stab_mode_t modes[3] = {s->mode.x, s->mode.y, s->mode.z};
    const float pos[3] = {s->position.x, s->position.y, s->position.z};
    float vel[3] = {s->velocity.x, s->velocity.y, s->velocity.z};
    const float acc[3] = {s->acceleration.x, s->acceleration.y, s->acceleration.z};
    if (s->velocity_body) {
        /* body-yaw frame (the client's hover mode) to world */
        float c = cosf(m->eta_rad[2]), sn = sinf(m->eta_rad[2]);
        float vx = vel[0], vy = vel[1];
        vel[0] = c * vx - sn * vy;
        vel[1] = sn * vx + c * vy;
    }
    sp->mode = HGDO_MODE_POSITION;
    for (int i = 0; i < 3; i++) {
        if (modes[i] == modeAbs) {
            sp->position_m[i] = pos[i];
            sp->velocity_mps[i] = vel[i];
            sp->acceleration_mps2[i] = acc[i];
        } else {
            sp->position_m[i] = m->position_m[i];
            sp->velocity_mps[i] = (modes[i] == modeVelocity) ? vel[i] : 0.0f;
            sp->acceleration_mps2[i] = 0.0f;
        }
    }
}

static void attitude_setpoint(const setpoint_t *s, bool level, float yaw, hgdo_setpoint_t *sp)
{
    sp->mode = HGDO_MODE_ATTITUDE;
    if (level) {
        sp->eta_rad[0] = 0.0f;
        sp->eta_rad[1] = 0.0f;
    } else if (s->mode.quat == modeAbs) {
        euler_from_quaternion(&s->attitudeQuaternion, sp->eta_rad);
    } else {
        sp->eta_rad[0] = s->attitude.roll * DEG_TO_RAD;
        sp->eta_rad[1] = -s->attitude.pitch * DEG_TO_RAD; /* legacy sign: + is nose up */
    }
    if (s->mode.quat != modeAbs || level) {
        sp->eta_rad[2] = yaw;
    }
    /* legacy 0..65535 thrust scale: full scale is all four motors at THRUST_MAX */
    float thrust = s->thrust / LEGACY_THRUST_FULL_SCALE * 4.0f * adapter.params.motor_thrust_max_n;
    sp->thrust_n = thrust;
}

static void setpoint_from_firmware(const setpoint_t *s, const hgdo_measurement_t *m,
                                   hgdo_setpoint_t *sp)
{
    memset(sp, 0, sizeof *sp);
    float dt_tick = 1.0f / (float)adapter.params.tick_rate_hz;
    int32_t kind = classify(s);
    adapter.setpoint_kind = kind;
    if (kind == HGDO_SP_OFF) {
        sp->mode = HGDO_MODE_OFF;
        adapter.yaw_target_valid = false;
        return;
    }
    float yaw = yaw_target(s, m, dt_tick);
    if (kind == HGDO_SP_POSITION) {
        position_setpoint(s, m, sp);
        sp->yaw_rad = yaw;
    } else if (kind == HGDO_SP_ATTITUDE) {
        attitude_setpoint(s, false, yaw, sp);
    } else {
        /* Unsupported combination (e.g. rate mode on roll/pitch, or height hold with manual
           roll/pitch): fly it safely and count it. With a height reference, hold height and
           stop horizontally; without, fly level on the given thrust. */
        logs.unsupported_ticks++;
        if (s->mode.z != modeDisable) {
            setpoint_t hold = *s;
            hold.mode.x = modeVelocity;
            hold.mode.y = modeVelocity;
            hold.velocity.x = 0.0f;
            hold.velocity.y = 0.0f;
            hold.velocity_body = false;
            position_setpoint(&hold, m, sp);
            sp->yaw_rad = yaw;
        } else {
            attitude_setpoint(s, true, yaw, sp);
        }
    }
}

static void write_control(control_t *control)
{
    if (tunables.out_mode == HGDO_OUT_FORCE_TORQUE) {
        /* the wrench our mixer applied: the firmware's identical X allocation then gives the
           same motor forces, and the observer knows what was applied */
        control->controlMode = controlModeForceTorque;
        control->thrustSi = adapter.out.thrust_n;
        control->torqueX = adapter.out.torque_nm[0];
        control->torqueY = adapter.out.torque_nm[1];
        control->torqueZ = adapter.out.torque_nm[2];
    } else {
        control->controlMode = controlModeForce;
        for (int i = 0; i < 4; i++) {
            control->normalizedForces[i] = adapter.out.motor[i];
        }
    }
}

static void update_logs(uint32_t cycles)
{
    const hgdo_output_t *o = &adapter.out;
    copy3(logs.dhat1, o->dhat1_mps2);
    copy3(logs.dhat2, o->dhat2_radps2);
    copy3(logs.s1, o->s1);
    copy3(logs.s2, o->s2);
    logs.thrust = o->thrust_n;
    copy3(logs.torque, o->torque_nm);
    logs.status = (int8_t)o->status;
    logs.flags = (uint16_t)o->event_flags;
    logs.setpoint_kind = (uint8_t)adapter.setpoint_kind;
    if (o->status != HGDO_OK) {
        logs.bad_input_ticks++;
    }
    logs.cycles_last = cycles;
    if (cycles > logs.cycles_max) {
        logs.cycles_max = cycles;
    }
    /* running mean over every tick since init (the 1 kHz average), without a 64-bit sum */
    adapter.cycles_count++;
    logs.cycles_mean += ((float)cycles - logs.cycles_mean) / (float)adapter.cycles_count;
}

static void keep_or_default(float *value, float preset_value)
{
    if (isnan(*value)) {
        *value = preset_value;
    }
}

static void keep_or_default3(float value[3], const float preset_value[3])
{
    for (int i = 0; i < 3; i++) {
        keep_or_default(&value[i], preset_value[i]);
    }
}

/* First init after boot: the preset (stored or default), then any stored tunables over it;
   an invalid stored combination falls back to the preset alone (counted as a rejection). */
static void load_initial_params(void)
{
    uint8_t preset = (tunables.preset == UNSET_U8) ? HGDO_PRESET_CRAZYFLIE : tunables.preset;
    if (hgdo_params_preset(&adapter.params, preset) != HGDO_OK) {
        preset = HGDO_PRESET_CRAZYFLIE;
        hgdo_params_preset(&adapter.params, preset);
        logs.rejected_params++;
    }
    adapter_tunables_t defaults;
    tunables_from_params(&defaults, &adapter.params, preset);
    adapter_tunables_t *t = &tunables;
    t->preset = preset;
    t->observer = (t->observer == UNSET_U8) ? defaults.observer : t->observer;
    t->pos_500hz = (t->pos_500hz == UNSET_U8) ? defaults.pos_500hz : t->pos_500hz;
    t->out_mode = (t->out_mode > HGDO_OUT_FORCE_TORQUE) ? HGDO_OUT_FORCE : t->out_mode;
    keep_or_default(&t->eps1, defaults.eps1);
    keep_or_default(&t->eps2, defaults.eps2);
    keep_or_default3(t->lambda1, defaults.lambda1);
    keep_or_default3(t->k1, defaults.k1);
    keep_or_default3(t->gain_l1, defaults.gain_l1);
    keep_or_default(&t->mu1, defaults.mu1);
    keep_or_default3(t->lambda2, defaults.lambda2);
    keep_or_default3(t->k2, defaults.k2);
    keep_or_default3(t->gain_l2, defaults.gain_l2);
    keep_or_default(&t->mu2, defaults.mu2);
    keep_or_default(&t->ref_wn, defaults.ref_wn);
    keep_or_default(&t->mass, defaults.mass);
    keep_or_default(&t->motor_tau, defaults.motor_tau);
    keep_or_default(&t->tilt_max_deg, defaults.tilt_max_deg);
    keep_or_default(&t->dhat1_max, defaults.dhat1_max);
    keep_or_default(&t->dhat2_max, defaults.dhat2_max);
    hgdo_params_t stored = adapter.params;
    params_from_tunables(&stored);
    if (hgdo_params_check(&stored, 0, 0u) == HGDO_OK) {
        adapter.params = stored;
    } else {
        logs.rejected_params++;
    }
    adapter.preset_loaded = preset;
    uint8_t out_mode = t->out_mode;
    tunables_from_params(t, &adapter.params, preset);
    t->out_mode = out_mode;
}

/* ---- the out-of-tree controller entry points ---------------------------------------------- */

void controllerOutOfTreeInit(void)
{
    /* runs on every controller switch: all state and counters restart, tuned values stay */
    memset(&logs, 0, sizeof logs);
    if (!adapter.params_loaded) {
        load_initial_params();
        adapter.params_loaded = true;
        adapter.params_dirty = false;
        adapter.preset_dirty = false;
    } else if (adapter.params_dirty) {
        apply_pending_params(); /* writes made while another controller was active */
    }
    hgdo_init(&adapter.ctrl, &adapter.params);
    memset(&adapter.out, 0, sizeof adapter.out);
    memset(&adapter.meas, 0, sizeof adapter.meas);
    memset(&adapter.sp, 0, sizeof adapter.sp);
    adapter.yaw_target_valid = false;
    adapter.setpoint_kind = HGDO_SP_OFF;
    adapter.cycles_count = 0u;
    cycle_counter_enable();
}

bool controllerOutOfTreeTest(void)
{
    return hgdo_params_check(&adapter.params, 0, 0u) == HGDO_OK;
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep)
{
    uint32_t start = cycle_counter();
    if (adapter.params_dirty) {
        apply_pending_params();
    }
    measurement_from_firmware(state, sensors, &adapter.meas);
    setpoint_from_firmware(setpoint, &adapter.meas, &adapter.sp);
    hgdo_step(&adapter.ctrl, &adapter.meas, &adapter.sp, stabilizerStep, &adapter.out);
    write_control(control);
    update_logs(cycle_counter() - start);
}

const hgdo_measurement_t *hgdo_adapter_measurement(void)
{
    return &adapter.meas;
}

const hgdo_setpoint_t *hgdo_adapter_setpoint(void)
{
    return &adapter.sp;
}

const hgdo_output_t *hgdo_adapter_output(void)
{
    return &adapter.out;
}

const hgdo_params_t *hgdo_adapter_params(void)
{
    return &adapter.params;
}

int32_t hgdo_adapter_setpoint_kind(void)
{
    return adapter.setpoint_kind;
}

/* ---- params and logs: every group.name is at most 25 characters ---------------------------- */
#define HGDO_PARAM(type, name, address) \
    PARAM_ADD_WITH_CALLBACK((type) | PARAM_PERSISTENT, name, address, &on_param_write)

PARAM_GROUP_START(hgdo)
PARAM_ADD_WITH_CALLBACK(PARAM_UINT8 | PARAM_PERSISTENT, preset, &tunables.preset, &on_preset_write)
HGDO_PARAM(PARAM_UINT8, observer, &tunables.observer)
HGDO_PARAM(PARAM_UINT8, outMode, &tunables.out_mode)
HGDO_PARAM(PARAM_UINT8, pos500, &tunables.pos_500hz)
HGDO_PARAM(PARAM_FLOAT, eps1, &tunables.eps1)
HGDO_PARAM(PARAM_FLOAT, eps2, &tunables.eps2)
HGDO_PARAM(PARAM_FLOAT, lam1x, &tunables.lambda1[0])
HGDO_PARAM(PARAM_FLOAT, lam1y, &tunables.lambda1[1])
HGDO_PARAM(PARAM_FLOAT, lam1z, &tunables.lambda1[2])
HGDO_PARAM(PARAM_FLOAT, k1x, &tunables.k1[0])
HGDO_PARAM(PARAM_FLOAT, k1y, &tunables.k1[1])
HGDO_PARAM(PARAM_FLOAT, k1z, &tunables.k1[2])
HGDO_PARAM(PARAM_FLOAT, L1x, &tunables.gain_l1[0])
HGDO_PARAM(PARAM_FLOAT, L1y, &tunables.gain_l1[1])
HGDO_PARAM(PARAM_FLOAT, L1z, &tunables.gain_l1[2])
HGDO_PARAM(PARAM_FLOAT, mu1, &tunables.mu1)
HGDO_PARAM(PARAM_FLOAT, lam2r, &tunables.lambda2[0])
HGDO_PARAM(PARAM_FLOAT, lam2p, &tunables.lambda2[1])
HGDO_PARAM(PARAM_FLOAT, lam2y, &tunables.lambda2[2])
HGDO_PARAM(PARAM_FLOAT, k2r, &tunables.k2[0])
HGDO_PARAM(PARAM_FLOAT, k2p, &tunables.k2[1])
HGDO_PARAM(PARAM_FLOAT, k2y, &tunables.k2[2])
HGDO_PARAM(PARAM_FLOAT, L2r, &tunables.gain_l2[0])
HGDO_PARAM(PARAM_FLOAT, L2p, &tunables.gain_l2[1])
HGDO_PARAM(PARAM_FLOAT, L2y, &tunables.gain_l2[2])
HGDO_PARAM(PARAM_FLOAT, mu2, &tunables.mu2)
HGDO_PARAM(PARAM_FLOAT, refWn, &tunables.ref_wn)
HGDO_PARAM(PARAM_FLOAT, mass, &tunables.mass)
HGDO_PARAM(PARAM_FLOAT, motorTau, &tunables.motor_tau)
HGDO_PARAM(PARAM_FLOAT, tiltMax, &tunables.tilt_max_deg)
HGDO_PARAM(PARAM_FLOAT, dhat1Max, &tunables.dhat1_max)
HGDO_PARAM(PARAM_FLOAT, dhat2Max, &tunables.dhat2_max)
PARAM_GROUP_STOP(hgdo)

LOG_GROUP_START(hgdo)
LOG_ADD(LOG_FLOAT, d1x, &logs.dhat1[0])
LOG_ADD(LOG_FLOAT, d1y, &logs.dhat1[1])
LOG_ADD(LOG_FLOAT, d1z, &logs.dhat1[2])
LOG_ADD(LOG_FLOAT, d2x, &logs.dhat2[0])
LOG_ADD(LOG_FLOAT, d2y, &logs.dhat2[1])
LOG_ADD(LOG_FLOAT, d2z, &logs.dhat2[2])
LOG_ADD(LOG_FLOAT, s1x, &logs.s1[0])
LOG_ADD(LOG_FLOAT, s1y, &logs.s1[1])
LOG_ADD(LOG_FLOAT, s1z, &logs.s1[2])
LOG_ADD(LOG_FLOAT, s2x, &logs.s2[0])
LOG_ADD(LOG_FLOAT, s2y, &logs.s2[1])
LOG_ADD(LOG_FLOAT, s2z, &logs.s2[2])
LOG_ADD(LOG_FLOAT, thrust, &logs.thrust)
LOG_ADD(LOG_FLOAT, tqx, &logs.torque[0])
LOG_ADD(LOG_FLOAT, tqy, &logs.torque[1])
LOG_ADD(LOG_FLOAT, tqz, &logs.torque[2])
LOG_ADD(LOG_INT8, status, &logs.status)
LOG_ADD(LOG_UINT8, spKind, &logs.setpoint_kind)
LOG_ADD(LOG_UINT16, flags, &logs.flags)
LOG_ADD(LOG_UINT32, nBadIn, &logs.bad_input_ticks)
LOG_ADD(LOG_UINT32, nRejPar, &logs.rejected_params)
LOG_ADD(LOG_UINT32, nUnsup, &logs.unsupported_ticks)
LOG_ADD(LOG_UINT32, cyc, &logs.cycles_last)
LOG_ADD(LOG_UINT32, cycMax, &logs.cycles_max)
LOG_ADD(LOG_FLOAT, cycMean, &logs.cycles_mean)
LOG_GROUP_STOP(hgdo)
