/*
 * hgdo_smc.c - sliding mode control laws of the paper (eq:s, eq:u, eq:u2, eq:u3; SPEC 4) and
 * the Euler kinematics x4 = H(eta) omega (eq:H).
 *
 * Errors are e = x_d - x with all gains positive (SPEC 1). The sign function of eq:u is
 * replaced by sat(s/mu), as the paper does in its experiments. The attitude law's body is
 * hgdo_smc_attitude_inline (hgdo_modules.h), which the step inlines.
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

/* cos(theta_d) out of line: inline, its temporaries across hgdo_smc_position's atan2 calls
   took that frame from 48 to 104 bytes and the as-flown stack past its budget (480 > 464 B);
   measured again after the outer-tick trim: 6 instructions fewer per full tick for 40 B more
   stack (frame 40 -> 80 B). The argument comes from hgdo_atan2f_in_domain or atan2f:
   |theta| <= pi, or NaN. */
static __attribute__((noinline)) float hgdo_cos_of_atan2(float theta)
{
    float s, c;
    hgdo_sincosf_in_domain(theta, &s, &c);
    return c;
}

/* The body of hgdo_smc_position; from the step (in_step), also the held command into c
   (eta_cmd_rad, thrust_cmd_n) and the yaw's sin/cos without the domain check (hgdo_step's
   input check has limited |yaw| to 100 rad, inside hgdo_sincosf's domain: the same bits). */
HGDO_INLINE uint32_t hgdo_smc_position_body(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                            const hgdo_setpoint_t *sp,
                                            const float dhat1_mps2[3], hgdo_output_t *out,
                                            int in_step)
{
    const hgdo_params_t *p = &c->params;
    const hgdo_derived_t *d = &c->derived;
    uint32_t flags = 0u;
    float u[3], s1[3];
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        float e = sp->position_m[i] - m->position_m[i];
        float e_dot = sp->velocity_mps[i] - m->velocity_mps[i];
        float lambda = p->lambda1[i];
        /* eq:u: u1 = x1d'' + g - dhat1 + lam1 e1' + k1 sat(s1/mu1) + L1 s1, its first terms
           before s (the same sums in the same order): e1' is then free for s's accumulate */
        float u_head = sp->acceleration_mps2[i] - dhat1_mps2[i] + lambda * e_dot;
        float s = e_dot + lambda * e; /* eq:s */
        s1[i] = s;
        u[i] = u_head + p->k1[i] * hgdo_satf(s * d->inv_mu1[i]) + p->gain_l1[i] * s;
    }
    /* stored after the loop: no store to out between the loads (out may alias them for the
       compiler) */
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->s1[i] = s1[i];
    }
    u[2] += p->gravity_mps2;

    /* 1. never command inverted flight (keeps atan2 on its principal branch) */
    if (u[2] < p->uz_min_mps2) {
        u[2] = p->uz_min_mps2;
        flags |= HGDO_FLAG_UZ_FLOOR;
    }
    /* 2. tilt cone: |(ux, uy)| <= uz tan(tilt_max), direction kept */
    /* ux^2 + uy^2 kept for T below: the same sum, recomputed only where the cone scaled */
    float horizontal_sq = u[0] * u[0] + u[1] * u[1];
    float horizontal = sqrtf(horizontal_sq);
    float horizontal_max = u[2] * d->tan_tilt_max;
    if (horizontal > horizontal_max) {
        float scale = horizontal_max / horizontal;
        u[0] *= scale;
        u[1] *= scale;
        horizontal_sq = u[0] * u[0] + u[1] * u[1];
        flags |= HGDO_FLAG_TILT_LIMIT;
    }
    /* 4. T = m |u| (= m uz/(c(phi_d) c(theta_d)) without the division), clamped; before the
       angles, which do not need it, so that u and T are stored and free their registers
       across the atan2 calls */
    float thrust = p->mass_kg * sqrtf(horizontal_sq + u[2] * u[2]);
    if (thrust > p->thrust_max_n || thrust < p->thrust_min_n) {
        thrust = hgdo_clampf(thrust, p->thrust_min_n, p->thrust_max_n);
        flags |= HGDO_FLAG_THRUST_LIMIT;
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->u1_mps2[i] = u[i];
    }
    out->thrust_cmd_n = thrust;
    if (in_step) {
        c->thrust_cmd_n = thrust;
    }
    /* 3. eq:u3 with atan2: theta_d, then phi_d */
    const float yaw = sp->yaw_rad;
    float spsi, cpsi;
    if (in_step) {
        hgdo_sincosf_in_domain(yaw, &spsi, &cpsi);
    } else {
        hgdo_sincosf(yaw, &spsi, &cpsi);
    }
    /* hgdo_atan2f_positive_x twice with its tests written out (keep them the same as there):
       x's (0 < uz < Inf, on the pattern) made once for both, y's (finite) per call */
    const float uz = u[2];
    float y_theta = u[0] * cpsi + u[1] * spsi;
    float y_phi = u[0] * spsi - u[1] * cpsi;
    float theta_d, phi_d;
    if (hgdo_float_bits(uz) - 1u < 0x7f7fffffu) {
        theta_d = hgdo_magnitude_bits(y_theta) < hgdo_magnitude_bits(INFINITY)
                      ? hgdo_atan2f_in_domain(y_theta, uz)
                      : atan2f(y_theta, uz);
        y_phi = hgdo_cos_of_atan2(theta_d) * y_phi;
        phi_d = hgdo_magnitude_bits(y_phi) < hgdo_magnitude_bits(INFINITY)
                    ? hgdo_atan2f_in_domain(y_phi, uz)
                    : atan2f(y_phi, uz);
    } else {
        theta_d = atan2f(y_theta, uz);
        phi_d = atan2f(hgdo_cos_of_atan2(theta_d) * y_phi, uz);
    }
    out->eta_cmd_rad[0] = phi_d;
    out->eta_cmd_rad[1] = theta_d;
    const float yaw_cmd = hgdo_wrap_pi(yaw);
    out->eta_cmd_rad[2] = yaw_cmd;
    if (in_step) {
        c->eta_cmd_rad[0] = phi_d;
        c->eta_cmd_rad[1] = theta_d;
        c->eta_cmd_rad[2] = yaw_cmd;
    }
    return flags;
}

uint32_t hgdo_smc_position(const hgdo_controller_t *c, const hgdo_measurement_t *m,
                           const hgdo_setpoint_t *sp, const float dhat1_mps2[3],
                           hgdo_output_t *out)
{
    /* in_step = 0: c is only read (the cast drops const for the shared body, which writes
       through c only when in_step) */
    return hgdo_smc_position_body((hgdo_controller_t *)c, m, sp, dhat1_mps2, out, 0);
}

uint32_t hgdo_smc_position_step(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                const hgdo_setpoint_t *sp, const float dhat1_mps2[3],
                                hgdo_output_t *out)
{
    return hgdo_smc_position_body(c, m, sp, dhat1_mps2, out, 1);
}

void hgdo_smc_attitude(const hgdo_controller_t *c, const float eta_rad[3],
                       const float eta_dot_radps[3], const float ref_rad[3],
                       const float ref_dot_radps[3], const float ref_ddot_radps2[3],
                       const float dhat2_radps2[3], hgdo_output_t *out)
{
    hgdo_smc_attitude_inline(c, eta_rad, eta_dot_radps, ref_rad, ref_dot_radps, ref_ddot_radps2,
                             dhat2_radps2, out);
}
