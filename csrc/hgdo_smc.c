/*
 * hgdo_smc.c - sliding mode control laws of the paper (eq:s, eq:u, eq:u2, eq:u3; SPEC 4) and
 * the Euler kinematics x4 = H(eta) omega (eq:H).
 *
 * Errors are e = x_d - x with all gains positive (SPEC 1). The sign function of eq:u is
 * replaced by sat(s/mu), as the paper does in its experiments. The laws' bodies are
 * hgdo_smc_position_body and hgdo_smc_attitude_inline (hgdo_modules.h), which the step
 * inlines.
 */
#include "hgdo_modules.h"

void hgdo_euler_rates(const float eta_rad[3], const float gyro_radps[3], float eta_dot[3])
{
    hgdo_trig_t t;
    hgdo_sincosf(eta_rad[0], &t.sphi, &t.cphi);
    hgdo_sincosf(eta_rad[1], &t.sth, &t.cth);
    t.spsi = 0.0f; /* unused by H(eta) */
    t.cpsi = 1.0f;
    hgdo_euler_rates_inline(&t, gyro_radps, eta_dot);
}

uint32_t hgdo_smc_position(const hgdo_controller_t *c, const hgdo_measurement_t *m,
                           const hgdo_setpoint_t *sp, const float dhat1_mps2[3],
                           hgdo_output_t *out)
{
    /* in_step = 0: c is only read (the cast drops const for the shared body, which writes
       through c only when in_step) */
    return hgdo_smc_position_body((hgdo_controller_t *)c, m, sp, dhat1_mps2, out, 0);
}

void hgdo_smc_attitude(const hgdo_controller_t *c, const float eta_rad[3],
                       const float eta_dot_radps[3], const float ref_rad[3],
                       const float ref_dot_radps[3], const float ref_ddot_radps2[3],
                       const float dhat2_radps2[3], hgdo_output_t *out)
{
    hgdo_smc_attitude_inline(c, eta_rad, eta_dot_radps, ref_rad, ref_dot_radps, ref_ddot_radps2,
                             dhat2_radps2, out);
}
