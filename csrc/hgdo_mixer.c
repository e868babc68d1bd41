/*
 * hgdo_mixer.c - motor allocation (paper eq:motorMixing, corrected; SPEC 5).
 *
 * X layout in the firmware's motor order (clockwise from above): M1 front-right (+a, -a),
 * M2 rear-right (-a, -a), M3 rear-left (-a, +a), M4 front-left (+a, +a); M1/M3 react -z.
 * Per-motor force F_i = T/4 + rp_i + yaw_i with
 *   rp = [-A-B, -A+B, A+B, A-B],  A = tx/(4a), B = ty/(4a)
 *   yaw = Y [-1, +1, -1, +1],     Y = tz/(4 kappa).
 * Desaturation, in priority order, so that every F_i lies in [0, fmax]:
 *   1. roll/pitch: the spread max(rp) - min(rp) = 2(|A| + |B|) must fit in fmax, else A, B are
 *      scaled down together (the torque direction is kept);
 *   2. yaw: the largest s in [0, 1] with spread(rp + s yaw) <= fmax;
 *   3. collective: T/4 is moved into [-min(rp + yaw), fmax - max(rp + yaw)].
 * Dead zone: a motor asked for less than motor_thrust_min_n produces nothing (the firmware
 * sends PWM 0 below THRUST_MIN), so its command is 0. The applied thrust and torque are
 * recomputed from the forces actually produced, so the observer sees what the motors do, not
 * what the loops wanted.
 * The X mixer's body is hgdo_mix_x_inline (hgdo_modules.h), which the step inlines.
 */
#include "hgdo_modules.h"

/* Force of one motor after the clip to [0, fmax] and the dead zone below fmin. */
HGDO_INLINE float hgdo_motor_force(float f, float fmin, float fmax, uint32_t *flags)
{
    f = hgdo_clampf(f, 0.0f, fmax);
    if (f < fmin) {
        *flags |= HGDO_FLAG_DEAD_ZONE;
        f = 0.0f;
    }
    return f;
}

uint32_t hgdo_mix_x(const hgdo_controller_t *c, float thrust_n, const float torque_nm[3],
                    float motor[4], float *thrust_applied_n, float torque_applied_nm[3])
{
    return hgdo_mix_x_inline(c, thrust_n, torque_nm, motor, thrust_applied_n, torque_applied_nm);
}

/*
 * The paper's "+" mixer on rotor speeds squared, with its roll/yaw sign errors corrected and
 * torque (not angular acceleration) as input: rotor 1 on +x, 2 on -y, 3 on -x, 4 on +y.
 * Forces are kT W^2. Clip only, as the paper does: for parity runs, not for flight.
 */
uint32_t hgdo_mix_plus(const hgdo_controller_t *c, float thrust_n, const float torque_nm[3],
                       float motor[4], float *thrust_applied_n, float torque_applied_nm[3])
{
    const hgdo_params_t *p = &c->params;
    const hgdo_derived_t *d = &c->derived;
    const float fmax = p->motor_thrust_max_n;
    float kt = p->plus_thrust_coeff;
    float collective = thrust_n * d->plus_collective_gain; /* T/(4 kT) */
    float arm_term = d->plus_arm_gain;                     /* 1/(2 l kT) */
    float yaw_term = torque_nm[2] * d->plus_yaw_gain;      /* tau_z/(4 kQ) */
    float w_sq[4];
    w_sq[0] = collective - torque_nm[1] * arm_term + yaw_term;
    w_sq[1] = collective - torque_nm[0] * arm_term - yaw_term;
    w_sq[2] = collective + torque_nm[1] * arm_term + yaw_term;
    w_sq[3] = collective + torque_nm[0] * arm_term - yaw_term;
    uint32_t flags = 0u;
    float force[4];
    HGDO_UNROLL
    for (int i = 0; i < 4; i++) {
        float f = kt * w_sq[i];
        if (f < 0.0f || f > fmax) {
            flags |= HGDO_FLAG_THRUST_DESAT;
        }
        force[i] = hgdo_motor_force(f, p->motor_thrust_min_n, fmax, &flags);
        motor[i] = force[i] * d->inv_motor_thrust_max;
    }
    float kq_over_kt = d->plus_kq_over_kt;
    *thrust_applied_n = force[0] + force[1] + force[2] + force[3];
    torque_applied_nm[0] = p->plus_arm_m * (force[3] - force[1]);
    torque_applied_nm[1] = p->plus_arm_m * (force[2] - force[0]);
    torque_applied_nm[2] = kq_over_kt * (force[0] - force[1] + force[2] - force[3]);
    return flags;
}
