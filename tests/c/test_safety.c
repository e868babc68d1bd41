/* Fault containment (issue 9): the wrench follows the motors through hold and cut, no
   non-finite value survives in the state, in-flight parameter and observer changes are
   bumpless, recovery after a cut is a fresh start, the motor model starts at the applied
   wrench, and the input check names the offending field. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "check.h"
#include "fixtures.h"
#include "hgdo.h"
#include "state_walk.h"

/* Initialise c with p and hover level at 0.5 m for ticks 1 .. n (m, sp, out set up for the
   caller); returns the next tick and the number of ticks that were not HGDO_OK. */
static uint32_t hover_for(hgdo_controller_t *c, const hgdo_params_t *p, uint32_t n,
                          hgdo_measurement_t *m, hgdo_setpoint_t *sp, hgdo_output_t *out,
                          int *not_ok)
{
    CHECK(hgdo_init(c, p) == HGDO_OK);
    *m = level_at(0.5f);
    *sp = hover_at(0.5f);
    memset(out, 0, sizeof *out);
    *not_ok = 0;
    for (uint32_t tick = 1; tick <= n; tick++) {
        *not_ok += hgdo_step(c, m, sp, tick, out) != HGDO_OK;
    }
    return n + 1u;
}

/* Defect 1: hover 500 ticks, then 2000 ticks of NaN position: the wrench is the last valid
   one for fault_hold_ticks = 50 ticks, then zero with the motors; never NaN. */
static void wrench_is_held_then_cut_with_the_motors(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    hgdo_output_t out;
    int not_ok;
    uint32_t tick = hover_for(&c, &p, 500u, &m, &sp, &out, &not_ok);
    CHECK(not_ok == 0);
    float motor[4], wrench[8];
    memcpy(motor, out.motor, sizeof motor);
    wrench_of(&out, wrench);
    CHECK(wrench[0] > 0.2f); /* hovering: about m g = 0.28 N */
    hgdo_measurement_t good = m;
    m.position_m[0] = NAN;
    int held_ok = 1, cut_ok = 1, skipped_ok = 1;
    /* the position is read on the next outer tick; the ticks before fly on as without it */
    tick = until_bad_input_is_read(&c, &m, &good, &sp, tick, HGDO_READS_ALL, &out, &skipped_ok);
    CHECK(skipped_ok);
    for (int k = 1; k <= 2000; k++, tick++) {
        CHECK(hgdo_step(&c, &m, &sp, tick, &out) == HGDO_ERR_INPUT);
        float w[8];
        wrench_of(&out, w);
        for (int i = 0; i < 8; i++) {
            if (k <= 50) {
                held_ok &= w[i] == wrench[i] && (i >= 4 || out.motor[i] == motor[i]);
            } else {
                cut_ok &= w[i] == 0.0f && (i >= 4 || out.motor[i] == 0.0f);
            }
        }
        held_ok &= k > 50 || out.event_flags == HGDO_FLAG_HOLD;
        cut_ok &= k <= 50 || out.event_flags == HGDO_FLAG_CUT;
    }
    CHECK(held_ok);
    CHECK(cut_ok);
    CHECK(state_walk_first_nonfinite(&c) == -1);
}

/* Defect 3: a NaN put into the motor-model state (as the old set_params path could) is caught
   on the next inner tick as HGDO_ERR_OUTPUT, the whole state restarts, flight resumes. */
static void output_fault_restarts_every_state(void)
{
    for (int variant = 0; variant < 3; variant++) {
        hgdo_controller_t c;
        hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
        if (variant == 2) {
            p.observer = HGDO_OBSERVER_OFF; /* the law ignores dhat: the check must not */
        }
        hgdo_measurement_t m;
        hgdo_setpoint_t sp;
        hgdo_output_t out;
        int not_ok;
        uint32_t tick = hover_for(&c, &p, 300u, &m, &sp, &out, &not_ok);
        float motor[4];
        memcpy(motor, out.motor, sizeof motor);
        if (variant == 0) {
            c.model_torque_nm[0] = NAN;
        } else if (variant == 1) {
            c.applied_torque_nm[1] = INFINITY;
        } else {
            c.obs2.dhat[2] = INFINITY;
        }
        int errors = 0;
        for (int k = 0; k < 2; k++, tick++) { /* the next inner tick is within 2 ticks */
            if (hgdo_step(&c, &m, &sp, tick, &out) == HGDO_ERR_OUTPUT) {
                errors++;
                /* held: the last valid motors, not the NaN ones */
                CHECK(memcmp(out.motor, motor, sizeof motor) == 0);
                CHECK(out.event_flags == HGDO_FLAG_HOLD);
            }
        }
        CHECK(errors == 1);
        CHECK(state_walk_first_nonfinite(&c) == -1);
        CHECK(c.obs1.initialised == 0 && c.obs2.initialised == 0 && c.model_initialised == 0);
        int bad = 0;
        for (int k = 0; k < 3000; k++, tick++) {
            bad += hgdo_step(&c, &m, &sp, tick, &out) != HGDO_OK;
            bad += state_walk_first_nonfinite(&c) != -1;
        }
        CHECK(bad == 0);
    }
}

/* Defect 3, the repro: set_params(ref_wn = 1e20) for 20 ticks, then back. */
static void set_params_cannot_poison_the_state(void)
{
    char msg[128];
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    hgdo_output_t out;
    int not_ok;
    uint32_t tick = hover_for(&c, &p, 500u, &m, &sp, &out, &not_ok);
    hgdo_params_t wild = p;
    wild.ref_wn_radps = 1e20f;
    CHECK(hgdo_params_check(&wild, msg, sizeof msg) == HGDO_ERR_PARAM);
    CHECK(strncmp(msg, "ref_wn_radps: ", 14) == 0);
    CHECK(hgdo_set_params(&c, &wild) == HGDO_ERR_PARAM);
    wild.ref_wn_radps = 1e4f; /* the largest accepted */
    CHECK(hgdo_set_params(&c, &wild) == HGDO_OK);
    int bad = 0;
    for (int k = 0; k < 20; k++, tick++) {
        bad += hgdo_step(&c, &m, &sp, tick, &out) != HGDO_OK;
    }
    CHECK(hgdo_set_params(&c, &p) == HGDO_OK);
    for (int k = 0; k < 3000; k++, tick++) {
        bad += hgdo_step(&c, &m, &sp, tick, &out) != HGDO_OK;
        bad += state_walk_first_nonfinite(&c) != -1;
    }
    printf("  ref_wn 1e4 for 20 ticks, then back: %d bad ticks of 3020\n", bad);
    CHECK(bad == 0);
    /* a state corrupted from outside is reset by set_params, not carried on */
    c.model_thrust_n = NAN;
    CHECK(hgdo_set_params(&c, &p) == HGDO_OK);
    CHECK(state_walk_first_nonfinite(&c) == -1 && hgdo_state_finite(&c));
}

/* Defect 6: flying at a steady 0.5 m/s, a change of observer kind, time constant or
   discretisation leaves the estimate continuous and the command inside the tilt cone. */
static void observer_switch_in_flight_is_bumpless(void)
{
    struct {
        int32_t observer, discretisation;
        float eps_scale;
    } changes[] = {
        {HGDO_OBSERVER_UDE, HGDO_DISC_EXACT, 1.0f},
        {HGDO_OBSERVER_UDE_PAPER, HGDO_DISC_EXACT, 1.0f},
        {HGDO_OBSERVER_ESO, HGDO_DISC_EXACT, 1.0f},
        {HGDO_OBSERVER_HGDO, HGDO_DISC_EXACT, 2.0f},
        {HGDO_OBSERVER_HGDO, HGDO_DISC_EULER, 1.0f},
    };
    for (size_t k = 0; k < sizeof changes / sizeof changes[0]; k++) {
        for (int back = 0; back < 2; back++) {
            hgdo_controller_t c;
            hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE), q = p;
            q.observer = changes[k].observer;
            q.discretisation = changes[k].discretisation;
            q.eps1 *= changes[k].eps_scale;
            q.eps2 *= changes[k].eps_scale;
            hgdo_params_t first = back ? q : p, second = back ? p : q;
            CHECK(hgdo_init(&c, &first) == HGDO_OK);
            hgdo_measurement_t m = level_at(0.5f);
            hgdo_setpoint_t sp = hover_at(0.5f);
            m.velocity_mps[0] = 0.5f;
            sp.velocity_mps[0] = 0.5f;
            hgdo_output_t out;
            memset(&out, 0, sizeof out);
            uint32_t tick = 1;
            for (; tick <= 2000; tick++) {
                m.position_m[0] = 0.5f * 1e-3f * (float)tick;
                sp.position_m[0] = m.position_m[0];
                hgdo_step(&c, &m, &sp, tick, &out);
            }
            float before = c.obs1.dhat[0];
            CHECK(hgdo_set_params(&c, &second) == HGDO_OK);
            float jump = 0.0f;
            uint32_t flags = 0u;
            for (int n = 0; n < 200; n++, tick++) {
                m.position_m[0] = 0.5f * 1e-3f * (float)tick;
                sp.position_m[0] = m.position_m[0];
                CHECK(hgdo_step(&c, &m, &sp, tick, &out) == HGDO_OK);
                jump = fmaxf(jump, fabsf(c.obs1.dhat[0] - before));
                flags |= out.event_flags;
            }
            /* before the fix HGDO -> UDE jumped by 7 m/s^2 (x/eps with z = 0); the synthetic
               flight is steady, so the estimate may only drift by its settling residue */
            if (jump > 0.01f) {
                printf("  change %zu (back %d): |dhat1x| moved by %g m/s^2\n", k, back,
                       (double)jump);
            }
            CHECK(jump <= 0.01f);
            CHECK(!(flags & HGDO_FLAG_TILT_LIMIT));
        }
    }
}

/* Defect 7: after a cut (2 s of NaN), recovery is a fresh start: from the first valid tick,
   motors and wrench equal bit for bit those of a controller initialised at that tick. */
static void recovery_after_a_cut_is_a_fresh_start(void)
{
    for (int which = 0; which < 2; which++) {
        hgdo_controller_t c, fresh;
        hgdo_params_t p = preset(which == 0 ? HGDO_PRESET_CRAZYFLIE : HGDO_PRESET_PAPER);
        CHECK(hgdo_init(&c, &p) == HGDO_OK);
        hgdo_measurement_t m = level_at(0.5f);
        hgdo_setpoint_t sp = hover_at(0.5f);
        hgdo_output_t out, out_fresh;
        memset(&out, 0, sizeof out);
        memset(&out_fresh, 0, sizeof out_fresh);
        uint32_t tick = 1;
        for (; tick <= 1000; tick++) {
            hgdo_step(&c, &m, &sp, tick, &out);
        }
        hgdo_measurement_t bad = m;
        bad.position_m[0] = NAN;
        for (int k = 0; k < 2000; k++, tick++) {
            hgdo_step(&c, &bad, &sp, tick, &out);
        }
        /* during the outage the state is that of a reset controller (but the fault count) */
        CHECK(hgdo_init(&fresh, &p) == HGDO_OK);
        hgdo_controller_t during = c;
        during.fault_ticks = 0;
        CHECK(memcmp(&during, &fresh, sizeof fresh) == 0);
        /* valid input returns with the vehicle falling after 2 s without thrust */
        m.position_m[2] = 0.3f;
        m.velocity_mps[2] = -19.62f;
        int same = 1;
        float dhat_max = 0.0f;
        for (int k = 0; k < 500; k++, tick++) {
            CHECK(hgdo_step(&c, &m, &sp, tick, &out) == HGDO_OK);
            hgdo_step(&fresh, &m, &sp, tick, &out_fresh);
            float w[8], wf[8];
            wrench_of(&out, w);
            wrench_of(&out_fresh, wf);
            same &= memcmp(out.motor, out_fresh.motor, sizeof out.motor) == 0;
            same &= memcmp(w, wf, sizeof w) == 0;
            for (int i = 0; i < 3; i++) {
                dhat_max = fmaxf(dhat_max, fabsf(c.obs1.dhat[i]));
            }
        }
        CHECK(same);
        CHECK(memcmp(&c, &fresh, sizeof c) == 0);
        /* a fresh start's first samples only store x: no stale-sample spike (was 298 m/s^2
           crazyflie / 1240 paper in this scenario). What is left is the consistent estimate of
           this synthetic input (velocity held while thrust is applied): |w1| = |g - T/m| with
           T in [0, thrust_max], plus float32 rounding */
        float w_max = fmaxf(p.gravity_mps2, p.thrust_max_n / p.mass_kg - p.gravity_mps2);
        printf("  %s: max |dhat1| after the return %g m/s^2 (bound |g - T/m| <= %g)\n",
               which ? "paper" : "crazyflie", (double)dhat_max, (double)w_max);
        CHECK(dhat_max <= w_max * 1.0001f);
    }
}

/* Recovery after a hold: the observers re-anchor, so the velocity change across a 49-tick gap
   is not read as a disturbance. */
static void recovery_after_a_hold_does_not_kick_the_observers(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    hgdo_output_t out;
    int not_ok;
    uint32_t tick = hover_for(&c, &p, 1000u, &m, &sp, &out, &not_ok);
    float before = c.obs1.dhat[2];
    hgdo_measurement_t bad = m;
    bad.gyro_radps[0] = INFINITY;
    int skipped_ok = 1;
    tick = until_bad_input_is_read(&c, &bad, &m, &sp, tick, HGDO_READS_ATTITUDE, &out,
                                   &skipped_ok);
    CHECK(skipped_ok);
    for (int k = 0; k < 49; k++, tick++) {
        CHECK(hgdo_step(&c, &bad, &sp, tick, &out) == HGDO_ERR_INPUT);
        CHECK(out.event_flags == HGDO_FLAG_HOLD);
    }
    m.velocity_mps[2] = -0.3f; /* sank during the gap */
    while (tick % 10u != 0u) { /* up to the first outer-loop observer sample */
        CHECK(hgdo_step(&c, &m, &sp, tick++, &out) == HGDO_OK);
    }
    CHECK(hgdo_step(&c, &m, &sp, tick++, &out) == HGDO_OK);
    /* that sample re-anchors: the estimate is kept exactly, where the plain update would add
       c dv = 15.4/s * 0.3 m/s = 4.6 m/s^2 */
    CHECK(c.obs1.dhat[2] == before);
    CHECK(c.obs1.x_prev[2] == -0.3f && c.obs1.initialised == 1);
}

/* Defect 8: the observers' motor model starts at the first applied wrench, not at 0 N. */
static void motor_model_starts_at_the_first_applied_wrench(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    CHECK(c.model_initialised == 0);
    hgdo_measurement_t m = level_at(0.5f);
    hgdo_setpoint_t sp = hover_at(0.5f);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    CHECK(hgdo_step(&c, &m, &sp, 10, &out) == HGDO_OK);
    CHECK(out.event_flags & HGDO_FLAG_INNER_RAN);
    CHECK(out.thrust_n > 0.25f);
    CHECK(c.model_initialised == 1);
    CHECK(c.model_thrust_n == out.thrust_n && c.applied_thrust_n == out.thrust_n);
    for (int i = 0; i < 3; i++) {
        CHECK(c.model_torque_nm[i] == out.torque_nm[i]);
    }
}

static void input_check_names_the_field(void)
{
    char msg[128];
    hgdo_measurement_t m = level_at(0.5f);
    hgdo_setpoint_t sp = hover_at(0.5f);
    CHECK(hgdo_input_check(&m, &sp, msg, sizeof msg) == HGDO_OK && msg[0] == '\0');
    m.position_m[0] = 1e30f;
    CHECK(hgdo_input_check(&m, &sp, msg, sizeof msg) == HGDO_ERR_INPUT);
    CHECK(strcmp(msg, "measurement.position_m[0]: |1.00e+30| > 1e4 limit") == 0);
    m = level_at(0.5f);
    m.gyro_radps[2] = NAN;
    hgdo_input_check(&m, &sp, msg, sizeof msg);
    CHECK(strcmp(msg, "measurement.gyro_radps[2]: nan (not a number)") == 0);
    m = level_at(0.5f);
    sp.thrust_n = -INFINITY;
    hgdo_input_check(&m, &sp, msg, sizeof msg);
    CHECK(strcmp(msg, "setpoint.thrust_n: |inf| > 1e3 limit") == 0);
    sp = hover_at(0.5f);
    sp.yaw_rad = -123.4f;
    hgdo_input_check(&m, &sp, msg, sizeof msg);
    CHECK(strcmp(msg, "setpoint.yaw_rad: |1.23e+02| > 100 limit") == 0);
    sp = hover_at(0.5f);
    sp.mode = -7;
    hgdo_input_check(&m, &sp, msg, sizeof msg);
    CHECK(strcmp(msg, "setpoint.mode: unknown mode -7 (0 off, 1 position, 2 attitude)") == 0);
    CHECK(hgdo_input_check(0, &sp, msg, sizeof msg) == HGDO_ERR_NULL);
    /* exactly at the limit is accepted, as by hgdo_step */
    sp = hover_at(0.5f);
    m.position_m[1] = -1e4f;
    CHECK(hgdo_input_check(&m, &sp, msg, sizeof msg) == HGDO_OK);
    /* a short buffer gets a NUL-terminated prefix */
    char tiny[8];
    m.position_m[1] = 2e4f;
    hgdo_input_check(&m, &sp, tiny, sizeof tiny);
    CHECK(strcmp(tiny, "measure") == 0);
}

/* Defect 5: every float field has a range; outside it (NaN, Inf, denormal, huge) the check
   names the field. */
static void every_param_has_a_range(void)
{
    char msg[160];
    const hgdo_params_t base = preset(HGDO_PRESET_CRAZYFLIE);
    /* every float parameter is the first float words of the struct up to observer */
    const size_t n = offsetof(hgdo_params_t, observer) / sizeof(float);
    const float bad_values[] = {NAN, INFINITY, -INFINITY, 1e-40f /* denormal */, 1e38f, -1.0f};
    int rejected = 0, total = 0;
    for (size_t k = 0; k < n; k++) {
        for (size_t b = 0; b < sizeof bad_values / sizeof bad_values[0]; b++) {
            hgdo_params_t p = base;
            ((float *)&p)[k] = bad_values[b];
            total++;
            if (hgdo_params_check(&p, msg, sizeof msg) == HGDO_ERR_PARAM && msg[0] != '\0') {
                rejected++;
            } else {
                printf("  float %zu = %g accepted\n", k, (double)bad_values[b]);
            }
        }
    }
    CHECK(rejected == total);
    hgdo_params_t p = base;
    p.mass_kg = 1000.0f;
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_ERR_PARAM);
    CHECK(strcmp(msg, "mass_kg: must be in [0.005, 1] kg, got 1.00e+03") == 0);
    p = base;
    p.inertia_kgm2[1] = 1e38f;
    hgdo_params_check(&p, msg, sizeof msg);
    CHECK(strncmp(msg, "inertia_kgm2: element 1 must be in", 34) == 0);
    p = base;
    p.motor_tau_s = 1e-40f;
    hgdo_params_check(&p, msg, sizeof msg);
    CHECK(strncmp(msg, "motor_tau_s: must be 0 (off) or", 31) == 0);
    p = base;
    p.fault_hold_ticks = p.tick_rate_hz + 1;
    hgdo_params_check(&p, msg, sizeof msg);
    CHECK(strncmp(msg, "fault_hold_ticks: ", 18) == 0);
    /* the presets themselves are inside every range */
    p = preset(HGDO_PRESET_PAPER);
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_OK);
}

int main(void)
{
    RUN_TEST(wrench_is_held_then_cut_with_the_motors);
    RUN_TEST(output_fault_restarts_every_state);
    RUN_TEST(set_params_cannot_poison_the_state);
    RUN_TEST(observer_switch_in_flight_is_bumpless);
    RUN_TEST(recovery_after_a_cut_is_a_fresh_start);
    RUN_TEST(recovery_after_a_hold_does_not_kick_the_observers);
    RUN_TEST(motor_model_starts_at_the_first_applied_wrench);
    RUN_TEST(input_check_names_the_field);
    RUN_TEST(every_param_has_a_range);
    return check_summary();
}
