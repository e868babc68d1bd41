/* Mixer (SPEC 5): X allocation in the firmware's motor order, prioritised desaturation, and the
   corrected "+" paper mixer. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "hgdo.h"

static hgdo_controller_t make_controller(void)
{
    hgdo_params_t p;
    hgdo_controller_t c;
    hgdo_params_preset(&p, HGDO_PRESET_CRAZYFLIE);
    hgdo_init(&c, &p);
    return c;
}

static void hover_splits_thrust_evenly(void)
{
    hgdo_controller_t c = make_controller();
    float motor[4], thrust, torque[3];
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    uint32_t flags = hgdo_mix_x(&c, 0.3f, zero, motor, &thrust, torque);
    CHECK(flags == 0u);
    for (int i = 0; i < 4; i++) {
        CHECK_NEAR(motor[i], 0.3f / 4.0f / 0.12f, 1e-6f); /* float32 rounding */
    }
    CHECK_NEAR(thrust, 0.3f, 1e-7f);
}

/* Signs against the geometry: M1 front-right (+a,-a), M2 rear-right, M3 rear-left,
   M4 front-left; M1/M3 react -z. */
static void motor_order_and_signs_follow_the_firmware(void)
{
    hgdo_controller_t c = make_controller();
    float motor[4], thrust, torque[3];
    const float roll[3] = {1e-3f, 0.0f, 0.0f}, pitch[3] = {0.0f, 1e-3f, 0.0f};
    const float yaw[3] = {0.0f, 0.0f, 1e-4f};
    hgdo_mix_x(&c, 0.3f, roll, motor, &thrust, torque);
    /* +tau_x (right side down) needs the left motors (+y: M3, M4) stronger */
    CHECK(motor[2] > motor[0] && motor[3] > motor[1] && motor[2] == motor[3]);
    hgdo_mix_x(&c, 0.3f, pitch, motor, &thrust, torque);
    /* +tau_y (nose down) needs the rear motors (-x: M2, M3) stronger */
    CHECK(motor[1] > motor[0] && motor[2] > motor[3] && motor[1] == motor[2]);
    hgdo_mix_x(&c, 0.3f, yaw, motor, &thrust, torque);
    /* +tau_z comes from the reaction of M2 and M4 */
    CHECK(motor[1] > motor[0] && motor[3] > motor[2] && motor[1] == motor[3]);
}

static void unsaturated_request_round_trips(void)
{
    hgdo_controller_t c = make_controller();
    float motor[4], thrust, torque[3];
    const float request[3] = {4e-4f, -3e-4f, 5e-5f};
    uint32_t flags = hgdo_mix_x(&c, 0.28f, request, motor, &thrust, torque);
    CHECK(flags == 0u);
    /* applied = requested to float32 rounding of the allocation (relative ~1e-6) */
    CHECK_NEAR(thrust, 0.28f, 1e-6f);
    CHECK_NEAR(torque[0], request[0], 1e-9f);
    CHECK_NEAR(torque[1], request[1], 1e-9f);
    CHECK_NEAR(torque[2], request[2], 1e-10f);
}

/* Deterministic pseudo-random numbers in [-1, 1] (no libc rand state). */
static float uniform(uint32_t *state)
{
    *state = *state * 1664525u + 1013904223u;
    return (float)(*state >> 8) * (2.0f / 16777216.0f) - 1.0f;
}

static void desaturation_keeps_limits_and_priority(void)
{
    /* desaturation alone: the dead zone (tested below) would zero the lowest motors of the
       random low-thrust requests and change the applied torque on purpose */
    hgdo_params_t p;
    hgdo_controller_t c;
    hgdo_params_preset(&p, HGDO_PRESET_CRAZYFLIE);
    p.motor_thrust_min_n = 0.0f;
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    const float a = 0.046f * 0.70710678f, kappa = 0.0069929f, fmax = 0.12f;
    uint32_t seed = 12345u;
    int rp_kept = 0, yaw_kept = 0;
    for (int n = 0; n < 20000; n++) {
        float thrust_req = 0.3f * (uniform(&seed) + 1.0f);          /* 0 .. 0.6 N */
        float request[3] = {uniform(&seed) * 0.008f, uniform(&seed) * 0.008f,
                            uniform(&seed) * 0.002f};
        float motor[4], thrust, torque[3];
        uint32_t flags = hgdo_mix_x(&c, thrust_req, request, motor, &thrust, torque);
        for (int i = 0; i < 4; i++) {
            CHECK(motor[i] >= 0.0f && motor[i] <= 1.0f);
        }
        float A = request[0] / (4.0f * a), B = request[1] / (4.0f * a);
        float Y = request[2] / (4.0f * kappa);
        int rp_fits = 2.0f * (fabsf(A) + fabsf(B)) <= fmax * 0.999f;
        if (rp_fits) {
            /* roll/pitch is the first priority: kept exactly whenever it alone fits */
            rp_kept++;
            CHECK(!(flags & HGDO_FLAG_RP_DESAT));
            CHECK_NEAR(torque[0], request[0], 2e-7f);
            CHECK_NEAR(torque[1], request[1], 2e-7f);
            float rp[4] = {-A - B, -A + B, A + B, A - B};
            float up = (Y > 0.0f) ? fmaxf(rp[1], rp[3]) : fmaxf(rp[0], rp[2]);
            float down = (Y > 0.0f) ? fminf(rp[0], rp[2]) : fminf(rp[1], rp[3]);
            if (up - down + 2.0f * fabsf(Y) <= fmax * 0.999f) {
                /* then yaw: kept whenever roll/pitch + yaw fit (collective gives way) */
                yaw_kept++;
                CHECK(!(flags & HGDO_FLAG_YAW_DESAT));
                CHECK_NEAR(torque[2], request[2], 2e-8f);
            }
        } else if (2.0f * (fabsf(A) + fabsf(B)) > fmax * 1.001f) {
            /* scaled down together: the roll/pitch direction is kept */
            CHECK(flags & HGDO_FLAG_RP_DESAT);
            CHECK_NEAR(torque[0] * request[1] - torque[1] * request[0], 0.0f, 1e-8f);
        }
        if (!(flags & HGDO_FLAG_THRUST_DESAT)) {
            CHECK_NEAR(thrust, thrust_req, 1e-6f);
        }
    }
    /* the sample covers both regimes (guards the test against a useless distribution) */
    printf("  roll/pitch fits alone: %d of 20000, with yaw too: %d\n", rp_kept, yaw_kept);
    CHECK(rp_kept > 2000 && yaw_kept > 1000 && rp_kept < 19000);
}

static void collective_gives_way_before_torque(void)
{
    hgdo_controller_t c = make_controller();
    float motor[4], thrust, torque[3];
    const float roll[3] = {2e-3f, 0.0f, 0.0f};
    /* 0.47 N is nearly full throttle: a roll torque only fits if thrust comes down */
    uint32_t flags = hgdo_mix_x(&c, 0.47f, roll, motor, &thrust, torque);
    CHECK(flags & HGDO_FLAG_THRUST_DESAT);
    CHECK(!(flags & HGDO_FLAG_RP_DESAT));
    CHECK_NEAR(torque[0], 2e-3f, 1e-8f);
    CHECK(thrust < 0.47f);
    CHECK_NEAR(fmaxf(fmaxf(motor[0], motor[1]), fmaxf(motor[2], motor[3])), 1.0f, 1e-6f);
}

static void plus_mixer_round_trips(void)
{
    hgdo_params_t p;
    hgdo_controller_t c;
    hgdo_params_preset(&p, HGDO_PRESET_PAPER);
    p.mixer = HGDO_MIXER_PLUS_PAPER;
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    float motor[4], thrust, torque[3];
    const float request[3] = {2e-4f, -1e-4f, 3e-5f};
    uint32_t flags = hgdo_mix_plus(&c, 0.27f, request, motor, &thrust, torque);
    CHECK(flags == 0u);
    /* float32 relative rounding (~1e-6) of W^2 values near 2e6 */
    CHECK_NEAR(thrust, 0.27f, 2e-6f);
    CHECK_NEAR(torque[0], request[0], 1e-8f);
    CHECK_NEAR(torque[1], request[1], 1e-8f);
    CHECK_NEAR(torque[2], request[2], 1e-8f);
    /* rotor 4 (+y) takes the positive roll torque, rotor 3 (-x) the positive pitch */
    const float roll[3] = {1e-4f, 0.0f, 0.0f};
    hgdo_mix_plus(&c, 0.27f, roll, motor, &thrust, torque);
    CHECK(motor[3] > motor[1] && motor[0] == motor[2]);
}

/* The firmware sends PWM 0 to a motor asked for less than THRUST_MIN (0.0128 N): the mixer
   zeroes that motor and reports the wrench of the forces actually produced. */
static void dead_zone_motor_produces_nothing(void)
{
    hgdo_controller_t c = make_controller();
    CHECK_NEAR(c.params.motor_thrust_min_n, 0.0128f, 0.0f);
    float motor[4], thrust, torque[3];
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    /* 0.01 N per motor, all below the minimum: nothing is produced */
    uint32_t flags = hgdo_mix_x(&c, 0.04f, zero, motor, &thrust, torque);
    for (int i = 0; i < 4; i++) {
        CHECK(motor[i] == 0.0f);
    }
    CHECK(thrust == 0.0f && torque[0] == 0.0f && torque[1] == 0.0f && torque[2] == 0.0f);
    CHECK(flags & HGDO_FLAG_DEAD_ZONE);
    /* roll torque with A = 0.015 N: M1, M2 at 0.025 - 0.015 = 0.010 N (dead), M3, M4 at
       0.040 N; applied thrust 0.08 N, roll torque a (0.08 N), no yaw from the pair M3/M4 */
    const float a = 0.046f * 0.70710678f;
    const float roll[3] = {4.0f * a * 0.015f, 0.0f, 0.0f};
    flags = hgdo_mix_x(&c, 0.1f, roll, motor, &thrust, torque);
    CHECK(motor[0] == 0.0f && motor[1] == 0.0f);
    CHECK_NEAR(motor[2], 0.04f / 0.12f, 1e-6f); /* float32 rounding of the allocation */
    CHECK_NEAR(motor[3], 0.04f / 0.12f, 1e-6f);
    CHECK_NEAR(thrust, 0.08f, 1e-7f);
    CHECK_NEAR(torque[0], a * 0.08f, 1e-8f);
    CHECK_NEAR(torque[1], 0.0f, 1e-9f);
    CHECK_NEAR(torque[2], 0.0f, 1e-10f);
    CHECK(flags & HGDO_FLAG_DEAD_ZONE);
    /* at exactly the minimum the motor runs (below means strictly below) */
    flags = hgdo_mix_x(&c, 4.0f * 0.0128f, zero, motor, &thrust, torque);
    CHECK(motor[0] > 0.0f && !(flags & HGDO_FLAG_DEAD_ZONE));
    CHECK_NEAR(thrust, 4.0f * 0.0128f, 1e-7f);
}

/* Saturated at both ends (thrust far above what fits, roll/pitch/yaw beyond the spread): after
   the collective is clamped high a motor can round above fmax while another sits below fmin.
   Over random such requests: every motor in [0, 1], none running below the minimum (0 or at
   least fmin, up to the float32 rounding of force / fmax), and a motor at 0 always flagged. */
static void saturated_mixes_keep_the_dead_zone(void)
{
    hgdo_controller_t c = make_controller();
    const float fmax = c.params.motor_thrust_max_n, fmin = c.params.motor_thrust_min_n;
    CHECK(fmin > 0.0f);
    uint32_t state = 0x2545f491u, both_ends = 0u;
    for (int n = 0; n < 200000; n++) {
        float u[4];
        for (int k = 0; k < 4; k++) {
            state = state * 1664525u + 1013904223u; /* LCG: the same draws everywhere */
            u[k] = (float)(state >> 8) * 0x1p-24f * 2.0f - 1.0f;
        }
        const float thrust = 4.0f * fmax * (1.5f + u[0]);
        const float torque[3] = {0.02f * u[1], 0.02f * u[2], 0.002f * u[3]};
        float motor[4], thrust_applied, torque_applied[3];
        uint32_t flags = hgdo_mix_x(&c, thrust, torque, motor, &thrust_applied, torque_applied);
        for (int i = 0; i < 4; i++) {
            CHECK(motor[i] >= 0.0f && motor[i] <= 1.0f);
            /* 1e-6 relative: force * (1/fmax) rounds twice */
            CHECK(motor[i] == 0.0f || motor[i] * fmax >= fmin * (1.0f - 1e-6f));
            CHECK(motor[i] != 0.0f || (flags & HGDO_FLAG_DEAD_ZONE));
        }
        both_ends += (flags & HGDO_FLAG_THRUST_DESAT) && (flags & HGDO_FLAG_DEAD_ZONE);
    }
    printf("saturated mixes: %u of 200000 clamped high with a motor in the dead zone\n",
           (unsigned)both_ends);
    CHECK(both_ends > 1000u); /* the draws reach the case */
}

static void plus_mixer_dead_zone(void)
{
    hgdo_params_t p;
    hgdo_controller_t c;
    hgdo_params_preset(&p, HGDO_PRESET_PAPER);
    CHECK(p.motor_thrust_min_n == 0.0f); /* the paper reproduction has no dead zone */
    p.mixer = HGDO_MIXER_PLUS_PAPER;
    p.motor_thrust_min_n = 0.0128f;
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    float motor[4], thrust, torque[3];
    /* roll torque l (F4 - F2) with F2 = 0.025 - 0.015 (dead), F4 = 0.04: tx = l 0.03 */
    const float roll[3] = {0.092f * 0.03f, 0.0f, 0.0f};
    uint32_t flags = hgdo_mix_plus(&c, 0.1f, roll, motor, &thrust, torque);
    CHECK(motor[1] == 0.0f && motor[3] > 0.0f && motor[0] > 0.0f);
    CHECK(flags & HGDO_FLAG_DEAD_ZONE);
    /* rotors 1, 3, 4 produce 0.025, 0.025, 0.04 N: 0.09 N (float32 rounding of W^2 ~1e6) */
    CHECK_NEAR(thrust, 0.09f, 2e-6f);
    CHECK_NEAR(torque[0], 0.092f * 0.04f, 2e-7f);
}

static void dead_zone_param_is_validated(void)
{
    char msg[96];
    hgdo_params_t p;
    hgdo_params_preset(&p, HGDO_PRESET_CRAZYFLIE);
    p.motor_thrust_min_n = -0.001f;
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_ERR_PARAM);
    CHECK(strncmp(msg, "motor_thrust_min_n: ", 20) == 0);
    p.motor_thrust_min_n = p.motor_thrust_max_n;
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_ERR_PARAM);
    CHECK(strncmp(msg, "motor_thrust_min_n: ", 20) == 0);
    p.motor_thrust_min_n = NAN;
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_ERR_PARAM);
    CHECK(strncmp(msg, "motor_thrust_min_n: ", 20) == 0);
}

int main(void)
{
    RUN_TEST(hover_splits_thrust_evenly);
    RUN_TEST(motor_order_and_signs_follow_the_firmware);
    RUN_TEST(unsaturated_request_round_trips);
    RUN_TEST(desaturation_keeps_limits_and_priority);
    RUN_TEST(collective_gives_way_before_torque);
    RUN_TEST(plus_mixer_round_trips);
    RUN_TEST(dead_zone_motor_produces_nothing);
    RUN_TEST(saturated_mixes_keep_the_dead_zone);
    RUN_TEST(plus_mixer_dead_zone);
    RUN_TEST(dead_zone_param_is_validated);
    return check_summary();
}
