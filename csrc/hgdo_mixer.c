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
 */
#include "hgdo_internal.h"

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

static void hgdo_forces_to_wrench_x(const hgdo_controller_t *c, const float force[4],
                                    float *thrust_n, float torque_nm[3])
{
    float a = c->derived.mix_arm;
    float kappa = c->params.thrust_to_torque_m;
    *thrust_n = force[0] + force[1] + force[2] + force[3];
    torque_nm[0] = a * (-force[0] - force[1] + force[2] + force[3]);
    torque_nm[1] = a * (-force[0] + force[1] + force[2] - force[3]);
    torque_nm[2] = kappa * (-force[0] + force[1] - force[2] + force[3]);
}

uint32_t hgdo_mix_x(const hgdo_controller_t *c, float thrust_n, const float torque_nm[3],
                    float motor[4], float *thrust_applied_n, float torque_applied_nm[3])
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
    if (yaw_abs > 0.0f) {
        float room = fmax - (half_24 + half_13);
        if (2.0f * yaw_abs > room) {
            yaw_part *= hgdo_clampf(room / (2.0f * yaw_abs), 0.0f, 1.0f);
            flags |= HGDO_FLAG_YAW_DESAT;
        }
    }
    float mix[4];
    mix[0] = rp[0] - yaw_part;
    mix[1] = rp[1] + yaw_part;
    mix[2] = rp[2] - yaw_part;
    mix[3] = rp[3] + yaw_part;

    /* 3. collective: shift T/4 so that the lowest motor is >= 0 and the highest <= fmax */
    float collective = 0.25f * thrust_n;
    float mix_max, mix_min;
    if (collective >= 0.0f) {
        /* Rounding is monotonic: of mix[0] = -rp[2] - Y and mix[2] = rp[2] - Y the larger is
           |rp[2]| - Y and the smaller -|rp[2]| - Y (mix[1], mix[3]: -+|rp[3]| + Y), so these
           are the values the max/min of the four would pick. Only the sign of a zero may
           differ, which changes nothing: fmax - mix_max is fmax either way, and the clamp
           returns collective_lo only when it exceeds collective >= 0, i.e. is not 0. */
        mix_max = hgdo_maxf(half_13 - yaw_part, half_24 + yaw_part);
        mix_min = hgdo_minf(-half_13 - yaw_part, -half_24 + yaw_part);
    } else {
        /* a negative thrust command (only from a direct call): the exact max/min, zeros too */
        mix_max = hgdo_maxf(hgdo_maxf(mix[0], mix[1]), hgdo_maxf(mix[2], mix[3]));
        mix_min = hgdo_minf(hgdo_minf(mix[0], mix[1]), hgdo_minf(mix[2], mix[3]));
    }
    float collective_lo = -mix_min;
    float collective_hi = fmax - mix_max;
    if (collective < collective_lo || collective > collective_hi) {
        collective = hgdo_clampf(collective, collective_lo, collective_hi);
        flags |= HGDO_FLAG_THRUST_DESAT;
    }

    /* The clip to [0, fmax] (it only removes rounding: the steps above already fit the range)
       and the dead zone, per motor: hgdo_motor_force. With 0 <= fmin < fmax (validated) that
       is f < fmin -> 0, flagged when fmin > 0 (below 0 the clip makes it 0 first, which the
       dead zone then flags only if fmin > 0), else min(f, fmax). Rounding is monotonic, so
       the lowest and the highest force are collective + mix_min and collective + mix_max:
       they say whether any motor is flagged or changed at all. */
    float force[4];
    const float inv_fmax = c->derived.inv_motor_thrust_max;
    const float fmin = c->params.motor_thrust_min_n;
    const float force_lo = collective + mix_min, force_hi = collective + mix_max;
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
    } else {
        if (force_lo < fmin && fmin > 0.0f) {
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
