/* Composite step (SPEC 6): presets and parameter validation, scheduling, hover equilibrium,
   the null setpoint, and bad input that must never reach the motors. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "check.h"
#include "fixtures.h"
#include "hgdo.h"


static void presets_are_valid(void)
{
    char msg[96];
    hgdo_params_t p = preset(HGDO_PRESET_PAPER);
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_OK && msg[0] == '\0');
    p = preset(HGDO_PRESET_CRAZYFLIE);
    CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_OK);
    CHECK(hgdo_params_preset(&p, 9) == HGDO_ERR_PARAM);
}

/* Each invalid value is rejected with a message starting with the field's name. */
static void invalid_params_name_the_field(void)
{
    char msg[96];
    hgdo_params_t base = preset(HGDO_PRESET_PAPER);
    hgdo_params_t p;
#define EXPECT_REJECT(field_name, statement)                                                   \
    do {                                                                                       \
        p = base;                                                                              \
        statement;                                                                             \
        CHECK(hgdo_params_check(&p, msg, sizeof msg) == HGDO_ERR_PARAM);                       \
        CHECK(strncmp(msg, field_name ": ", strlen(field_name ": ")) == 0);                    \
    } while (0)
    EXPECT_REJECT("eps1", p.eps1 = 0.0f);
    EXPECT_REJECT("eps1", p.eps1 = -0.01f);
    EXPECT_REJECT("eps2", p.eps2 = NAN);
    EXPECT_REJECT("mass_kg", p.mass_kg = -0.028f);
    EXPECT_REJECT("inertia_kgm2", p.inertia_kgm2[2] = 0.0f);
    EXPECT_REJECT("mu2", p.mu2[1] = 0.0f);
    EXPECT_REJECT("lambda1", p.lambda1[0] = -0.3f);
    EXPECT_REJECT("k2", p.k2[0] = -1.0f);
    EXPECT_REJECT("tilt_max_rad", p.tilt_max_rad = 2.0f);
    EXPECT_REJECT("outer_rate_hz", p.outer_rate_hz = 0);
    EXPECT_REJECT("outer_rate_hz", p.outer_rate_hz = 300);
    EXPECT_REJECT("inner_rate_hz", p.inner_rate_hz = -500);
    EXPECT_REJECT("tick_rate_hz", p.tick_rate_hz = 0);
    EXPECT_REJECT("observer", p.observer = 5);
    EXPECT_REJECT("mixer", p.mixer = -1);
    EXPECT_REJECT("thrust_max_n", p.thrust_max_n = 1.0f);
    EXPECT_REJECT("motor_tau_s", p.motor_tau_s = -0.02f);
    /* forward Euler is unstable at dt/eps >= 2: rejected, not run */
    EXPECT_REJECT("eps1", (p.discretisation = HGDO_DISC_EULER, p.eps1 = 0.004f));
#undef EXPECT_REJECT
    /* a short buffer still gets a NUL-terminated prefix */
    p = base;
    p.eps1 = 0.0f;
    char tiny[5];
    hgdo_params_check(&p, tiny, sizeof tiny);
    CHECK(strcmp(tiny, "eps1") == 0);
}

static void failed_set_params_changes_nothing(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_PAPER);
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    hgdo_controller_t before = c;
    p.eps2 = -1.0f;
    CHECK(hgdo_set_params(&c, &p) == HGDO_ERR_PARAM);
    CHECK(memcmp(&before, &c, sizeof c) == 0);
    CHECK(hgdo_init(0, &p) == HGDO_ERR_NULL);
}

static void loops_run_on_their_ticks(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_init(&c, &p);
    hgdo_measurement_t m = level_at(0.5f);
    hgdo_setpoint_t sp = hover_at(0.5f);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    for (uint32_t tick = 1; tick <= 100; tick++) {
        CHECK(hgdo_step(&c, &m, &sp, tick, &out) == HGDO_OK);
        int outer = (out.event_flags & HGDO_FLAG_OUTER_RAN) != 0;
        int inner = (out.event_flags & HGDO_FLAG_INNER_RAN) != 0;
        /* 100 Hz and 500 Hz on the 1 kHz tick; tick 1 runs the outer loop once to have a
           command (the observer waits for tick 10) */
        CHECK(outer == (tick % 10u == 0u || tick == 1u));
        CHECK(inner == (tick % 2u == 0u));
    }
    p.outer_rate_hz = 500; /* the "all 500 Hz" option */
    CHECK(hgdo_set_params(&c, &p) == HGDO_OK);
    hgdo_step(&c, &m, &sp, 102, &out);
    CHECK((out.event_flags & (HGDO_FLAG_OUTER_RAN | HGDO_FLAG_INNER_RAN)) ==
          (HGDO_FLAG_OUTER_RAN | HGDO_FLAG_INNER_RAN));
}

static void hover_equilibrium_needs_m_g(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    /* without the motor model: that model starts at rest (motors off after a reset), and with
       a frozen measurement its spin-up would look like a disturbance that never goes away */
    p.motor_tau_s = 0.0f;
    hgdo_init(&c, &p);
    hgdo_measurement_t m = level_at(0.5f);
    hgdo_setpoint_t sp = hover_at(0.5f);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    for (uint32_t tick = 1; tick <= 200; tick++) {
        hgdo_step(&c, &m, &sp, tick, &out);
    }
    /* at rest on the setpoint with no disturbance: T = m g, no torque, level command.
       The observer sees x' = 0 and w1 = g - T/m = 0, so dhat stays 0 up to rounding. */
    CHECK_NEAR(out.thrust_n, 0.029f * 9.81f, 1e-6f);
    for (int i = 0; i < 4; i++) {
        CHECK_NEAR(out.motor[i], 0.029f * 9.81f / 4.0f / 0.12f, 1e-5f);
    }
    for (int i = 0; i < 3; i++) {
        CHECK_NEAR(out.torque_nm[i], 0.0f, 1e-12f);
        CHECK_NEAR(out.dhat1_mps2[i], 0.0f, 1e-5f);
        CHECK_NEAR(out.eta_cmd_rad[i], 0.0f, 1e-7f);
    }
}

static void skipped_ticks_keep_the_output(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_init(&c, &p);
    hgdo_measurement_t m = level_at(0.4f);
    hgdo_setpoint_t sp = hover_at(0.5f);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    for (uint32_t tick = 1; tick <= 20; tick++) {
        hgdo_step(&c, &m, &sp, tick, &out);
    }
    hgdo_output_t after_inner = out;
    m.gyro_radps[0] = 0.5f; /* would change the torque if the inner loop ran */
    hgdo_step(&c, &m, &sp, 21, &out);
    CHECK(out.event_flags == 0u);
    CHECK(memcmp(out.motor, after_inner.motor, sizeof out.motor) == 0);
    CHECK(memcmp(out.torque_cmd_nm, after_inner.torque_cmd_nm, sizeof out.torque_cmd_nm) == 0);
}

static void null_setpoint_cuts_and_resets(void)
{
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_init(&c, &p);
    hgdo_measurement_t m = level_at(0.3f);
    m.velocity_mps[0] = 0.2f;
    hgdo_setpoint_t sp = hover_at(0.5f);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    for (uint32_t tick = 1; tick <= 50; tick++) {
        hgdo_step(&c, &m, &sp, tick, &out);
    }
    CHECK(c.obs1.initialised && out.motor[0] > 0.0f);
    hgdo_setpoint_t off;
    memset(&off, 0, sizeof off);
    CHECK(hgdo_step(&c, &m, &off, 51, &out) == HGDO_OK);
    CHECK(out.event_flags & HGDO_FLAG_CUT);
    for (int i = 0; i < 4; i++) {
        CHECK(out.motor[i] == 0.0f);
    }
    CHECK(!c.obs1.initialised && !c.obs2.initialised && !c.ref.initialised);
    CHECK(c.obs1.dhat[0] == 0.0f && c.have_outer_cmd == 0);
}

/* Every float of the measurement and of the setpoint, poisoned in turn. */
static void bad_input_never_reaches_the_motors(void)
{
    const float poisons[3] = {NAN, INFINITY, -1.0e30f};
    const size_t n_meas = sizeof(hgdo_measurement_t) / sizeof(float);
    const size_t n_sp = (sizeof(hgdo_setpoint_t) - sizeof(int32_t)) / sizeof(float);
    for (int which = 0; which < 2; which++) {
        size_t count = which == 0 ? n_meas : n_sp;
        for (size_t field = 0; field < count; field++) {
            for (int k = 0; k < 3; k++) {
                hgdo_controller_t c;
                hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
                p.fault_hold_ticks = 3;
                hgdo_init(&c, &p);
                hgdo_measurement_t m = level_at(0.45f);
                hgdo_setpoint_t sp = hover_at(0.5f);
                hgdo_output_t out;
                memset(&out, 0, sizeof out);
                for (uint32_t tick = 1; tick <= 39; tick++) {
                    hgdo_step(&c, &m, &sp, tick, &out);
                }
                float held[4];
                memcpy(held, out.motor, sizeof held);
                hgdo_observer_t obs1 = c.obs1, obs2 = c.obs2;
                if (which == 0) {
                    ((float *)&m)[field] = poisons[k];
                } else {
                    ((float *)&sp.position_m[0])[field] = poisons[k];
                }
                /* from tick 40, an outer tick: it reads every field */
                for (uint32_t tick = 40; tick <= 45; tick++) {
                    CHECK(hgdo_step(&c, &m, &sp, tick, &out) == HGDO_ERR_INPUT);
                    CHECK(out.status == HGDO_ERR_INPUT);
                    for (int i = 0; i < 4; i++) {
                        /* held for fault_hold_ticks = 3 ticks, then cut to zero */
                        float expected = (tick <= 42u) ? held[i] : 0.0f;
                        CHECK(out.motor[i] == expected);
                    }
                    if (tick == 42u) {
                        /* the observers are untouched by rejected ticks during the hold */
                        CHECK(memcmp(&obs1, &c.obs1, sizeof obs1) == 0);
                        CHECK(memcmp(&obs2, &c.obs2, sizeof obs2) == 0);
                    }
                }
                /* and restarted by the cut (test_safety.c checks the whole state) */
                CHECK(c.obs1.initialised == 0 && c.obs2.initialised == 0);
            }
        }
    }
    hgdo_controller_t c;
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_init(&c, &p);
    hgdo_measurement_t m = level_at(0.5f);
    hgdo_setpoint_t sp = hover_at(0.5f);
    hgdo_output_t out;
    sp.mode = 17; /* unknown mode */
    CHECK(hgdo_step(&c, &m, &sp, 2, &out) == HGDO_ERR_INPUT);
    CHECK(out.motor[0] == 0.0f);
    CHECK(hgdo_step(&c, 0, &sp, 2, &out) == HGDO_ERR_NULL);
    CHECK(out.motor[0] == 0.0f && out.motor[3] == 0.0f);
    CHECK(hgdo_step(&c, &m, &sp, 2, 0) == HGDO_ERR_NULL);
}

static void batch_equals_single_steps(void)
{
    hgdo_params_t p = preset(HGDO_PRESET_CRAZYFLIE);
    hgdo_controller_t a, b;
    hgdo_init(&a, &p);
    hgdo_init(&b, &p);
    enum { N = 300 };
    static hgdo_measurement_t m[N];
    static hgdo_setpoint_t sp[N];
    static hgdo_output_t batch[N];
    for (int i = 0; i < N; i++) {
        m[i] = level_at(0.4f + 0.001f * (float)i);
        m[i].gyro_radps[1] = 0.01f * sinf(0.05f * (float)i);
        sp[i] = hover_at(0.5f);
    }
    memset(&batch[0], 0, sizeof batch[0]);
    CHECK(hgdo_run_batch(&a, m, sp, 1u, N, batch) == 0);
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    for (int i = 0; i < N; i++) {
        hgdo_step(&b, &m[i], &sp[i], 1u + (uint32_t)i, &out);
        CHECK(memcmp(&out, &batch[i], sizeof out) == 0);
    }
    CHECK(hgdo_run_batch(&a, 0, sp, 1u, N, batch) == -1);
}

static void layout_is_reported(void)
{
    CHECK(hgdo_struct_size(HGDO_STRUCT_OUTPUT) == sizeof(hgdo_output_t));
    CHECK(hgdo_struct_size(HGDO_STRUCT_CONTROLLER) == sizeof(hgdo_controller_t));
    CHECK(hgdo_struct_size(99) == 0u);
    CHECK(hgdo_layout_version() == HGDO_LAYOUT_VERSION);
}

int main(void)
{
    RUN_TEST(presets_are_valid);
    RUN_TEST(invalid_params_name_the_field);
    RUN_TEST(failed_set_params_changes_nothing);
    RUN_TEST(loops_run_on_their_ticks);
    RUN_TEST(hover_equilibrium_needs_m_g);
    RUN_TEST(skipped_ticks_keep_the_output);
    RUN_TEST(null_setpoint_cuts_and_resets);
    RUN_TEST(bad_input_never_reaches_the_motors);
    RUN_TEST(batch_equals_single_steps);
    RUN_TEST(layout_is_reported);
    return check_summary();
}
