/*
 * hgdo_modules.h - bodies of the attitude loop's modules, inline (not public).
 *
 * hgdo_step's inner tick inlines them (HGDO_INLINE): on the Cortex-M4 each call costs 10-15
 * instructions of argument passing and register saves, and inline the values stay in
 * registers from one module to the next. The public functions (hgdo_ref_step,
 * hgdo_smc_attitude, hgdo_mix_x, and hgdo_observer_update in its common case) are these
 * bodies.
 */
#ifndef HGDO_MODULES_H
#define HGDO_MODULES_H

#include "hgdo_internal.h"


/* The common case of hgdo_observer_update: an HGDO (also computed, for the logs, when the law
   ignores it: observer OFF) with a sample before and no resync, dhat+ = a dhat + b w +
   c (x+ - x) (SPEC 3). 1 if it was this case, else 0 and o is unchanged. */
HGDO_INLINE int hgdo_observer_step_hgdo(hgdo_observer_t *o, const hgdo_observer_coef_t *k,
                                        const float x[3], const float w[3], float dhat[3])
{
    if (!(k->kind <= HGDO_OBSERVER_HGDO && o->initialised == 1)) {
        return 0;
    }
    /* x, w and the coefficients in locals: every store to o may alias them for the compiler */
    const float x_now[3] = {x[0], x[1], x[2]};
    const float w_now[3] = {w[0], w[1], w[2]};
    const float a = k->a, b = k->b, c = k->c;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        dhat[i] = a * o->dhat[i] + b * w_now[i] + c * (x_now[i] - o->x_prev[i]);
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        o->dhat[i] = dhat[i];
        o->x_prev[i] = x_now[i];
    }
    return 1;
}

/* hgdo_observer_step_hgdo without the copy of the new estimate. */
HGDO_INLINE int hgdo_observer_update_hgdo(hgdo_observer_t *o, const hgdo_observer_coef_t *k,
                                          const float x[3], const float w[3])
{
    float dhat[3];
    return hgdo_observer_step_hgdo(o, k, x, w, dhat);
}

/* Smallest |cos(theta)| used in H(eta): keeps eta' finite at (and past) gimbal lock. */
#define HGDO_MIN_COS_THETA 1.0e-3f

/* x4 = H(eta) omega (eq:H) for |cos(theta)| >= HGDO_MIN_COS_THETA (or NaN): the inner tick
   when hgdo_trig_all_k0 holds (cos(theta) >= 0.71), else after hgdo_euler_rates_inline's
   clamp. */
HGDO_INLINE void hgdo_euler_rates_unclamped(const hgdo_trig_t *t, float cth,
                                            const float gyro_radps[3], float eta_dot[3])
{
    float sphi = t->sphi, cphi = t->cphi, sth = t->sth;
    float inv_cth = 1.0f / cth;
    float q = gyro_radps[1], r = gyro_radps[2];
    float yaw_part = (sphi * q + cphi * r) * inv_cth; /* psi' = (s(phi) q + c(phi) r)/c(theta) */
    eta_dot[0] = gyro_radps[0] + yaw_part * sth;      /* phi' = p + s(phi)t(theta) q + ... */
    eta_dot[1] = cphi * q - sphi * r;
    eta_dot[2] = yaw_part;
}

/* x4 = H(eta) omega (eq:H) from the shared sin/cos (the inner tick, hgdo_euler_rates). */
HGDO_INLINE void hgdo_euler_rates_inline(const hgdo_trig_t *t, const float gyro_radps[3],
                                         float eta_dot[3])
{
    float cth = t->cth;
    /* |cth| < min -> +-min, on the bit patterns: -0 takes +min (it compares >= 0), NaN is
       left as it is (every compare with it fails) */
    if (hgdo_magnitude_bits(cth) < hgdo_magnitude_bits(HGDO_MIN_COS_THETA)) {
        cth = (cth < 0.0f) ? -HGDO_MIN_COS_THETA : HGDO_MIN_COS_THETA;
    }
    hgdo_euler_rates_unclamped(t, cth, gyro_radps, eta_dot);
}

/* Reference filter step (SPEC 4), hgdo_ref_step; the derivation is in hgdo_observer.c.
   two_wn_in is 2 k->wn (exact; the step passes hgdo_derived_t.ref_two_wn). */
HGDO_INLINE void hgdo_ref_step_inline(hgdo_ref_filter_t *f, const hgdo_ref_coef_t *k,
                                      float two_wn_in, const float cmd[3], float value[3],
                                      float rate[3], float accel[3])
{
    /* coefficients in locals: the stores below may alias k as far as the compiler knows */
    const float phi11 = k->phi11, phi12 = k->phi12, phi21 = k->phi21, phi22 = k->phi22;
    const float wn_sq = k->wn_sq, two_wn = two_wn_in;
    float c[3] = {cmd[0], cmd[1], cmd[2]};
    float v[3], r[3]; /* r_f and r_f' after the step, kept in registers */
    if (!f->initialised) {
        /* Start at the command, at rest: no transient from an arbitrary initial value. */
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            v[i] = c[i];
            r[i] = 0.0f;
        }
        f->initialised = 1;
    } else {
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            float offset = f->value[i] - c[i];
            if (i == 2) {
                offset = hgdo_wrap_pi(offset); /* yaw: follow the short way round */
            }
            float rate_now = f->rate[i];
            float next_offset = phi11 * offset + phi12 * rate_now;
            r[i] = phi21 * offset + phi22 * rate_now;
            v[i] = c[i] + next_offset;
        }
        v[2] = hgdo_wrap_pi(v[2]);
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        f->value[i] = v[i];
        f->rate[i] = r[i];
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        float offset = v[i] - c[i];
        if (i == 2) {
            offset = hgdo_wrap_pi(offset);
        }
        value[i] = v[i];
        rate[i] = r[i];
        accel[i] = -wn_sq * offset - two_wn * r[i];
    }
}

/* Attitude law (eq:s, eq:u) into s2 and torque (tau = J u2); every input is read before
   either is written. f2_coef is c->derived.f2_coef (the inner tick's copy in registers: its
   stores to out may alias c for the compiler). */
HGDO_INLINE void hgdo_smc_attitude_to(const hgdo_controller_t *c, const float f2_coef[3],
                                      const float eta_rad[3], const float eta_dot_radps[3],
                                      const float ref_rad[3],
                                      const float ref_dot_radps[3],
                                      const float ref_ddot_radps2[3],
                                      const float dhat2_radps2[3], float s2_out[3],
                                      float torque_out[3])
{
    const hgdo_params_t *p = &c->params;
    const hgdo_derived_t *d = &c->derived;
    const float eta_dot[3] = {eta_dot_radps[0], eta_dot_radps[1], eta_dot_radps[2]};
    /* f2(x4) of eq:statespaceform: gyroscopic coupling of the Euler-rate model */
    float f2[3];
    f2[0] = f2_coef[0] * eta_dot[1] * eta_dot[2];
    f2[1] = f2_coef[1] * eta_dot[0] * eta_dot[2];
    f2[2] = f2_coef[2] * eta_dot[0] * eta_dot[1];
    float s2[3], torque[3];
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        float e = ref_rad[i] - eta_rad[i];
        if (i == 2) {
            e = hgdo_wrap_pi(e); /* yaw error the short way round */
        }
        float e_dot = ref_dot_radps[i] - eta_dot[i];
        float lambda = p->lambda2[i];
        /* eq:u: u2 = x3d'' - f2(x4) - dhat2 + lam2 e2' + k2 sat(s2/mu2) + L2 s2, its first
           terms before s (the same sums in the same order): e2' is then free for s's
           accumulate, no copy (on the yaw axis; GCC schedules the others as before) */
        float u_head = ref_ddot_radps2[i] - f2[i] - dhat2_radps2[i] + lambda * e_dot;
        float s = e_dot + lambda * e; /* eq:s */
        s2[i] = s;
        float u2 = u_head + p->k2[i] * hgdo_satf_branch(s * d->inv_mu2[i]) + p->gain_l2[i] * s;
        torque[i] = p->inertia_kgm2[i] * u2; /* tau = J u2 */
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        s2_out[i] = s2[i];
        torque_out[i] = torque[i];
    }
}

/* Attitude law (eq:s, eq:u), hgdo_smc_attitude: the results stored at the end (the inputs may
   be fields of out). */
HGDO_INLINE void hgdo_smc_attitude_inline(const hgdo_controller_t *c, const float eta_rad[3],
                                          const float eta_dot_radps[3], const float ref_rad[3],
                                          const float ref_dot_radps[3],
                                          const float ref_ddot_radps2[3],
                                          const float dhat2_radps2[3], hgdo_output_t *out)
{
    float s2[3], torque[3];
    hgdo_smc_attitude_to(c, c->derived.f2_coef, eta_rad, eta_dot_radps, ref_rad,
                         ref_dot_radps, ref_ddot_radps2, dhat2_radps2, s2, torque);
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        out->s2[i] = s2[i];
        out->torque_cmd_nm[i] = torque[i];
    }
}

/* X mixer (SPEC 5), hgdo_mix_x; the allocation and its desaturation are in hgdo_mixer.c. */
HGDO_INLINE void hgdo_forces_to_wrench_x(const hgdo_controller_t *c, const float force[4],
                                    float *thrust_n, float torque_nm[3])
{
    float a = c->derived.mix_arm;
    float kappa = c->params.thrust_to_torque_m;
    *thrust_n = force[0] + force[1] + force[2] + force[3];
    torque_nm[0] = a * (-force[0] - force[1] + force[2] + force[3]);
    torque_nm[1] = a * (-force[0] + force[1] + force[2] - force[3]);
    torque_nm[2] = kappa * (-force[0] + force[1] - force[2] + force[3]);
}

HGDO_INLINE uint32_t hgdo_mix_x_inline(const hgdo_controller_t *c, float thrust_n,
                                       const float torque_nm[3], float motor[4],
                                       float *thrust_applied_n, float torque_applied_nm[3])
{
    const float fmax = c->params.motor_thrust_max_n;
    uint32_t flags = 0u;
    float roll_part = torque_nm[0] * c->derived.inv_4arm;
    float pitch_part = torque_nm[1] * c->derived.inv_4arm;
    float yaw_part = torque_nm[2] * c->derived.inv_4kappa;

    /* 1. roll/pitch alone must fit */
    float rp_spread = 2.0f * (fabsf(roll_part) + fabsf(pitch_part));
    if (rp_spread > fmax) {
        float scale = fmax / rp_spread;
        HGDO_KEEP_BRANCH(scale);
        roll_part *= scale;
        pitch_part *= scale;
        flags |= HGDO_FLAG_RP_DESAT;
    }
    float rp[4];
    rp[0] = -roll_part - pitch_part;
    rp[1] = -roll_part + pitch_part;
    rp[2] = roll_part + pitch_part;
    rp[3] = roll_part - pitch_part;
    /* Rounding is symmetric in sign, so rp[0] = -rp[2] and rp[1] = -rp[3] exactly: each pair
       that yaw moves together (M1/M3 down, M2/M4 up for Y > 0) lies at +-|rp[2]|, +-|rp[3]|. */
    const float half_13 = fabsf(rp[2]), half_24 = fabsf(rp[3]);

    /* 2. yaw: only the pairs yaw drives apart can exceed fmax (step 1 made every rp difference
       fit): spread(rp + s yaw) <= fmax  <=>  up_max - down_min + 2 s |Y| <= fmax, and
       up_max - down_min = |rp[2]| + |rp[3]| for either sign of Y (max and min of a pair at
       +-r are |r| and -|r|: the same value and rounding as the max/min of the pair). */
    float yaw_abs = fabsf(yaw_part);
    float room = fmax - (half_24 + half_13);
    /* Y = 0 is left alone (room may be a rounding below 0): tested second, as it seldom is */
    if (2.0f * yaw_abs > room && yaw_abs > 0.0f) {
        yaw_part *= hgdo_clampf(room / (2.0f * yaw_abs), 0.0f, 1.0f);
        flags |= HGDO_FLAG_YAW_DESAT;
    }
    float mix[4];
    mix[0] = rp[0] - yaw_part;
    mix[1] = rp[1] + yaw_part;
    mix[2] = rp[2] - yaw_part;
    mix[3] = rp[3] + yaw_part;

    /* 3. collective: shift T/4 so that the lowest motor is >= 0 and the highest <= fmax */
    float collective = 0.25f * thrust_n;
    /* Rounding is monotonic: of mix[0] = -rp[2] - Y and mix[2] = rp[2] - Y the larger is
       |rp[2]| - Y and the smaller -|rp[2]| - Y (mix[1], mix[3]: -+|rp[3]| + Y), so these are
       the values the max/min of the four would pick; and rounding is symmetric, so
       -min(-|rp[2]| - Y, -|rp[3]| + Y) = max(|rp[2]| + Y, |rp[3]| - Y) (the same choice of
       the two, NaN included). Only the sign of a zero may differ, which changes nothing but
       the clamp to collective_lo when collective < 0, taken exactly below: fmax - mix_max is
       fmax either way, the tests and force_lo below only compare, and for collective >= 0
       the clamp returns collective_lo only when it exceeds collective, i.e. is not 0. */
    float mix_max = hgdo_maxf(half_13 - yaw_part, half_24 + yaw_part);
    float collective_lo = hgdo_maxf(half_13 + yaw_part, half_24 - yaw_part); /* -min(mix) */
    const float collective_hi = fmax - mix_max;
    /* hgdo_clampf(collective, collective_lo, collective_hi), its two cases apart */
    if (collective < collective_lo) {
        if (collective < 0.0f) {
            /* a negative thrust command (only from a direct call): the exact max/min, zeros
               too (collective_hi is the same) */
            mix_max = hgdo_maxf(hgdo_maxf(mix[0], mix[1]), hgdo_maxf(mix[2], mix[3]));
            collective_lo = -hgdo_minf(hgdo_minf(mix[0], mix[1]), hgdo_minf(mix[2], mix[3]));
        }
        collective = collective_lo;
        flags |= HGDO_FLAG_THRUST_DESAT;
    } else if (collective > collective_hi) {
        collective = collective_hi;
        HGDO_KEEP_BRANCH(collective);
        flags |= HGDO_FLAG_THRUST_DESAT;
    }

    /* The clip to [0, fmax] (it only removes rounding: the steps above already fit the range)
       and the dead zone, per motor: hgdo_motor_force. With 0 <= fmin < fmax (validated) that
       is f < fmin -> 0, flagged when fmin > 0 (below 0 the clip makes it 0 first, which the
       dead zone then flags only if fmin > 0), else min(f, fmax). Rounding is monotonic, so
       the lowest and the highest force are collective + min(mix) and collective + mix_max:
       they say whether any motor is flagged or changed at all. */
    float force[4];
    const float inv_fmax = c->derived.inv_motor_thrust_max;
    const float fmin = c->params.motor_thrust_min_n;
    /* force_lo = collective + min(mix): x - (-y) is x + y exactly */
    const float force_lo = collective - collective_lo, force_hi = collective + mix_max;
    if (force_lo >= fmin && force_hi <= fmax) {
        HGDO_UNROLL
        for (int i = 0; i < 4; i++) {
            force[i] = collective + mix[i];
        }
    } else if (force_hi <= fmax) {
        /* some motor below fmin (force_lo is not NaN: force_hi is not), none above fmax */
        if (fmin > 0.0f) {
            flags |= HGDO_FLAG_DEAD_ZONE;
        }
        HGDO_UNROLL
        for (int i = 0; i < 4; i++) {
            float f = collective + mix[i];
            force[i] = (f < fmin) ? 0.0f : f;
        }
    } else if (force_lo >= fmin) {
        /* some motor above fmax (by rounding, after a collective clamped high), none below
           fmin: every f >= force_lo >= fmin, so the dead zone's test is false for each */
        HGDO_UNROLL
        for (int i = 0; i < 4; i++) {
            float f = collective + mix[i];
            force[i] = (f > fmax) ? fmax : f;
        }
    } else {
        if (force_lo < fmin && fmin > 0.0f) { /* not for a NaN force_lo */
            flags |= HGDO_FLAG_DEAD_ZONE;
        }
        HGDO_UNROLL
        for (int i = 0; i < 4; i++) {
            float f = collective + mix[i];
            force[i] = (f < fmin) ? 0.0f : ((f > fmax) ? fmax : f);
        }
    }
    HGDO_UNROLL
    for (int i = 0; i < 4; i++) {
        motor[i] = force[i] * inv_fmax;
    }
    hgdo_forces_to_wrench_x(c, force, thrust_applied_n, torque_applied_nm);
    return flags;
}

/* cos(theta_d) for the position law. It was out of line while the law was a call of its own
   (inline, its temporaries across the atan2 calls took that frame past the stack budget);
   with the law inline in hgdo_step's outer tick it is inline too: measured 6 instructions
   fewer per full tick, 1 more per inner tick, stack unchanged (as flown 304 B). The argument
   comes from hgdo_atan2f_in_domain or atan2f: |theta| <= pi, or NaN. */
HGDO_INLINE float hgdo_cos_of_atan2(float theta)
{
    float s, c;
    hgdo_sincosf_in_domain(theta, &s, &c);
    return c;
}

/* Position law (eq:s, eq:u, eq:u3; SPEC 4), the body of hgdo_smc_position, inline in
   hgdo_step's outer tick (in_step = 1): there it also writes the held command into c
   (eta_cmd_rad, thrust_cmd_n) and takes the yaw's sin/cos without the domain check
   (hgdo_step's input check has limited |yaw| to 100 rad, inside hgdo_sincosf's domain: the
   same bits). With in_step = 0 c is only read. */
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

#endif /* HGDO_MODULES_H */
