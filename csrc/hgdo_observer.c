/*
 * hgdo_observer.c - the high-gain disturbance observer (paper eq:gamma, eq:gammaDot; SPEC 3)
 * and the attitude reference filter that supplies x3d' and x3d'' (SPEC 4).
 *
 * Observer. Continuous form: dhat = gamma + x/eps, gamma' = -(gamma + x/eps)/eps + w/eps, i.e.
 * dhat is the residual x' + w through 1/(eps s + 1). Over one step with w held (zero-order
 * hold) and x' integrated exactly, dhat+ = a dhat + (1 - a) w + ((1 - a)/dt) (x+ - x), with
 * a = exp(-dt/eps): the gamma recursion started at gamma0 = -c x0, without the cancellation of
 * gamma + x/eps (x/eps reaches ~1e3 at eps = 0.01, so storing gamma loses ~1e-4 in float32).
 */
#include "hgdo_internal.h"

int32_t hgdo_observer_coef(hgdo_observer_coef_t *k, float eps_s, float dt_s, int32_t method)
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
    float ratio = dt_s / eps_s;
    if (method == HGDO_DISC_EXACT) {
        k->b = -expm1f(-ratio); /* 1 - a without the cancellation of 1 - exp(-r) */
        k->a = 1.0f - k->b;
    } else if (method == HGDO_DISC_EULER) {
        k->a = 1.0f - ratio;
        k->b = ratio;
    } else {
        return HGDO_ERR_PARAM;
    }
    k->c = k->b / dt_s;
    return HGDO_OK;
}

void hgdo_observer_reset(hgdo_observer_t *o)
{
    for (int i = 0; i < 3; i++) {
        o->dhat[i] = 0.0f;
        o->x_prev[i] = 0.0f;
    }
    o->initialised = 0;
}

void hgdo_observer_update(hgdo_observer_t *o, const hgdo_observer_coef_t *k, const float x[3],
                          const float w[3])
{
    if (o->initialised) {
        for (int i = 0; i < 3; i++) {
            o->dhat[i] = k->a * o->dhat[i] + k->b * w[i] + k->c * (x[i] - o->x_prev[i]);
        }
    }
    for (int i = 0; i < 3; i++) {
        o->x_prev[i] = x[i];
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
    if (!f->initialised) {
        /* Start at the command, at rest: no transient from an arbitrary initial value. */
        for (int i = 0; i < 3; i++) {
            f->value[i] = cmd[i];
            f->rate[i] = 0.0f;
        }
        f->initialised = 1;
    } else {
        for (int i = 0; i < 3; i++) {
            float offset = f->value[i] - cmd[i];
            if (i == 2) {
                offset = hgdo_wrap_pi(offset); /* yaw: follow the short way round */
            }
            float next_offset = k->phi11 * offset + k->phi12 * f->rate[i];
            f->rate[i] = k->phi21 * offset + k->phi22 * f->rate[i];
            f->value[i] = cmd[i] + next_offset;
        }
        f->value[2] = hgdo_wrap_pi(f->value[2]);
    }
    for (int i = 0; i < 3; i++) {
        float offset = f->value[i] - cmd[i];
        if (i == 2) {
            offset = hgdo_wrap_pi(offset);
        }
        value[i] = f->value[i];
        rate[i] = f->rate[i];
        accel[i] = -k->wn_sq * offset - 2.0f * k->wn * f->rate[i];
    }
}
