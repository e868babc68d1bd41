/* HGDO (SPEC 3) and attitude reference filter (SPEC 4) unit tests. */
#include <math.h>

#include "check.h"
#include "hgdo.h"

static void coefficients_are_exact_discretisation(void)
{
    hgdo_observer_coef_t k;
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, 0.002f, HGDO_DISC_EXACT) == HGDO_OK);
    /* a = exp(-dt/eps); b = 1 - a; c = b/dt: float32 rounding only (1 ulp ~ 6e-8) */
    CHECK_NEAR(k.a, expf(-0.2f), 1e-6f);
    CHECK_NEAR(k.a + k.b, 1.0f, 1e-6f);
    CHECK_NEAR(k.c, k.b / 0.002f, 1e-3f);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, 0.002f, HGDO_DISC_EULER) == HGDO_OK);
    CHECK_NEAR(k.a, 0.8f, 1e-7f);
    CHECK_NEAR(k.c, 100.0f, 1e-4f);
}

static void coefficients_reject_bad_dt_and_eps(void)
{
    hgdo_observer_coef_t k;
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, 0.0f, HGDO_DISC_EXACT) == HGDO_ERR_DT);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, -1e-3f, HGDO_DISC_EXACT) == HGDO_ERR_DT);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, NAN, HGDO_DISC_EXACT) == HGDO_ERR_DT);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.0f, 1e-3f, HGDO_DISC_EXACT) == HGDO_ERR_PARAM);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, -0.01f, 1e-3f, HGDO_DISC_EXACT) == HGDO_ERR_PARAM);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, INFINITY, 1e-3f, HGDO_DISC_EXACT) == HGDO_ERR_PARAM);
    CHECK(hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, 1e-3f, 7) == HGDO_ERR_PARAM);
    CHECK(hgdo_observer_coef(0, HGDO_OBSERVER_HGDO, 0.01f, 1e-3f, HGDO_DISC_EXACT) == HGDO_ERR_NULL);
    CHECK(hgdo_observer_coef(&k, 9, 0.01f, 1e-3f, HGDO_DISC_EXACT) == HGDO_ERR_PARAM);
}

static void first_sample_only_initialises(void)
{
    hgdo_observer_coef_t k;
    hgdo_observer_t o;
    hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, 0.01f, 0.01f, HGDO_DISC_EXACT);
    hgdo_observer_reset(&o);
    const float x[3] = {1.0f, -2.0f, 3.0f};
    const float w[3] = {5.0f, 5.0f, 5.0f};
    hgdo_observer_update(&o, &k, x, w);
    /* consistent start: dhat(0) = 0 whatever x(0) is (no x(0)/eps kick, SPEC 8 "UDE") */
    CHECK(o.dhat[0] == 0.0f && o.dhat[1] == 0.0f && o.dhat[2] == 0.0f);
    CHECK(o.initialised == 1);
}

/* Plant x' = d - w with w, d constant (so d = x' + w), integrated exactly. */
static void converges_to_constant_disturbance(void)
{
    const float eps = 0.01f, dt = 0.002f;
    const float d[3] = {0.7f, -1.3f, 2.5f};
    const float w[3] = {9.81f, -0.4f, 1.0f};
    hgdo_observer_coef_t k;
    hgdo_observer_t o;
    hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, eps, dt, HGDO_DISC_EXACT);
    hgdo_observer_reset(&o);
    float x[3] = {0.1f, 0.2f, 0.3f};
    hgdo_observer_update(&o, &k, x, w);
    const int steps = 50; /* 10 eps */
    for (int n = 1; n <= steps; n++) {
        for (int i = 0; i < 3; i++) {
            x[i] += dt * (d[i] - w[i]);
        }
        hgdo_observer_update(&o, &k, x, w);
        if (n == 5) {
            /* exact pole: error after n steps is a^n d (one eps: e^-1); float32 sums of
               ~1e-2 increments lose ~1e-5 relative */
            for (int i = 0; i < 3; i++) {
                CHECK_NEAR(d[i] - o.dhat[i], d[i] * powf(k.a, 5.0f), 2e-4f);
            }
        }
    }
    for (int i = 0; i < 3; i++) {
        /* e^-10 ~ 4.5e-5 of d remains; 2e-4 also covers the float32 drift of x */
        CHECK_NEAR(o.dhat[i], d[i], 2e-4f);
    }
}

/* A ramp disturbance d = r t is tracked with the lag eps r (the bound eps max|d'|). */
static void ramp_disturbance_lags_by_eps_times_slope(void)
{
    const float eps = 0.04f, dt = 0.01f, r = 0.5f;
    hgdo_observer_coef_t k;
    hgdo_observer_t o;
    hgdo_observer_coef(&k, HGDO_OBSERVER_HGDO, eps, dt, HGDO_DISC_EXACT);
    hgdo_observer_reset(&o);
    const float w[3] = {0.0f, 0.0f, 0.0f};
    float x[3] = {0.0f, 0.0f, 0.0f};
    hgdo_observer_update(&o, &k, x, w);
    float t = 0.0f;
    for (int n = 0; n < 300; n++) {
        /* exact integral of d over the step: r (t dt + dt^2/2) */
        for (int i = 0; i < 3; i++) {
            x[i] += r * (t * dt + 0.5f * dt * dt);
        }
        t += dt;
        hgdo_observer_update(&o, &k, x, w);
    }
    /* with w held and x exact the sampled lag is eps r - r dt/2 + O(dt^2): within r dt */
    CHECK_NEAR(r * t - o.dhat[0], eps * r, r * dt);
}

/* Drive two observers with the same samples of x' = d(t) - w (exact integral of d). */
static void drive(hgdo_observer_t *o, const hgdo_observer_coef_t *k, int steps, float d0,
                  float slope, float x0)
{
    const float w[3] = {0.3f, 0.3f, 0.3f};
    float x[3] = {x0, x0, x0};
    hgdo_observer_reset(o);
    hgdo_observer_update(o, k, x, w);
    float t = 0.0f;
    for (int n = 0; n < steps; n++) {
        float dt = k->dt;
        for (int i = 0; i < 3; i++) {
            x[i] += (d0 - w[i]) * dt + slope * (t * dt + 0.5f * dt * dt);
        }
        t += dt;
        hgdo_observer_update(o, k, x, w);
    }
}

static void consistent_ude_is_the_hgdo(void)
{
    hgdo_observer_coef_t kh, ku;
    hgdo_observer_t h, u;
    hgdo_observer_coef(&kh, HGDO_OBSERVER_HGDO, 0.02f, 0.01f, HGDO_DISC_EXACT);
    hgdo_observer_coef(&ku, HGDO_OBSERVER_UDE, 0.02f, 0.01f, HGDO_DISC_EXACT);
    for (int steps = 1; steps < 200; steps += 37) {
        drive(&h, &kh, steps, 0.4f, 0.2f, 0.25f);
        drive(&u, &ku, steps, 0.4f, 0.2f, 0.25f);
        /* SPEC 8: the same estimator. The UDE's (x - z)/tau loses what float32 resolves of
           x ~ 0.3 m/s at 1/tau = 50: ~3e-8 * 50 = 1.5e-6 per step, a few 1e-6 in all */
        CHECK_NEAR(u.dhat[0], h.dhat[0], 1e-5f);
    }
}

static void paper_ude_starts_at_x0_over_tau(void)
{
    hgdo_observer_coef_t k;
    hgdo_observer_t o;
    hgdo_observer_coef(&k, HGDO_OBSERVER_UDE_PAPER, 0.02f, 0.01f, HGDO_DISC_EXACT);
    drive(&o, &k, 0, 0.4f, 0.0f, 0.25f);
    /* z(0) = 0: the estimate jumps to x(0)/tau = 12.5 (the paper's UDE overshoot) */
    CHECK_NEAR(o.dhat[1], 0.25f / 0.02f, 1e-5f);
    drive(&o, &k, 100, 0.4f, 0.0f, 0.25f);
    /* and decays with the same pole: after 50 tau, e^-50 of it is left */
    CHECK_NEAR(o.dhat[1], 0.4f, 1e-4f);
}

static void eso_tracks_a_ramp_without_lag(void)
{
    hgdo_observer_coef_t ke, kh;
    hgdo_observer_t e, h;
    hgdo_observer_coef(&ke, HGDO_OBSERVER_ESO, 0.04f, 0.01f, HGDO_DISC_EXACT);
    hgdo_observer_coef(&kh, HGDO_OBSERVER_HGDO, 0.04f, 0.01f, HGDO_DISC_EXACT);
    const int steps = 400; /* 4 s = 100 eps: transients gone */
    drive(&e, &ke, steps, 0.1f, 0.5f, 0.0f);
    drive(&h, &kh, steps, 0.1f, 0.5f, 0.0f);
    float truth = 0.1f + 0.5f * (float)steps * 0.01f;
    /* the ESO models d' and removes the first-order lag eps * slope = 0.02 that the HGDO
       keeps; float32 accumulation over 400 steps: 1e-4 */
    CHECK_NEAR(e.dhat[2], truth, 1e-4f);
    CHECK_NEAR(e.dhat_rate[2], 0.5f, 1e-3f);
    CHECK_NEAR(truth - h.dhat[2], 0.04f * 0.5f, 0.5f * 0.01f);
}

static void ref_filter_step_response_is_critically_damped(void)
{
    const float wn = 40.0f, dt = 0.002f;
    hgdo_ref_coef_t k;
    hgdo_ref_filter_t f = {{0}, {0}, 0};
    CHECK(hgdo_ref_coef(&k, wn, dt) == HGDO_OK);
    float zero[3] = {0.0f, 0.0f, 0.0f}, cmd[3] = {0.2f, -0.1f, 0.3f};
    float value[3], rate[3], accel[3];
    hgdo_ref_step(&f, &k, zero, value, rate, accel);
    CHECK(value[0] == 0.0f && rate[0] == 0.0f && accel[0] == 0.0f);
    for (int n = 1; n <= 100; n++) {
        hgdo_ref_step(&f, &k, cmd, value, rate, accel);
        float t = (float)n * dt;
        float shape = 1.0f - (1.0f + wn * t) * expf(-wn * t);
        for (int i = 0; i < 3; i++) {
            /* stepped exactly: matches the continuous step response at the samples to
               float32 accumulation (~1e-6 of the step) */
            CHECK_NEAR(value[i], cmd[i] * shape, 2e-6f);
            CHECK_NEAR(rate[i], cmd[i] * wn * wn * t * expf(-wn * t), 2e-4f);
        }
    }
    for (int n = 0; n < 400; n++) {
        hgdo_ref_step(&f, &k, cmd, value, rate, accel);
    }
    /* steady state: at rest on the command (e^-40 of the transient remains) */
    CHECK_NEAR(value[1], cmd[1], 1e-6f);
    CHECK_NEAR(rate[1], 0.0f, 1e-5f);
    CHECK_NEAR(accel[1], 0.0f, 1e-3f);
}

static void ref_filter_yaw_takes_the_short_way(void)
{
    hgdo_ref_coef_t k;
    hgdo_ref_filter_t f = {{0}, {0}, 0};
    hgdo_ref_coef(&k, 40.0f, 0.002f);
    float start[3] = {0.0f, 0.0f, 3.1f}, across[3] = {0.0f, 0.0f, -3.1f};
    float value[3], rate[3], accel[3];
    hgdo_ref_step(&f, &k, start, value, rate, accel);
    float max_abs_rate = 0.0f;
    for (int n = 0; n < 500; n++) {
        hgdo_ref_step(&f, &k, across, value, rate, accel);
        CHECK(value[2] >= -HGDO_PI_CHECK && value[2] <= HGDO_PI_CHECK);
        max_abs_rate = fmaxf(max_abs_rate, fabsf(rate[2]));
        CHECK(rate[2] >= 0.0f); /* through +pi, never back through 0 */
    }
    /* the short way is 2 pi - 6.2 = 0.083 rad; peak rate of a critically damped step of that
       size is wn/e times it = 1.22 rad/s; the long way would peak near 91 rad/s */
    CHECK(max_abs_rate < 1.3f);
    CHECK_NEAR(value[2], -3.1f, 1e-5f);
}

static void ref_coef_rejects_bad_dt(void)
{
    hgdo_ref_coef_t k;
    CHECK(hgdo_ref_coef(&k, 40.0f, 0.0f) == HGDO_ERR_DT);
    CHECK(hgdo_ref_coef(&k, 40.0f, -0.002f) == HGDO_ERR_DT);
    CHECK(hgdo_ref_coef(&k, 0.0f, 0.002f) == HGDO_ERR_PARAM);
    CHECK(hgdo_ref_coef(&k, NAN, 0.002f) == HGDO_ERR_PARAM);
}

int main(void)
{
    RUN_TEST(coefficients_are_exact_discretisation);
    RUN_TEST(coefficients_reject_bad_dt_and_eps);
    RUN_TEST(first_sample_only_initialises);
    RUN_TEST(converges_to_constant_disturbance);
    RUN_TEST(ramp_disturbance_lags_by_eps_times_slope);
    RUN_TEST(consistent_ude_is_the_hgdo);
    RUN_TEST(paper_ude_starts_at_x0_over_tau);
    RUN_TEST(eso_tracks_a_ramp_without_lag);
    RUN_TEST(ref_filter_step_response_is_critically_damped);
    RUN_TEST(ref_filter_yaw_takes_the_short_way);
    RUN_TEST(ref_coef_rejects_bad_dt);
    return check_summary();
}
