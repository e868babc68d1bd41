/*
 * hgdo_observer.c - the high-gain disturbance observer (paper eq:gamma, eq:gammaDot; SPEC 3),
 * the baselines of SPEC 8 (UDE, an extended-state observer), and the attitude reference
 * filter that supplies x3d' and x3d'' (SPEC 4).
 *
 * Observer. Continuous form: dhat = gamma + x/eps, gamma' = -(gamma + x/eps)/eps + w/eps, i.e.
 * dhat is the residual x' + w through 1/(eps s + 1). Over one step with w held (zero-order
 * hold) and x' integrated exactly, dhat+ = a dhat + (1 - a) w + ((1 - a)/dt) (x+ - x), with
 * a = exp(-dt/eps): the gamma recursion started at gamma0 = -c x0, without the cancellation of
 * gamma + x/eps (x/eps reaches ~1e3 at eps = 0.01, so storing gamma loses ~1e-4 in float32).
 * The HGDO's update and the reference filter step are in hgdo_modules.h (the step inlines
 * them); the functions here wrap them.
 */
#include "hgdo_modules.h"

int32_t hgdo_observer_coef(hgdo_observer_coef_t *k, int32_t kind, float eps_s, float dt_s,
                           int32_t method)
{
    if (k == 0) {
        return HGDO_ERR_NULL;
    }
    if (!(dt_s > 0.0f) || !hgdo_is_finite(dt_s)) {
        return HGDO_ERR_DT;
    }
    if (!(eps_s > 0.0f) || !hgdo_is_finite(eps_s)) {
        return HGDO_ERR_PARAM;
    }
    if (kind < HGDO_OBSERVER_OFF || kind > HGDO_OBSERVER_ESO) {
        return HGDO_ERR_PARAM;
    }
    float ratio = dt_s / eps_s;
    float exact_b = -expm1f(-ratio); /* 1 - exp(-dt/eps) without the cancellation */
    if (method == HGDO_DISC_EXACT) {
        k->b = exact_b;
        k->a = 1.0f - k->b;
    } else if (method == HGDO_DISC_EULER) {
        k->a = 1.0f - ratio;
        k->b = ratio;
    } else {
        return HGDO_ERR_PARAM;
    }
    k->kind = kind;
    k->c = k->b / dt_s;
    k->eps = eps_s;
    k->inv_eps = 1.0f / eps_s;
    k->dt = dt_s;
    /* UDE in its own state z = x - eps dhat: the HGDO recursion rewritten for z, so that the
       consistently started UDE is the HGDO (SPEC 8) up to float32 rounding of (x - z)/eps */
    float eps_c = eps_s * k->c;
    k->ude_x_new = 1.0f - eps_c;
    k->ude_x_old = eps_c - k->a;
    k->ude_w = eps_s * k->b;
    /* ESO (current-estimator form) with all three poles at p = exp(-dt/eps) */
    float p = 1.0f - exact_b, q = exact_b; /* q = 1 - p */
    k->eso_l1 = 1.0f - p * p * p;
    k->eso_l2 = 1.5f * q * q * (1.0f + p) / dt_s;
    k->eso_l3 = q * q * q / (dt_s * dt_s);
    return HGDO_OK;
}

void hgdo_observer_resync(hgdo_observer_t *o)
{
    if (o->initialised) {
        o->initialised = HGDO_OBSERVER_RESYNC;
    }
}

void hgdo_observer_reset(hgdo_observer_t *o)
{
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        o->dhat[i] = 0.0f;
        o->x_prev[i] = 0.0f;
        o->aux[i] = 0.0f;
        o->dhat_rate[i] = 0.0f;
    }
    o->initialised = 0;
}

/*
 * UDE (Zhong & Rees; Talole & Phadke), derivative-free: dhat = (x - z)/tau with
 * z' = dhat - w, i.e. the residual x' + w through 1/(tau s + 1). Discretised with the HGDO's
 * exact pole: z+ = (1 - tau c) x+ + (tau c - a) x + a z - tau b w.
 */
static void hgdo_ude_update(hgdo_observer_t *o, const hgdo_observer_coef_t *k, const float x[3],
                            const float w[3])
{
    /* coefficients in locals: the stores to o may alias k as far as the compiler knows */
    const float inv_eps = k->inv_eps;
    if (o->initialised) {
        const float x_new = k->ude_x_new, x_old = k->ude_x_old, a = k->a, gain_w = k->ude_w;
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            float z = x_new * x[i] + x_old * o->x_prev[i] + a * o->aux[i] - gain_w * w[i];
            o->aux[i] = z;
            o->dhat[i] = (x[i] - z) * inv_eps;
        }
    } else {
        /* consistent: z(0) = x(0), dhat(0) = 0; the paper's start: z(0) = 0 */
        const int paper_start = k->kind == HGDO_OBSERVER_UDE_PAPER;
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            float z = paper_start ? 0.0f : x[i];
            o->aux[i] = z;
            o->dhat[i] = (x[i] - z) * inv_eps;
        }
    }
}

/*
 * ESO with the disturbance modelled as a ramp (d'' = 0): states [x, d, d'] of x' = d - w,
 * predicted over the step with w held, then corrected by the innovation x - x_predicted
 * with gains that put the three poles of the error dynamics at exp(-dt/eps).
 */
static void hgdo_eso_update(hgdo_observer_t *o, const hgdo_observer_coef_t *k, const float x[3],
                            const float w[3])
{
    if (!o->initialised) {
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            o->aux[i] = x[i];
        }
        return;
    }
    const float dt = k->dt, half_dt_sq = 0.5f * dt * dt;
    const float l1 = k->eso_l1, l2 = k->eso_l2, l3 = k->eso_l3;
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        float rate = o->dhat_rate[i];
        float x_pred = o->aux[i] + dt * (o->dhat[i] - w[i]) + half_dt_sq * rate;
        float d_pred = o->dhat[i] + dt * rate;
        float innovation = x[i] - x_pred;
        o->aux[i] = x_pred + l1 * innovation;
        o->dhat[i] = d_pred + l2 * innovation;
        o->dhat_rate[i] = rate + l3 * innovation;
    }
}

void hgdo_observer_update(hgdo_observer_t *o, const hgdo_observer_coef_t *k, const float x[3],
                          const float w[3])
{
    if (hgdo_observer_update_hgdo(o, k, x, w)) {
        return; /* the common case (hgdo_modules.h) */
    }
    /* kind and x in locals: every store to o may alias k and x as far as the compiler knows */
    const int32_t kind = k->kind;
    const float x_now[3] = {x[0], x[1], x[2]};
    if (o->initialised == HGDO_OBSERVER_RESYNC) {
        /* re-anchor at x after a gap: the estimate (and the ESO's d') is kept */
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            o->aux[i] = (kind == HGDO_OBSERVER_UDE || kind == HGDO_OBSERVER_UDE_PAPER)
                            ? x_now[i] - k->eps * o->dhat[i]
                            : ((kind == HGDO_OBSERVER_ESO) ? x_now[i] : o->aux[i]);
        }
    } else if (kind == HGDO_OBSERVER_UDE || kind == HGDO_OBSERVER_UDE_PAPER) {
        hgdo_ude_update(o, k, x_now, w);
    } else if (kind == HGDO_OBSERVER_ESO) {
        hgdo_eso_update(o, k, x_now, w);
    } else if (o->initialised) {
        /* HGDO with a state set from outside (initialised neither 0, 1 nor RESYNC) */
        HGDO_UNROLL
        for (int i = 0; i < 3; i++) {
            o->dhat[i] = k->a * o->dhat[i] + k->b * w[i] + k->c * (x_now[i] - o->x_prev[i]);
        }
    }
    HGDO_UNROLL
    for (int i = 0; i < 3; i++) {
        o->x_prev[i] = x_now[i];
    }
    o->initialised = 1;
}

/*
 * Reference filter: per axis r_f'' = -wn^2 (r_f - r) - 2 wn r_f' (critically damped). With the
 * command r held over the step and z = [r_f - r, r_f'], z+ = exp(A dt) z where
 * exp(A dt) = exp(-wn dt) [[1 + wn dt, dt], [-wn^2 dt, 1 - wn dt]] (exact, any wn dt).
 */
int32_t hgdo_ref_coef(hgdo_ref_coef_t *k, float wn_radps, float dt_s)
{
    if (k == 0) {
        return HGDO_ERR_NULL;
    }
    if (!(dt_s > 0.0f) || !hgdo_is_finite(dt_s)) {
        return HGDO_ERR_DT;
    }
    if (!(wn_radps > 0.0f) || !hgdo_is_finite(wn_radps)) {
        return HGDO_ERR_PARAM;
    }
    float wdt = wn_radps * dt_s;
    float decay = expf(-wdt);
    k->phi11 = decay * (1.0f + wdt);
    k->phi12 = decay * dt_s;
    k->phi21 = -decay * wn_radps * wdt;
    k->phi22 = decay * (1.0f - wdt);
    k->wn = wn_radps;
    k->wn_sq = wn_radps * wn_radps;
    return HGDO_OK;
}

void hgdo_ref_step(hgdo_ref_filter_t *f, const hgdo_ref_coef_t *k, const float cmd[3],
                   float value[3], float rate[3], float accel[3])
{
    hgdo_ref_step_inline(f, k, 2.0f * k->wn, cmd, value, rate, accel);
}
