/*
 * fuzz_adapter.c - drives the firmware adapter's controllerOutOfTree (host build on the
 * project's mirrors of the firmware types) with random and structured episodes, and checks
 * every tick (issue 9):
 *  - control_t finite and in range: force mode each normalised force in [0, 1]; force/torque
 *    mode thrust in [0, 4 THRUST_MAX], torques finite and bounded;
 *  - what a step reads (csrc/hgdo.h, hgdo_step_reads; modelled here): a steady position-mode
 *    step (the last step accepted, the same setpoint modes) reads only the modes when
 *    neither loop is due and the state's attitude, quaternion and gyro when only the inner
 *    loop is; a bad value in a field the step reads makes it bad, and in a burst one the
 *    step does not read leaves it as a twin adapter fed the clean value (output, control,
 *    the inputs kept);
 *  - the cut schedule: a run of n consecutive bad steps holds the output of the last good
 *    step while n <= 50 and is exactly zero after, in both output modes;
 *  - every float of the adapter's and the controller's state finite
 *    (hgdo_adapter_nonfinite_count);
 *  - recovery: when valid input returns after a bad burst, the first step is OK and within
 *    RECOVERY_STEPS the output is the controller's own again (neither held nor cut), and
 *    holding position with the default parameters, at least one motor is running.
 * Episodes, on fuzz_common's valid synthetic flights and random numbers (converted to
 * firmware units): valid flight (commander, hover, full-state and manual attitude
 * setpoints, the off setpoint), bad bursts of 1/49/50/51 steps and 2 s in random state or setpoint fields
 * (NaN, +-Inf, huge, random bit patterns, bad quaternions, bad yaw rates), garbage setpoint
 * modes, random param writes mid-flight (valid, invalid, random bits, torn: half the bytes,
 * steps, then the rest and the callback), both output modes.
 *
 *   fuzz_adapter [ticks] [seed] [episode mask]   (default 1000000 ticks, seed 1, all: 255)
 *
 * Prints the counts; exits 1 at the first violation with the episode, step and what failed.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "fuzz_common.h"
#include "hgdo.h"
#include "hgdo_adapter.h"
#include "param.h"
#include "platform_defaults.h"
#include "stabilizer_types.h"

const hgdo_host_param_t *hgdo_host_param_table_hgdo(void);

#define HOLD_STEPS 50      /* the core's fault_hold_ticks (both presets) */
#define RECOVERY_STEPS 2   /* firmware_patch/README.md: back by the next attitude step */

#define RAD_TO_DEG 57.2957795f

/* ---- random numbers: fuzz_common's generator ----------------------------------------------- */
static fuzz_rng_t rng;

static uint32_t rng_below(uint32_t n)
{
    return fuzz_below(&rng, n);
}

static float rng_uniform(float lo, float hi)
{
    return fuzz_range(&rng, lo, hi);
}

/* ---- counts ------------------------------------------------------------------------------- */
static struct {
    uint64_t ticks, bad_ticks, held_ticks, cut_ticks, recoveries, episodes[8];
    uint64_t param_writes, params_rejected, torn_writes, force_torque_ticks, garbage_modes;
} count;

static const char *const episode_names[8] = {"valid flight", "bad burst", "bad 2 s",
                                             "garbage modes", "param writes", "torn writes",
                                             "bit patterns", "off/on"};

static int episode_kind;
static uint64_t episode_step;

static void violation(const char *what)
{
    fprintf(stderr, "VIOLATION after %llu ticks, episode '%s' step %llu: %s\n",
            (unsigned long long)count.ticks, episode_names[episode_kind],
            (unsigned long long)episode_step, what);
    exit(1);
}

/* ---- the firmware's structs --------------------------------------------------------------- */
static state_t state;
static sensorData_t sensors;
static setpoint_t setpoint;
static control_t control;
static uint32_t step_counter = 1;

/* The episode's valid synthetic flight (fuzz_common), sampled at the current step and
   written in firmware units; and how its setpoint is sent. */
static fuzz_flight_t flight;
static hgdo_measurement_t flight_m;
static hgdo_setpoint_t flight_sp;
static uint32_t setpoint_style;

static void new_flight(void)
{
    fuzz_flight_start(&rng, &flight);
    setpoint_style = rng_below(4);
}

static void quaternion_from_euler(const float eta[3], quaternion_t *q)
{
    float cr = cosf(eta[0] / 2), sr = sinf(eta[0] / 2), cp = cosf(eta[1] / 2);
    float sp = sinf(eta[1] / 2), cy = cosf(eta[2] / 2), sy = sinf(eta[2] / 2);
    q->w = cr * cp * cy + sr * sp * sy;
    q->x = sr * cp * cy - cr * sp * sy;
    q->y = cr * sp * cy + sr * cp * sy;
    q->z = cr * cp * sy - sr * sp * cy;
}

/* state->attitude as the firmware's estimators write it: from the quaternion they store, in
   degrees with the legacy pitch sign (kalman_core.c's formulas, written out here). */
static void attitude_from_quaternion(const quaternion_t *q, attitude_t *a)
{
    float w = q->w, x = q->x, y = q->y, z = q->z;
    float sin_pitch = 2.0f * (w * y - x * z);
    sin_pitch = sin_pitch > 1.0f ? 1.0f : (sin_pitch < -1.0f ? -1.0f : sin_pitch);
    a->roll = atan2f(2.0f * (w * x + y * z), w * w - x * x - y * y + z * z) * RAD_TO_DEG;
    a->pitch = -asinf(sin_pitch) * RAD_TO_DEG;
    a->yaw = atan2f(2.0f * (w * z + x * y), w * w + x * x - y * y - z * z) * RAD_TO_DEG;
}

static void valid_state(void)
{
    fuzz_flight_sample(&flight, step_counter, &flight_m, &flight_sp);
    state.position.x = flight_m.position_m[0];
    state.position.y = flight_m.position_m[1];
    state.position.z = flight_m.position_m[2];
    state.velocity.x = flight_m.velocity_mps[0];
    state.velocity.y = flight_m.velocity_mps[1];
    state.velocity.z = flight_m.velocity_mps[2];
    quaternion_from_euler(flight_m.eta_rad, &state.attitudeQuaternion);
    attitude_from_quaternion(&state.attitudeQuaternion, &state.attitude);
    sensors.gyro.x = flight_m.gyro_radps[0] * RAD_TO_DEG;
    sensors.gyro.y = flight_m.gyro_radps[1] * RAD_TO_DEG;
    sensors.gyro.z = flight_m.gyro_radps[2] * RAD_TO_DEG;
}

static void clear_setpoint(void)
{
    memset(&setpoint, 0, sizeof setpoint);
}

/* The flight's setpoint as one of the firmware's commanders sends it (call after
   valid_state, which samples the flight). */
static void valid_setpoint(void)
{
    clear_setpoint();
    setpoint_mode_t *m = &setpoint.mode;
    const hgdo_setpoint_t *f = &flight_sp;
    setpoint.position.x = f->position_m[0];
    setpoint.position.y = f->position_m[1];
    setpoint.position.z = f->position_m[2];
    setpoint.velocity.x = f->velocity_mps[0];
    setpoint.velocity.y = f->velocity_mps[1];
    setpoint.velocity.z = f->velocity_mps[2];
    setpoint.acceleration.x = f->acceleration_mps2[0];
    setpoint.acceleration.y = f->acceleration_mps2[1];
    setpoint.acceleration.z = f->acceleration_mps2[2];
    if (f->mode == HGDO_MODE_ATTITUDE) { /* manual: legacy pitch sign and thrust scale */
        m->roll = m->pitch = modeAbs;
        m->yaw = modeVelocity;
        setpoint.attitude.roll = f->eta_rad[0] * RAD_TO_DEG;
        setpoint.attitude.pitch = -f->eta_rad[1] * RAD_TO_DEG;
        setpoint.attitudeRate.yaw = rng_uniform(-200.0f, 200.0f);
        setpoint.thrust = f->thrust_n / (4.0f * THRUST_MAX) * 65535.0f;
        return;
    }
    float yaw = f->yaw_rad;
    switch (setpoint_style) {
    case 0: /* high-level commander */
        m->x = m->y = m->z = modeAbs;
        m->yaw = modeAbs;
        setpoint.attitude.yaw = yaw * RAD_TO_DEG;
        break;
    case 1: /* hover: body velocity, absolute height, yaw rate */
        m->x = m->y = modeVelocity;
        m->z = modeAbs;
        m->yaw = modeVelocity;
        setpoint.velocity_body = true;
        setpoint.attitudeRate.yaw = rng_uniform(-400.0f, 400.0f);
        break;
    case 2: /* full state */
        m->x = m->y = m->z = modeAbs;
        m->quat = modeAbs;
        setpoint.attitudeQuaternion.z = sinf(yaw / 2);
        setpoint.attitudeQuaternion.w = cosf(yaw / 2);
        setpoint.attitudeRate.roll = rng_uniform(-100.0f, 100.0f);
        break;
    default: /* position, yaw held */
        m->x = m->y = m->z = modeAbs;
        break;
    }
}

static void hover_setpoint(void)
{
    clear_setpoint();
    setpoint.mode.x = setpoint.mode.y = setpoint.mode.z = modeAbs;
    setpoint.position.x = state.position.x;
    setpoint.position.y = state.position.y;
    setpoint.position.z = state.position.z;
}

/* Float fields of the state the adapter always reads, and of the setpoint. */
static float *const state_fields[] = {
    &state.position.x, &state.position.y, &state.position.z, &state.velocity.x,
    &state.velocity.y, &state.velocity.z, &state.attitudeQuaternion.x,
    &state.attitudeQuaternion.y, &state.attitudeQuaternion.z, &state.attitudeQuaternion.w,
    &state.attitude.roll, &state.attitude.pitch, &state.attitude.yaw,
    &sensors.gyro.x, &sensors.gyro.y, &sensors.gyro.z};
/* Limits in firmware units (state fields in the order above): |x| beyond is bad. The gyro's
   1e3 rad/s in deg/s with 1 % margin, so the conversion cannot round it back in range; a
   quaternion component beyond 2 fails the norm check; the estimator's angles beyond their
   range (+-180, +-90, +-180 deg, with the adapter's 0.01 deg margin). */
static const float state_limits[] = {
    FUZZ_LIMIT_POSITION_M, FUZZ_LIMIT_POSITION_M, FUZZ_LIMIT_POSITION_M,
    FUZZ_LIMIT_VELOCITY_MPS, FUZZ_LIMIT_VELOCITY_MPS, FUZZ_LIMIT_VELOCITY_MPS,
    2.0f, 2.0f, 2.0f, 2.0f, 180.01f, 90.01f, 180.01f,
    1.01f * FUZZ_LIMIT_RATE_RADPS * RAD_TO_DEG, 1.01f * FUZZ_LIMIT_RATE_RADPS * RAD_TO_DEG,
    1.01f * FUZZ_LIMIT_RATE_RADPS * RAD_TO_DEG};
static const float setpoint_limits[] = {
    FUZZ_LIMIT_POSITION_M, FUZZ_LIMIT_POSITION_M, FUZZ_LIMIT_POSITION_M,
    FUZZ_LIMIT_VELOCITY_MPS, FUZZ_LIMIT_VELOCITY_MPS, FUZZ_LIMIT_VELOCITY_MPS,
    FUZZ_LIMIT_ACCEL_MPS2, FUZZ_LIMIT_ACCEL_MPS2, FUZZ_LIMIT_ACCEL_MPS2,
    1e30f, 1e30f, 1e30f, 1e30f, 2.0f, 2.0f, 2.0f, 2.0f, 1e30f};
static float *const setpoint_fields[] = {
    &setpoint.position.x, &setpoint.position.y, &setpoint.position.z, &setpoint.velocity.x,
    &setpoint.velocity.y, &setpoint.velocity.z, &setpoint.acceleration.x,
    &setpoint.acceleration.y, &setpoint.acceleration.z, &setpoint.attitude.roll,
    &setpoint.attitude.pitch, &setpoint.attitude.yaw, &setpoint.attitudeRate.yaw,
    &setpoint.attitudeQuaternion.x, &setpoint.attitudeQuaternion.y,
    &setpoint.attitudeQuaternion.z, &setpoint.attitudeQuaternion.w, &setpoint.thrust};
#define N_STATE_FIELDS (sizeof state_fields / sizeof state_fields[0])
#define N_SETPOINT_FIELDS (sizeof setpoint_fields / sizeof setpoint_fields[0])
_Static_assert(sizeof state_limits / sizeof state_limits[0] == N_STATE_FIELDS, "limits");
_Static_assert(sizeof setpoint_limits / sizeof setpoint_limits[0] == N_SETPOINT_FIELDS, "limits");

/* A bad value into one field: a state field, a setpoint field, or a bad quaternion (norm 0
   or 2). target < 0 picks at random. Returns 1 if the step must be bad: a state field, or
   one of the first 9 setpoint fields (position, velocity, acceleration: a position hold
   uses them all). */
#define N_TARGETS (N_STATE_FIELDS + N_SETPOINT_FIELDS + 2u)
#define POSITION_SETPOINT_FIELDS 9u

static int inject_bad(int target)
{
    uint32_t pick = (target < 0) ? rng_below(N_TARGETS) : (uint32_t)target;
    if (pick < N_STATE_FIELDS) {
        *state_fields[pick] = fuzz_bad_value(&rng, state_limits[pick]);
        return 1;
    }
    pick -= N_STATE_FIELDS;
    if (pick < N_SETPOINT_FIELDS) {
        *setpoint_fields[pick] = fuzz_bad_value(&rng, setpoint_limits[pick]);
        return pick < POSITION_SETPOINT_FIELDS && setpoint.mode.x == modeAbs &&
               setpoint.mode.y == modeAbs && setpoint.mode.z == modeAbs;
    }
    float scale = (pick == N_SETPOINT_FIELDS) ? 0.0f : 2.0f;
    state.attitudeQuaternion.x *= scale;
    state.attitudeQuaternion.y *= scale;
    state.attitudeQuaternion.z *= scale;
    state.attitudeQuaternion.w *= scale;
    return 1;
}

/* Which steps read a target of inject_bad (the model of hgdo_step_reads, with the adapter
   converting only what is read): position and velocity and the setpoint on steps that read
   everything, the quaternion, the attitude and the gyro also on inner-only steps. */
enum { READS_MODE, READS_ATTITUDE, READS_ALL };

static int target_read(int target, int reads)
{
    if (reads == READS_ALL) {
        return 1;
    }
    int attitude_state_field = target >= 6 && target < (int)N_STATE_FIELDS; /* quat, att, gyro */
    int bad_quaternion = target >= (int)(N_STATE_FIELDS + N_SETPOINT_FIELDS);
    return reads == READS_ATTITUDE && (attitude_state_field || bad_quaternion);
}

/* A field whose bad value makes a position-hold step bad (for unbroken bursts). */
static int burst_target(void)
{
    uint32_t pick = rng_below(N_STATE_FIELDS + POSITION_SETPOINT_FIELDS + 2u);
    if (pick < N_STATE_FIELDS + POSITION_SETPOINT_FIELDS) {
        return (int)pick;
    }
    return (int)(N_STATE_FIELDS + N_SETPOINT_FIELDS + (pick - N_STATE_FIELDS -
                                                        POSITION_SETPOINT_FIELDS));
}

/* ---- parameter writes, as the param task does them ---------------------------------------- */
static const hgdo_host_param_t *params_table;
static int n_params;

static int param_size(uint16_t type)
{
    return ((type & 0x0F) == PARAM_FLOAT) ? 4 : 1; /* the adapter has floats and uint8s */
}

static void random_param_value(const hgdo_host_param_t *e, uint8_t out[4])
{
    if (param_size(e->type) == 1) {
        out[0] = (uint8_t)((rng_below(4) == 0) ? rng_below(256) : rng_below(5));
        return;
    }
    float current;
    memcpy(&current, e->address, 4);
    float v;
    switch (rng_below(5)) {
    case 0: v = fuzz_bad_value(&rng, 1e3f); break;
    case 1: v = fuzz_bits_float(&rng); break;
    case 2: v = -current; break;
    default: v = current * rng_uniform(0.5f, 1.5f); break; /* plausible retune */
    }
    memcpy(out, &v, 4);
}

static int pick_writable_param(void)
{
    for (;;) {
        int i = 1 + (int)rng_below((uint32_t)n_params);
        if ((params_table[i].type & PARAM_RONLY) == 0) {
            return i;
        }
    }
}

/* A whole write: copy, then the callback. */
static void param_write(int i, const uint8_t value[4])
{
    const hgdo_host_param_t *e = &params_table[i];
    memcpy(e->address, value, (size_t)param_size(e->type));
    if (e->callback != 0) {
        e->callback();
    }
    count.param_writes++;
}

static void set_out_mode(uint8_t mode)
{
    for (int i = 1; i <= n_params; i++) {
        if (strcmp(params_table[i].name, "outMode") == 0) {
            uint8_t v[4] = {mode, 0, 0, 0};
            param_write(i, v);
            return;
        }
    }
    violation("no outMode parameter");
}

/* ---- one step and its checks -------------------------------------------------------------- */
static control_t last_good;     /* output of the last step the core accepted */
static int bad_run;             /* consecutive bad steps */
static int recovering;          /* steps since valid input returned after a burst, 0 = no */
static int default_params;      /* no param write since the last reset of the parameters */
static int hovering;            /* a burst episode: hold position where the vehicle is */
static uint8_t out_mode;
static int steady;              /* the last step: accepted, position kind */
static setpoint_mode_t steady_modes; /* and its setpoint modes */
static uint64_t unread_bad_steps, twin_compared;

/* What the coming step reads, modelled: see target_read. */
static int step_reads(void)
{
    const hgdo_params_t *p = hgdo_adapter_params();
    uint32_t per_outer = (uint32_t)(p->tick_rate_hz / p->outer_rate_hz);
    uint32_t per_inner = (uint32_t)(p->tick_rate_hz / p->inner_rate_hz);
    if (!steady || memcmp(&steady_modes, &setpoint.mode, sizeof steady_modes) != 0 ||
        step_counter % per_outer == 0u) {
        return READS_ALL;
    }
    return (step_counter % per_inner == 0u) ? READS_ATTITUDE : READS_MODE;
}

static int control_equal(const control_t *a, const control_t *b)
{
    return a->controlMode == b->controlMode &&
           memcmp(a->normalizedForces, b->normalizedForces, sizeof a->normalizedForces) == 0;
}

static int control_zero(const control_t *c)
{
    for (int i = 0; i < 4; i++) {
        if (c->normalizedForces[i] != 0.0f) {
            return 0;
        }
    }
    return 1;
}

static int in_range(float v, float lo, float hi)
{
    return v >= lo && v <= hi; /* false for NaN */
}

static void check_control_range(void)
{
    if (control.controlMode == controlModeForce) {
        for (int i = 0; i < 4; i++) {
            if (!in_range(control.normalizedForces[i], 0.0f, 1.0f)) {
                violation("a normalised force is not finite or outside [0, 1]");
            }
        }
    } else if (control.controlMode == controlModeForceTorque) {
        count.force_torque_ticks++;
        if (!in_range(control.thrustSi, 0.0f, 4.0f * THRUST_MAX)) {
            violation("force/torque thrust not finite or outside [0, 4 THRUST_MAX]");
        }
        /* every motor at most THRUST_MAX at the arm: |tau| <= 4 THRUST_MAX ARM_LENGTH */
        float limit = 4.0f * THRUST_MAX * ARM_LENGTH;
        for (int i = 0; i < 3; i++) {
            if (!in_range(control.torque[i], -limit, limit)) {
                violation("force/torque torque not finite or out of range");
            }
        }
    } else {
        violation("control mode neither force nor force/torque");
    }
}

/* expect_bad: 1 = the step must be bad, 0 = it must be accepted, -1 = no expectation.
   Returns the core's status. */
static int32_t step(int expect_bad)
{
    controllerOutOfTree(&control, &setpoint, &sensors, &state, step_counter++);
    count.ticks++;
    episode_step++;
    int32_t status = hgdo_adapter_output()->status;
    steady = status == HGDO_OK && hgdo_adapter_setpoint_kind() == HGDO_SP_POSITION;
    steady_modes = setpoint.mode;
    check_control_range();
    if (hgdo_adapter_nonfinite_count() != 0u) {
        violation("a non-finite value in the adapter's or the controller's state");
    }
    if (expect_bad > 0 && status == HGDO_OK) {
        violation("bad input in a field the step reads accepted");
    }
    if (expect_bad == 0 && status != HGDO_OK) {
        violation("valid input (or bad input in a field the step does not read) rejected");
    }
    if (status != HGDO_OK) {
        count.bad_ticks++;
        bad_run++;
        recovering = 0;
        if (bad_run <= HOLD_STEPS) {
            count.held_ticks++;
            if (!control_equal(&control, &last_good)) {
                violation("output during the hold is not the last good output");
            }
        } else {
            count.cut_ticks++;
            if (!control_zero(&control)) {
                violation("output after the hold is not zero");
            }
        }
        return status;
    }
    /* recovery: consecutive good flight steps after a bad run (an off step ends the flight) */
    if (hgdo_adapter_setpoint()->mode == HGDO_MODE_OFF) {
        recovering = 0;
    } else if (bad_run > 0) {
        recovering = 1;
        count.recoveries++;
    } else if (recovering > 0) {
        recovering++;
    }
    bad_run = 0;
    uint32_t flags = hgdo_adapter_output()->event_flags;
    if (recovering > RECOVERY_STEPS) {
        if ((flags & (HGDO_FLAG_HOLD | HGDO_FLAG_CUT)) != 0u) {
            violation("not recovered within RECOVERY_STEPS after valid input returned");
        }
        if (default_params && hovering) {
            const float *f = control.normalizedForces;
            int running = (control.controlMode == controlModeForce)
                              ? (f[0] > 0.0f || f[1] > 0.0f || f[2] > 0.0f || f[3] > 0.0f)
                              : (control.thrustSi > 0.0f);
            if (!running) {
                violation("no motor running after recovery in position mode");
            }
        }
        recovering = 0;
    }
    last_good = control;
    return status;
}

/* ---- episodes ----------------------------------------------------------------------------- */
static void episode_valid(int steps)
{
    valid_state();
    valid_setpoint();
    for (int k = 0; k < steps; k++) {
        if (k % 10 == 0) { /* a new setpoint at 100 Hz, a new state estimate at 100 Hz */
            valid_state();
            if (rng_below(4) != 0) {
                valid_setpoint();
            }
        }
        step(0);
    }
}

static void episode_burst(int length)
{
    hovering = 1;
    valid_state();
    hover_setpoint();
    for (int k = 0; k < 20; k++) {
        step(0);
    }
    int target = burst_target();
    static uint8_t twin[1u << 16]; /* an adapter instance, fed the clean inputs */
    if (hgdo_adapter_size() > sizeof twin) {
        violation("the twin buffer is smaller than an adapter instance");
    }
    for (int k = 0; k < length; k++) {
        valid_state();
        hover_setpoint();
        int read = target_read(target, step_reads());
        if (!read) { /* the twin steps the same state on the clean inputs */
            hgdo_adapter_t *tw = (hgdo_adapter_t *)(void *)twin;
            memcpy(twin, hgdo_adapter_instance(), hgdo_adapter_size());
            state_t clean_state = state;
            sensorData_t clean_sensors = sensors;
            setpoint_t clean_setpoint = setpoint;
            control_t twin_control = control;
            if (!inject_bad(target)) {
                violation("a burst target that does not make the step bad");
            }
            unread_bad_steps++;
            hgdo_adapter_step(tw, &twin_control, &clean_setpoint, &clean_sensors, &clean_state,
                              step_counter);
            step(0);
            if (memcmp(hgdo_adapter_output(), hgdo_adapter_output_of(tw),
                       sizeof(hgdo_output_t)) != 0 ||
                memcmp(hgdo_adapter_measurement(), hgdo_adapter_measurement_of(tw),
                       sizeof(hgdo_measurement_t)) != 0 ||
                memcmp(hgdo_adapter_setpoint(), hgdo_adapter_setpoint_of(tw),
                       sizeof(hgdo_setpoint_t)) != 0 ||
                !control_equal(&control, &twin_control)) {
                violation("a bad field the step does not read changed the step");
            }
            twin_compared++;
            continue;
        }
        if (!inject_bad(target)) {
            violation("a burst target that does not make the step bad");
        }
        step(1);
    }
    valid_state();
    hover_setpoint();
    for (int k = 0; k < 20; k++) {
        step(0);
    }
    hovering = 0;
}

static void episode_garbage_modes(int steps)
{
    valid_state();
    for (int k = 0; k < steps; k++) {
        valid_setpoint();
        stab_mode_t *modes[7] = {&setpoint.mode.x, &setpoint.mode.y, &setpoint.mode.z,
                                 &setpoint.mode.roll, &setpoint.mode.pitch, &setpoint.mode.yaw,
                                 &setpoint.mode.quat};
        for (int i = 0; i < 7; i++) {
            if (rng_below(3) == 0) {
                *modes[i] = (stab_mode_t)(rng_below(4) == 0 ? fuzz_u32(&rng) : rng_below(4));
            }
        }
        setpoint.velocity_body = rng_below(2) != 0;
        count.garbage_modes++;
        step(-1);
    }
}

static void episode_param_writes(int steps)
{
    valid_state();
    hover_setpoint();
    default_params = 0;
    for (int k = 0; k < steps; k++) {
        if (rng_below(5) == 0) {
            uint8_t v[4];
            int i = pick_writable_param();
            random_param_value(&params_table[i], v);
            param_write(i, v);
        }
        if (k % 10 == 0) {
            valid_state();
            hover_setpoint();
        }
        step(-1);
    }
}

/* Set-by-name copies byte by byte: the stabilizer steps in the middle of a copy. The applied
   parameters must not change until the callback ran. */
static void episode_torn_writes(int steps)
{
    valid_state();
    hover_setpoint();
    default_params = 0;
    for (int k = 0; k < steps; k += 8) {
        int i = pick_writable_param();
        const hgdo_host_param_t *e = &params_table[i];
        uint8_t v[4];
        random_param_value(e, v);
        int size = param_size(e->type);
        int part = 1 + (int)rng_below((uint32_t)size);
        hgdo_params_t before = *hgdo_adapter_params();
        memcpy(e->address, v, (size_t)part);
        for (int j = 0; j < 4; j++) {
            step(-1);
            if (memcmp(&before, hgdo_adapter_params(), sizeof before) != 0) {
                violation("parameters changed during a torn write (before its callback)");
            }
        }
        memcpy((uint8_t *)e->address + part, v + part, (size_t)(size - part));
        step(-1);
        if (memcmp(&before, hgdo_adapter_params(), sizeof before) != 0) {
            violation("parameters changed before the write's callback");
        }
        if (e->callback != 0) {
            e->callback();
        }
        count.param_writes++;
        count.torn_writes++;
        for (int j = 0; j < 3; j++) {
            step(-1);
        }
    }
}

static void episode_bit_patterns(int steps)
{
    for (int k = 0; k < steps; k++) {
        valid_state();
        valid_setpoint();
        int n = 1 + (int)rng_below(3);
        int in_state = 0;
        for (int j = 0; j < n; j++) {
            uint32_t pick = rng_below(N_STATE_FIELDS + N_SETPOINT_FIELDS);
            float v = fuzz_bits_float(&rng);
            if (pick < N_STATE_FIELDS) {
                *state_fields[pick] = v;
            } else {
                *setpoint_fields[pick - N_STATE_FIELDS] = v;
            }
        }
        int reads = step_reads();
        for (size_t j = 0; j < N_STATE_FIELDS; j++) {
            /* finite values may be in range; a field the step does not read is no fault */
            in_state |= !isfinite(*state_fields[j]) && target_read((int)j, reads);
        }
        step(in_state ? 1 : -1);
    }
}

static void episode_off_on(int steps)
{
    valid_state();
    for (int k = 0; k < steps; k++) {
        if (rng_below(3) == 0) {
            clear_setpoint();
        } else {
            hover_setpoint();
        }
        if (rng_below(4) == 0) {
            inject_bad(-1);
        }
        step(-1);
    }
}

/* Back to the default preset, both output modes in turn, and a controller switch. */
static void reset_parameters(void)
{
    for (int i = 1; i <= n_params; i++) {
        if (strcmp(params_table[i].name, "preset") == 0) {
            uint8_t v[4] = {HGDO_PRESET_CRAZYFLIE, 0, 0, 0};
            param_write(i, v);
        }
    }
    out_mode = (uint8_t)rng_below(2);
    set_out_mode(out_mode);
    controllerOutOfTreeInit();
    memset(&last_good, 0, sizeof last_good); /* a bad first step holds the zero output */
    last_good.controlMode = out_mode ? controlModeForceTorque : controlModeForce;
    bad_run = 0;
    recovering = 0;
    default_params = 1;
}

int main(int argc, char **argv)
{
    uint64_t target = (argc > 1) ? strtoull(argv[1], 0, 10) : 1000000ull;
    uint64_t seed = (argc > 2) ? strtoull(argv[2], 0, 10) : 1ull;
    unsigned mask = (argc > 3) ? (unsigned)strtoul(argv[3], 0, 0) : 0xFFu;
    if ((mask & 0xFFu) == 0u) {
        fprintf(stderr, "fuzz_adapter: the episode mask selects no episode\n");
        return 2;
    }
    fuzz_rng_seed(&rng, seed);
    params_table = hgdo_host_param_table_hgdo();
    while (params_table[n_params + 1].type != HGDO_HOST_TABLE_END) {
        n_params++;
    }
    controllerOutOfTreeInit();
    reset_parameters();
    static const int burst_lengths[] = {1, 49, 50, 51};
    while (count.ticks < target) {
        if (rng_below(8) == 0) {
            reset_parameters();
        }
        episode_kind = (int)rng_below(8);
        if (((mask >> episode_kind) & 1u) == 0u) {
            continue;
        }
        episode_step = 0;
        count.episodes[episode_kind]++;
        new_flight();
        switch (episode_kind) {
        case 0: episode_valid(200 + (int)rng_below(800)); break;
        case 1: episode_burst(burst_lengths[rng_below(4)]); break;
        case 2: episode_burst(2000); break;
        case 3: episode_garbage_modes(100 + (int)rng_below(400)); break;
        case 4: episode_param_writes(200 + (int)rng_below(300)); break;
        case 5: episode_torn_writes(80); break;
        case 6: episode_bit_patterns(100 + (int)rng_below(400)); break;
        default: episode_off_on(100 + (int)rng_below(200)); break;
        }
    }
    printf("fuzz_adapter: %llu ticks, 0 violations (seed %llu, episode mask 0x%02x)\n",
           (unsigned long long)count.ticks, (unsigned long long)seed, mask & 0xFFu);
    printf("  bad ticks %llu (held %llu, cut %llu), recoveries checked %llu\n",
           (unsigned long long)count.bad_ticks, (unsigned long long)count.held_ticks,
           (unsigned long long)count.cut_ticks, (unsigned long long)count.recoveries);
    printf("  burst steps with a bad field the step does not read %llu (each compared with a "
           "twin on the clean inputs: %llu)\n",
           (unsigned long long)unread_bad_steps, (unsigned long long)twin_compared);
    printf("  param writes %llu (torn %llu), force/torque ticks %llu, garbage-mode ticks %llu\n",
           (unsigned long long)count.param_writes, (unsigned long long)count.torn_writes,
           (unsigned long long)count.force_torque_ticks, (unsigned long long)count.garbage_modes);
    printf("  episodes:");
    for (int i = 0; i < 8; i++) {
        printf(" %s %llu%s", episode_names[i], (unsigned long long)count.episodes[i],
               (i < 7) ? "," : "\n");
    }
    return 0;
}
