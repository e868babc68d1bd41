/* The attitude law's yaw error across +-pi (eq:s with the error wrapped, SPEC 4) and the X
   mixer at its limits (SPEC 5): roll/pitch desaturation uses the whole motor range, and the
   collective gives way so the top motor sits exactly at fmax with the torque intact. The paper
   preset is used for the mixer cases: no motor dead zone, so the motors' lower end is 0. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "check.h"
#include "hgdo.h"

static hgdo_controller_t make_controller(int32_t preset)
{
    hgdo_params_t p;
    hgdo_controller_t c;
    hgdo_params_preset(&p, preset);
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    return c;
}

/* Yaw reference 3.0 rad, vehicle at -3.0 rad: the error is 6.0 - 2 pi = -0.283 rad (the short
   way, through pi), not +6.0; s2 = lambda2 e and the yaw torque pushes the negative way. */
static void attitude_yaw_error_takes_the_short_way(void)
{
    hgdo_controller_t c = make_controller(HGDO_PRESET_CRAZYFLIE);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    const float signs[2] = {1.0f, -1.0f};
    for (int k = 0; k < 2; k++) {
        const float ref[3] = {0.0f, 0.0f, 3.0f * signs[k]};
        const float eta[3] = {0.0f, 0.0f, -3.0f * signs[k]};
        hgdo_output_t out;
        memset(&out, 0, sizeof out);
        hgdo_smc_attitude(&c, eta, zero, ref, zero, zero, zero, &out);
        float short_way = (6.0f - 2.0f * HGDO_PI_CHECK) * signs[k];
        /* float32: 6.0 - 2 pi resolved to ~5e-7; times lambda2 = 4 */
        CHECK_NEAR(out.s2[2], c.params.lambda2[2] * short_way, 1e-5f);
        CHECK(out.torque_cmd_nm[2] * short_way > 0.0f);
        CHECK(out.s2[0] == 0.0f && out.s2[1] == 0.0f);
    }
}

static float spread_of(const float force[4], float *lowest, float *highest)
{
    float lo = force[0], hi = force[0];
    for (int i = 1; i < 4; i++) {
        lo = (force[i] < lo) ? force[i] : lo;
        hi = (force[i] > hi) ? force[i] : hi;
    }
    *lowest = lo;
    *highest = hi;
    return hi - lo;
}

/* Roll/pitch beyond what the motors can give: scaled down just enough, so the forces span the
   whole range [0, fmax] and the roll/pitch ratio is kept. */
static void rp_desaturation_uses_the_whole_motor_range(void)
{
    hgdo_controller_t c = make_controller(HGDO_PRESET_PAPER);
    const float fmax = c.params.motor_thrust_max_n;
    const float torque[3] = {1.0e-2f, 5.0e-3f, 0.0f}; /* 3x more than fits */
    float motor[4], thrust, applied[3];
    uint32_t flags = hgdo_mix_x(&c, 0.24f, torque, motor, &thrust, applied);
    CHECK((flags & HGDO_FLAG_RP_DESAT) != 0u);
    float force[4], lo, hi;
    for (int i = 0; i < 4; i++) {
        force[i] = motor[i] * fmax;
    }
    /* float32 rounding of a few sums of ~0.1 N: 1e-7 relative to fmax is ~2 ulp */
    CHECK_NEAR(spread_of(force, &lo, &hi), fmax, 1e-6f * fmax);
    CHECK_NEAR(lo, 0.0f, 1e-6f * fmax);
    CHECK_NEAR(hi, fmax, 1e-6f * fmax);
    CHECK_NEAR(applied[0] / applied[1], 2.0f, 1e-5f);
}

/* Near full thrust with a small roll torque: the collective moves down just enough that the
   top motor is exactly at fmax, and the torque is delivered in full. */
static void collective_gives_way_so_the_top_motor_is_exactly_at_fmax(void)
{
    hgdo_controller_t c = make_controller(HGDO_PRESET_PAPER);
    const float fmax = c.params.motor_thrust_max_n;
    const float torque[3] = {2.0e-4f, 0.0f, 0.0f};
    float motor[4], thrust, applied[3];
    uint32_t flags = hgdo_mix_x(&c, 0.475f, torque, motor, &thrust, applied);
    CHECK((flags & HGDO_FLAG_THRUST_DESAT) != 0u);
    CHECK((flags & (HGDO_FLAG_RP_DESAT | HGDO_FLAG_YAW_DESAT)) == 0u);
    float force[4], lo, hi;
    for (int i = 0; i < 4; i++) {
        force[i] = motor[i] * fmax;
    }
    spread_of(force, &lo, &hi);
    CHECK_NEAR(hi, fmax, 1e-6f * fmax);
    CHECK(thrust < 0.475f);
    /* the torque is not what gave way: equal to the request to float32 rounding */
    CHECK_NEAR(applied[0], torque[0], 1e-5f * torque[0]);
    CHECK_NEAR(applied[1], 0.0f, 1e-9f);
    CHECK_NEAR(applied[2], 0.0f, 1e-9f);
}

int main(void)
{
    RUN_TEST(attitude_yaw_error_takes_the_short_way);
    RUN_TEST(rp_desaturation_uses_the_whole_motor_range);
    RUN_TEST(collective_gives_way_so_the_top_motor_is_exactly_at_fmax);
    return check_summary();
}
