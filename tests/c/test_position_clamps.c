/* Position-loop output shaping (SPEC 4): the u_z floor, the tilt cone and the thrust clamp,
   driven by large position errors through hgdo_smc_position and through the whole hgdo_step.
   Each case asserts the flag and the geometry: the floored u_z is exactly uz_min, the cone
   keeps the horizontal direction and puts the thrust exactly on the cone, the clamp gives
   exactly the limit, and below every limit nothing is touched. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "check.h"
#include "hgdo.h"

/* float32 rounding of a few products/sqrt/atan2 of values ~10: relative 1e-6 is ~10 ulp. */
#define REL_TOL 1.0e-6f
/* atan2/tan in float32 of angles ~0.5 rad: a few ulp of 6e-8 rad; 2e-6 rad leaves room and
   is still 5e5 times finer than a doubled cone angle. */
#define ANGLE_TOL 2.0e-6f

static hgdo_controller_t controller_with(const hgdo_params_t *p)
{
    hgdo_controller_t c;
    CHECK(hgdo_init(&c, p) == HGDO_OK);
    return c;
}

static hgdo_params_t paper(void)
{
    hgdo_params_t p;
    hgdo_params_preset(&p, HGDO_PRESET_PAPER);
    return p;
}

/* At rest at the origin, a position setpoint err away (no feed-forward). */
static void at_origin_towards(const float err[3], float yaw, hgdo_measurement_t *m,
                              hgdo_setpoint_t *sp)
{
    memset(m, 0, sizeof *m);
    memset(sp, 0, sizeof *sp);
    sp->mode = HGDO_MODE_POSITION;
    for (int i = 0; i < 3; i++) {
        sp->position_m[i] = err[i];
    }
    sp->yaw_rad = yaw;
}

/* eq:u at rest (e' = 0, s = lambda1 e) with dhat = 0, before any shaping: written out here
   from the paper's law so the test does not read the code under test. */
static void raw_command(const hgdo_params_t *p, const float err[3], float u[3])
{
    for (int i = 0; i < 3; i++) {
        float s = p->lambda1[i] * err[i];
        float z = s / p->mu1[i];
        float sat = (z > 1.0f) ? 1.0f : ((z < -1.0f) ? -1.0f : z);
        u[i] = p->k1[i] * sat + p->gain_l1[i] * s;
    }
    u[2] += p->gravity_mps2;
}

/* Tilt of the body z axis b(eta) = R e3 from the vertical: cos(tilt) = cos(phi) cos(theta). */
static float tilt_of(const float eta[3])
{
    return acosf(cosf(eta[0]) * cosf(eta[1]));
}

/* b(eta) x u: zero when the commanded attitude points the thrust along u (any yaw). */
static float thrust_axis_misalignment(const float eta[3], const float u[3])
{
    float cphi = cosf(eta[0]), sphi = sinf(eta[0]), cth = cosf(eta[1]), sth = sinf(eta[1]);
    float cpsi = cosf(eta[2]), spsi = sinf(eta[2]);
    float b[3] = {cphi * sth * cpsi + sphi * spsi, cphi * sth * spsi - sphi * cpsi, cphi * cth};
    float norm = sqrtf(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    float cx = b[1] * u[2] - b[2] * u[1], cy = b[2] * u[0] - b[0] * u[2];
    float cz = b[0] * u[1] - b[1] * u[0];
    return sqrtf(cx * cx + cy * cy + cz * cz) / norm;
}

static float norm2(float x, float y)
{
    return sqrtf(x * x + y * y);
}

static void uz_floor_raises_uz_to_exactly_uz_min(void)
{
    hgdo_params_t p = paper();
    hgdo_controller_t c = controller_with(&p);
    const float err[3] = {0.0f, 0.0f, -20.0f}; /* 20 m below: eq:u asks for u_z < 0 */
    float raw[3];
    raw_command(&p, err, raw);
    CHECK(raw[2] < 0.0f); /* the case really needs the floor */
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    at_origin_towards(err, 0.0f, &m, &sp);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    uint32_t flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
    CHECK((flags & HGDO_FLAG_UZ_FLOOR) != 0u);
    CHECK(out.u1_mps2[2] == p.uz_min_mps2);
    /* level, upright, and the thrust of the floor: m uz_min (never inverted flight) */
    CHECK(out.eta_cmd_rad[0] == 0.0f && out.eta_cmd_rad[1] == 0.0f);
    CHECK_NEAR(out.thrust_cmd_n, p.mass_kg * p.uz_min_mps2, REL_TOL * p.mass_kg * 9.81f);
    CHECK((flags & (HGDO_FLAG_TILT_LIMIT | HGDO_FLAG_THRUST_LIMIT)) == 0u);
}

static void uz_above_the_floor_is_untouched(void)
{
    hgdo_params_t p = paper();
    hgdo_controller_t c = controller_with(&p);
    const float err[3] = {0.0f, 0.0f, -2.0f}; /* 2 m below: u_z drops but stays > uz_min */
    float raw[3];
    raw_command(&p, err, raw);
    CHECK(raw[2] > p.uz_min_mps2 && raw[2] < p.gravity_mps2);
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    at_origin_towards(err, 0.0f, &m, &sp);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    uint32_t flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
    CHECK((flags & HGDO_FLAG_UZ_FLOOR) == 0u);
    CHECK_NEAR(out.u1_mps2[2], raw[2], REL_TOL * 10.0f);
}

/* The horizontal command (3, 4) units of error is scaled onto the cone: its direction kept,
   the resulting thrust axis exactly tilt_max from the vertical, at any yaw. */
static void tilt_cone_keeps_direction_and_angle_is_exact(void)
{
    hgdo_params_t p = paper();
    hgdo_controller_t c = controller_with(&p);
    const float yaws[3] = {0.0f, 0.7f, -2.5f};
    for (int k = 0; k < 3; k++) {
        const float err[3] = {3.0f, 4.0f, 0.0f};
        float raw[3];
        raw_command(&p, err, raw);
        /* the case really needs the cone: |u_h| > u_z tan(tilt_max) */
        CHECK(norm2(raw[0], raw[1]) > raw[2] * tanf(p.tilt_max_rad) * 1.5f);
        hgdo_measurement_t m;
        hgdo_setpoint_t sp;
        at_origin_towards(err, yaws[k], &m, &sp);
        hgdo_output_t out;
        memset(&out, 0, sizeof out);
        const float zero[3] = {0.0f, 0.0f, 0.0f};
        uint32_t flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
        const float *u = out.u1_mps2;
        CHECK((flags & HGDO_FLAG_TILT_LIMIT) != 0u);
        CHECK((flags & HGDO_FLAG_UZ_FLOOR) == 0u);
        CHECK(u[2] == raw[2]); /* the cone scales only the horizontal part */
        /* direction kept: u_h parallel to raw_h (cross product ~0) and not reversed */
        float cross = u[0] * raw[1] - u[1] * raw[0];
        CHECK_NEAR(cross / (norm2(u[0], u[1]) * norm2(raw[0], raw[1])), 0.0f, REL_TOL);
        CHECK(u[0] * raw[0] + u[1] * raw[1] > 0.0f);
        /* angle exact: on the cone, not inside it */
        CHECK_NEAR(atan2f(norm2(u[0], u[1]), u[2]), p.tilt_max_rad, ANGLE_TOL);
        /* the attitude command realises that direction: b(eta_cmd) along u, tilt = tilt_max */
        float eta[3] = {out.eta_cmd_rad[0], out.eta_cmd_rad[1], yaws[k]};
        CHECK_NEAR(tilt_of(eta), p.tilt_max_rad, 1.0e-5f); /* acosf near 0.87: ~1e-6 rad */
        CHECK_NEAR(thrust_axis_misalignment(eta, u), 0.0f, 1.0e-5f);
        /* T = m |u| on the cone: m u_z / cos(tilt_max) */
        CHECK_NEAR(out.thrust_cmd_n, p.mass_kg * u[2] / cosf(p.tilt_max_rad),
                   REL_TOL * p.mass_kg * 20.0f);
        CHECK((flags & HGDO_FLAG_THRUST_LIMIT) == 0u);
    }
}

/* A different cone half angle (15 deg) gives its own exact angle: the cone uses tilt_max. */
static void tilt_cone_angle_follows_the_parameter(void)
{
    hgdo_params_t p = paper();
    p.tilt_max_rad = 15.0f * (HGDO_PI_CHECK / 180.0f);
    hgdo_controller_t c = controller_with(&p);
    const float err[3] = {-1.0f, 2.0f, 0.0f};
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    at_origin_towards(err, 0.3f, &m, &sp);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    uint32_t flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
    CHECK((flags & HGDO_FLAG_TILT_LIMIT) != 0u);
    CHECK_NEAR(atan2f(norm2(out.u1_mps2[0], out.u1_mps2[1]), out.u1_mps2[2]), p.tilt_max_rad,
               ANGLE_TOL);
}

static void inside_the_cone_nothing_is_scaled(void)
{
    hgdo_params_t p = paper();
    hgdo_controller_t c = controller_with(&p);
    const float err[3] = {0.2f, -0.3f, 0.1f};
    float raw[3];
    raw_command(&p, err, raw);
    CHECK(norm2(raw[0], raw[1]) < raw[2] * tanf(p.tilt_max_rad));
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    at_origin_towards(err, 0.0f, &m, &sp);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    uint32_t flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
    CHECK((flags & (HGDO_FLAG_UZ_FLOOR | HGDO_FLAG_TILT_LIMIT | HGDO_FLAG_THRUST_LIMIT)) == 0u);
    for (int i = 0; i < 3; i++) {
        CHECK_NEAR(out.u1_mps2[i], raw[i], REL_TOL * 10.0f);
    }
    float norm = sqrtf(raw[0] * raw[0] + raw[1] * raw[1] + raw[2] * raw[2]);
    CHECK_NEAR(out.thrust_cmd_n, p.mass_kg * norm, REL_TOL * p.mass_kg * 20.0f);
}

/* 20 m above: m |u| = 0.94 N > thrust_max 0.48 N -> exactly thrust_max; and with a raised
   thrust_min above the floor's m uz_min, the floored command is lifted to exactly thrust_min. */
static void thrust_clamp_gives_exactly_the_limits(void)
{
    hgdo_params_t p = paper();
    hgdo_controller_t c = controller_with(&p);
    const float up[3] = {0.0f, 0.0f, 20.0f};
    float raw[3];
    raw_command(&p, up, raw);
    CHECK(p.mass_kg * raw[2] > 1.5f * p.thrust_max_n);
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    at_origin_towards(up, 0.0f, &m, &sp);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    uint32_t flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
    CHECK((flags & HGDO_FLAG_THRUST_LIMIT) != 0u);
    CHECK(out.thrust_cmd_n == p.thrust_max_n);
    CHECK((flags & (HGDO_FLAG_UZ_FLOOR | HGDO_FLAG_TILT_LIMIT)) == 0u);

    p.thrust_min_n = 0.2f; /* > m uz_min = 0.082 N */
    c = controller_with(&p);
    const float down[3] = {0.0f, 0.0f, -20.0f};
    at_origin_towards(down, 0.0f, &m, &sp);
    flags = hgdo_smc_position(&c, &m, &sp, zero, &out);
    CHECK((flags & HGDO_FLAG_UZ_FLOOR) != 0u);
    CHECK((flags & HGDO_FLAG_THRUST_LIMIT) != 0u);
    CHECK(out.thrust_cmd_n == p.thrust_min_n);
}

/* The same shaping through the composite step: on an outer tick the flags reach
   out.event_flags, the mixer gets the clamped thrust, and every motor stays in [0, 1]. */
static void step_reports_every_clamp_on_the_outer_tick(void)
{
    hgdo_params_t p = paper();
    hgdo_controller_t c = controller_with(&p);
    /* far below and sideways: floor and cone together */
    const float err[3] = {30.0f, -40.0f, -50.0f};
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    at_origin_towards(err, 0.0f, &m, &sp);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    CHECK(hgdo_step(&c, &m, &sp, 0u, &out) == HGDO_OK);
    uint32_t want = HGDO_FLAG_OUTER_RAN | HGDO_FLAG_INNER_RAN | HGDO_FLAG_UZ_FLOOR |
                    HGDO_FLAG_TILT_LIMIT;
    CHECK((out.event_flags & want) == want);
    CHECK(out.u1_mps2[2] == p.uz_min_mps2);
    CHECK_NEAR(atan2f(norm2(out.u1_mps2[0], out.u1_mps2[1]), out.u1_mps2[2]), p.tilt_max_rad,
               ANGLE_TOL);
    float raw[3];
    raw_command(&p, err, raw); /* dhat = 0 on the first tick: the observer only stores x */
    CHECK_NEAR(out.u1_mps2[0] / out.u1_mps2[1], raw[0] / raw[1], REL_TOL); /* direction kept */
    /* the filtered reference starts at the command: the attitude loop tracks the cone angle */
    CHECK_NEAR(tilt_of(out.eta_ref_rad), p.tilt_max_rad, 1.0e-5f);

    /* far above: the thrust clamp, seen by the mixer */
    hgdo_reset(&c);
    const float up[3] = {0.0f, 0.0f, 50.0f};
    at_origin_towards(up, 0.0f, &m, &sp);
    memset(&out, 0, sizeof out);
    CHECK(hgdo_step(&c, &m, &sp, 0u, &out) == HGDO_OK);
    CHECK((out.event_flags & HGDO_FLAG_THRUST_LIMIT) != 0u);
    CHECK(out.thrust_cmd_n == p.thrust_max_n);
    CHECK(out.thrust_n <= p.thrust_max_n * (1.0f + REL_TOL));
    for (int i = 0; i < 4; i++) {
        CHECK(out.motor[i] >= 0.0f && out.motor[i] <= 1.0f);
    }
    /* on the next (inner-only) tick the outer flags are not repeated */
    CHECK(hgdo_step(&c, &m, &sp, 2u, &out) == HGDO_OK);
    CHECK((out.event_flags & (HGDO_FLAG_OUTER_RAN | HGDO_FLAG_THRUST_LIMIT)) == 0u);
}

int main(void)
{
    RUN_TEST(uz_floor_raises_uz_to_exactly_uz_min);
    RUN_TEST(uz_above_the_floor_is_untouched);
    RUN_TEST(tilt_cone_keeps_direction_and_angle_is_exact);
    RUN_TEST(tilt_cone_angle_follows_the_parameter);
    RUN_TEST(inside_the_cone_nothing_is_scaled);
    RUN_TEST(thrust_clamp_gives_exactly_the_limits);
    RUN_TEST(step_reports_every_clamp_on_the_outer_tick);
    return check_summary();
}
