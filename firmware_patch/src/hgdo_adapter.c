/*
 * hgdo_adapter.c - the hgdo controller as a Crazyflie out-of-tree controller.
 *
 * Everything firmware-specific lives here and nothing else: unit and frame conversion
 * (degrees, the legacy pitch sign, the x,y,z,w quaternion order, gyro in deg/s), setpoint
 * modes, output through controlModeForce (or ForceTorque), the param and log groups, and the
 * DWT cycle counter. Rate gating is the core's own, on stabilizerStep (100 Hz position,
 * 500 Hz attitude/mixer by default). Select it with stabilizer.controller = 6.
 *
 * The same file builds on a PC against the project's declarations in firmware_patch/host/
 * so the Python harness can run controllerOutOfTree tick by tick as stabilizer.c does.
 */
#include <math.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "controller.h"
#include "log.h"
#include "param.h"
#include "stabilizer_types.h"

#include "hgdo.h"
#include "hgdo_adapter.h"

#define DEG_TO_RAD 0.0174532925199433f
#define LEGACY_THRUST_FULL_SCALE 65535.0f
#define MANUAL_THRUST_OFF 1.0f /* legacy thrust below this: motors off (as the PID does) */

/* ---- cycle counter ------------------------------------------------------------------------ */
#if defined(__ARM_ARCH_7EM__)
/* Cortex-M4 DWT (ARMv7-M ARM, C1.8): TRCENA in DEMCR, CYCCNTENA in DWT_CTRL, no CMSIS needed. */
#define HGDO_DEMCR (*(volatile uint32_t *)0xE000EDFCu)
#define HGDO_DWT_CTRL (*(volatile uint32_t *)0xE0001000u)
#define HGDO_DWT_CYCCNT (*(volatile uint32_t *)0xE0001004u)

static void cycle_counter_enable(void)
{
    HGDO_DEMCR |= (1u << 24);
    HGDO_DWT_CTRL |= 1u;
}

static inline uint32_t cycle_counter(void)
{
    return HGDO_DWT_CYCCNT;
}
#else
#include "hgdo_host_clock.h"

static void cycle_counter_enable(void)
{
}

static inline uint32_t cycle_counter(void)
{
    return hgdo_host_clock_ticks(); /* host: nanoseconds, not CPU cycles */
}
#endif

#ifdef CRAZYFLIE_FW
#include "FreeRTOS.h"
#include "app.h"
#include "task.h"

/* The app layer wants an entry point; the controller needs no task of its own. */
void appMain(void)
{
    while (1) {
        vTaskDelay(M2T(2000));
    }
}
#endif

/* ---- airframe: the firmware's own macros (they follow Kconfig) ---------------------------- */
/* On the vehicle this is the firmware's platform_defaults.h; the host build and the CMake
   Cortex-M4 check use the project's mirror in firmware_patch/host/include/. */
#include "platform_defaults.h"

#ifndef CONFIG_ENABLE_THRUST_BAT_COMPENSATED
#error "hgdo needs CONFIG_ENABLE_THRUST_BAT_COMPENSATED=y: without it a normalised force is raw PWM, not F / THRUST_MAX"
#endif

/* The airframe an instance flies: the firmware's macros by default (read-only params
   hgdo.armLength, thrustMax, thrustMin, thrust2Torque, cfMass, fixed on the vehicle); the host
   build can give an instance another (hgdo_adapter_set_airframe). */
typedef struct {
    float arm_length_m;
    float thrust_max_n;       /* per motor */
    float thrust_min_n;       /* per motor: below it a motor gets PWM 0 (motors.c) */
    float thrust_to_torque_m;
    float mass_kg;
} adapter_airframe_t;

#define ADAPTER_AIRFRAME_DEFAULTS {ARM_LENGTH, THRUST_MAX, THRUST_MIN, THRUST2TORQUE, CF_MASS}

static const adapter_airframe_t airframe_defaults = ADAPTER_AIRFRAME_DEFAULTS;

/* A preset of the core on an airframe: the airframe's constants replace the preset's; the
   crazyflie preset also takes the airframe's mass (the paper preset keeps the paper's). */
static int32_t preset_on_airframe(hgdo_params_t *p, const adapter_airframe_t *airframe,
                                  int32_t preset)
{
    int32_t status = hgdo_params_preset(p, preset);
    if (status != HGDO_OK) {
        return status;
    }
    p->arm_length_m = airframe->arm_length_m;
    p->thrust_to_torque_m = airframe->thrust_to_torque_m;
    p->motor_thrust_max_n = airframe->thrust_max_n;
    p->thrust_max_n = 4.0f * airframe->thrust_max_n;
    p->motor_thrust_min_n = airframe->thrust_min_n;
    if (preset == HGDO_PRESET_CRAZYFLIE) {
        p->mass_kg = airframe->mass_kg;
    }
    return HGDO_OK;
}

/* ---- tunables (param group "hgdo") -------------------------------------------------------- */
typedef struct {
    uint8_t preset;        /* 0 paper, 1 crazyflie: writing it reloads every tunable */
    uint8_t observer;      /* HGDO_OBSERVER_*: 0 SMC only, 1 HGDO, 2 UDE, 3 UDE paper start, 4 ESO */
    uint8_t out_mode;      /* HGDO_OUT_* */
    uint8_t pos_500hz;     /* 1: position loop at 500 Hz too */
    float eps1, eps2;      /* s */
    float lambda1[3], k1[3], gain_l1[3], mu1;
    float lambda2[3], k2[3], gain_l2[3], mu2;
    float ref_wn;          /* rad/s */
    float mass;            /* kg */
    float motor_tau;       /* s */
    float tilt_max_deg;    /* deg */
    float dhat1_max;       /* m/s^2, 0 = no clamp */
    float dhat2_max;       /* rad/s^2, 0 = no clamp */
} adapter_tunables_t;

/* ---- logged values (log group "hgdo") ----------------------------------------------------- */
#define CYCLE_WINDOW_CALLS 1000u /* cycMean: 1 s of 1 kHz steps */
#define CYCLE_WINDOW_CALL (1ull << 42) /* one call in the window word (log_cycles) */

/* d1*, d2*, s1*, s2* are logged straight from the core's output (stab.out), not copied; so
   are status, flags and spKind, as the low byte(s) of the int32 fields they are narrowed from
   (stab.out.status, stab.out.event_flags, stab.setpoint_kind: the targets are little-endian,
   checked below): every step that writes those fields is logged, so the narrowed copies the
   adapter kept equalled those bytes after every step. */
#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the status, flags and spKind logs read the low bytes of int32 fields: little-endian only"
#endif
typedef struct {
    float thrust, torque[3];
    float cycles_mean;
    uint32_t bad_input_ticks, rejected_params, unsupported_ticks;
    uint32_t cycles_last, cycles_max;
} adapter_logs_t;

/* Parameters from the param task to the stabilizer task: a sequence lock. The writer (the
   param callback, after the param task finished copying the value) makes seq odd, copies,
   makes it even; the reader applies a copy only if seq was even and unchanged across it.
   events counts what the param task did that the stabilizer task must see: it is bumped
   after every publish (seq even again) and after every rejection (param_side.rejected
   counted), so one compare of it per step (adapter_step) stands for both the seq check and
   the check of param_side.rejected (nRejPar). events is kept apart (param_events_t). */
typedef struct {
    volatile uint32_t seq;
    hgdo_params_t params;
    uint8_t out_mode;
} published_params_t;

/* The events counter (param task) and the value the stabilizer task last caught up with,
   side by side near the instance's start: the step's compare of the two reads both with one
   LDRD (its offset within 1 KiB). The two tasks write different words. events is accessed as
   volatile (EVENTS) except by that compare, a plain read in a call of its own: a hint, which
   catch_up_with_param_task confirms with a volatile read before it acts on it. */
typedef struct {
    uint32_t events; /* param task: bumped after every publish and rejection */
    uint32_t seen;   /* stabilizer task: events when the step last caught up with it */
} param_events_t;

#define EVENTS(self) (*(volatile uint32_t *)&(self)->events.events)

/* The param task's side: the last accepted set (base of the next write, and what a rejected
   write restores). Only the param task writes it (and the first init, before any write). */
typedef struct {
    hgdo_params_t params;
    adapter_tunables_t tunables;
    uint32_t rejected;
} param_side_t;

/*
 * Whether the last tick was steady (a position-mode tick the core accepted) and the modes of
 * its setpoint, in one: the words same_modes compares the next setpoint's modes with. The
 * words are read at overlapping offsets (the last one shares its first byte with an earlier
 * one), so words loaded from any setpoint agree on that byte; "not steady" is a set of words
 * that disagree there (STEADY_NONE), which therefore equals no setpoint's. One compare of the
 * modes then stands for the flag and the modes. On the vehicle (seven one-byte enums) the
 * words are at 0 and 3; on a PC (seven 4-byte enums) at 0, 4, .., 24 and 2.
 */
#define MODE_BYTES sizeof(setpoint_mode_t)
#define MODE_WORDS (MODE_BYTES / 4u + 1u)
_Static_assert(MODE_BYTES >= 8u || MODE_BYTES % 4u != 0u, "setpoint_mode_t: an overlapping word");
_Static_assert(MODE_BYTES >= 5u, "setpoint_mode_t: compared as words");

typedef struct {
    uint32_t w[MODE_WORDS];
} steady_modes_t;

/* Not steady: the last word's first byte is 1, where the earlier word it overlaps has 0. */
#define STEADY_NONE {.w = {[MODE_WORDS - 1u] = 1u}}

/* Word i of the modes (steady_modes_t): 4 i, the last one at MODE_BYTES - 4 (it overlaps
   the one before) or, with no bytes left over, at 2 (it overlaps word 0). */
static inline __attribute__((always_inline)) uint32_t mode_word(const setpoint_mode_t *m,
                                                                size_t i)
{
    size_t at = (i + 1u < MODE_WORDS) ? 4u * i : ((MODE_BYTES % 4u != 0u) ? MODE_BYTES - 4u : 2u);
    uint32_t w;
    memcpy(&w, (const unsigned char *)m + at, 4u);
    return w;
}

/* The last tick was steady and its setpoint had these modes (false if it was not steady). */
static inline __attribute__((always_inline)) bool same_modes(const setpoint_mode_t *m,
                                                             const steady_modes_t *steady)
{
    uint32_t diff = 0u;
    for (size_t i = 0u; i < MODE_WORDS; i++) {
        diff |= mode_word(m, i) ^ steady->w[i];
    }
    return diff == 0u;
}

/* Steady, with these modes (on the vehicle two loads and two stores). */
static inline __attribute__((always_inline)) void set_steady(steady_modes_t *steady,
                                                             const setpoint_mode_t *m)
{
    for (size_t i = 0u; i < MODE_WORDS; i++) {
        steady->w[i] = mode_word(m, i);
    }
}

static inline __attribute__((always_inline)) void clear_steady(steady_modes_t *steady)
{
    const steady_modes_t none = STEADY_NONE;
    *steady = none;
}

/* The high-level commander's modes (x, y, z and yaw modeAbs; quat not modeAbs, so the yaw
   is the setpoint's attitude.yaw: yaw_target_from): a steady outer tick with them and no
   body-frame velocity takes the setpoint's position, velocity and acceleration as they are
   (position_axis of modeAbs) and its yaw (step_outer). */
static bool commander_modes(const setpoint_mode_t *md)
{
    return md->x == modeAbs && md->y == modeAbs && md->z == modeAbs && md->yaw == modeAbs &&
           md->quat != modeAbs;
}

/* The fields the adapter itself reads or writes every tick first, the core's controller (which
   it reaches through a pointer) last: a float field within 1 KiB of the instance is one load
   or store from its address (VLDR/VSTR and the compiler's float moves encode no more). */
typedef struct {
    hgdo_measurement_t meas;        /* last accepted input (bad ticks never land here) */
    hgdo_setpoint_t sp_buf[2];      /* *sp and *position_in, by turns (step_outer) */
    hgdo_measurement_t attitude_in; /* a steady inner-only tick's input: scratch (step_attitude);
                                       its position and velocity are never written */
    hgdo_setpoint_t *sp;            /* the last accepted setpoint (one of sp_buf) */
    hgdo_setpoint_t *position_in;   /* the other: a steady outer tick's setpoint, scratch
                                       (step_outer); while steady its fields other than the
                                       targets and yaw are *sp's (step_converted), so an
                                       accepted steady outer tick swaps the two pointers in
                                       place of copying the targets */
    hgdo_output_t out;
    uint8_t out_mode;               /* applied */
    bool params_loaded;
    bool yaw_target_valid;
    float yaw_target_rad;
    uint32_t yaw_target_tick;       /* the tick yaw_target_rad was set */
    steady_modes_t steady;          /* the last tick a position-mode tick the core accepted,
                                       and the modes of its setpoint (steady_modes_t) */
    bool steady_commander;          /* set with steady: those modes are the high-level
                                       commander's (commander_modes) */
    int32_t setpoint_kind;
    uint32_t applied_seq;
    uint32_t rejected_at_init;      /* nRejPar baseline: param_side.rejected at the last step
                                       or init before this init (writes since are counted) */
    uint32_t rejected_at_last_step;
    uint32_t apply_rejected;        /* published sets the core refused (the check passed) */
    hgdo_params_t params;           /* applied */
    hgdo_controller_t ctrl;
} adapter_t;

/* The stabilizer task's every-tick scratch: the step's arguments, kept for its out-of-line
   parts (adapter_step), and the cycle window. First in the instance, the logs and the
   stabilizer task's state after it, so that the every-tick path reaches all of it at offsets
   LDRD/STRD/VLDR/VSTR encode (< 1 KiB). */
typedef struct {
    control_t *control;             /* the arguments of the step in progress */
    const sensorData_t *sensors;
    const state_t *state;
    const setpoint_t *setpoint;
    uint32_t tick;
    uint32_t start;                 /* the cycle counter at its start */
    uint64_t cycle_window;          /* the window: calls (bits 42..) and exact sum (log_cycles) */
} adapter_step_scratch_t;

/* The crazyflie preset's values: the firmware reports a parameter's default from the .data
   image, so these are what cflib reads as defaults (test_adapter_safety checks them against
   hgdo_params_preset). Stored values overwrite them before the first init. */
#ifndef HGDO_OUT_MODE_DEFAULT
#define HGDO_OUT_MODE_DEFAULT HGDO_OUT_FORCE /* a build may default to HGDO_OUT_FORCE_TORQUE */
#endif
#define ADAPTER_TUNABLE_DEFAULTS                                                               \
    {HGDO_PRESET_CRAZYFLIE, HGDO_OBSERVER_HGDO, HGDO_OUT_MODE_DEFAULT, 0u, 0.04f, 0.01f,         \
     {1.5f, 1.5f, 4.0f}, {0.4f, 0.4f, 0.4f}, {1.2f, 1.2f, 4.2f}, 0.5f,                           \
     {3.0f, 3.0f, 4.0f}, {1.6f, 1.6f, 2.0f}, {2.4f, 2.4f, 3.0f}, 1.0f,                           \
     40.0f, CF_MASS, 0.13f, 30.0f, 0.5f * 9.81f, 200.0f}

/* All of one adapter's state (the self-struct pattern of the firmware's controller_lee.c):
   every function below works on the instance it is handed. The firmware's entry points, param
   and log tables are a thin wrapper over one static instance (firmware_adapter, at the end);
   the host build makes as many independent instances as it likes. */
struct hgdo_adapter {
    adapter_step_scratch_t step;    /* stabilizer task, every tick */
    param_events_t events;          /* param task -> stabilizer task: what to catch up with */
    adapter_logs_t logs;
    adapter_t stab;                 /* stabilizer task */
    adapter_tunables_t tunables;    /* the param variables (param task input) */
    adapter_airframe_t airframe;    /* read-only on the vehicle: the firmware's macros */
    param_side_t param_side;        /* param task */
    published_params_t published;   /* param task -> stabilizer task */
};

static const adapter_tunables_t tunable_defaults = ADAPTER_TUNABLE_DEFAULTS;

static void copy3(float dst[3], const float src[3])
{
    dst[0] = src[0];
    dst[1] = src[1];
    dst[2] = src[2];
}

static void tunables_from_params(adapter_tunables_t *t, const hgdo_params_t *p, uint8_t preset,
                                 uint8_t out_mode)
{
    t->preset = preset;
    t->observer = (uint8_t)p->observer;
    t->out_mode = out_mode;
    t->pos_500hz = (p->outer_rate_hz == p->inner_rate_hz) ? 1u : 0u;
    t->eps1 = p->eps1;
    t->eps2 = p->eps2;
    copy3(t->lambda1, p->lambda1);
    copy3(t->k1, p->k1);
    copy3(t->gain_l1, p->gain_l1);
    t->mu1 = p->mu1[0];
    copy3(t->lambda2, p->lambda2);
    copy3(t->k2, p->k2);
    copy3(t->gain_l2, p->gain_l2);
    t->mu2 = p->mu2[0];
    t->ref_wn = p->ref_wn_radps;
    t->mass = p->mass_kg;
    t->motor_tau = p->motor_tau_s;
    t->tilt_max_deg = p->tilt_max_rad / DEG_TO_RAD;
    t->dhat1_max = p->dhat1_limit_mps2;
    t->dhat2_max = p->dhat2_limit_radps2;
}

static void params_from_tunables(hgdo_params_t *p, const adapter_tunables_t *t)
{
    p->observer = t->observer; /* HGDO_OBSERVER_*, validated by the core */
    p->outer_rate_hz = t->pos_500hz ? p->inner_rate_hz : POSITION_RATE;
    p->eps1 = t->eps1;
    p->eps2 = t->eps2;
    copy3(p->lambda1, t->lambda1);
    copy3(p->k1, t->k1);
    copy3(p->gain_l1, t->gain_l1);
    copy3(p->lambda2, t->lambda2);
    copy3(p->k2, t->k2);
    copy3(p->gain_l2, t->gain_l2);
    for (int i = 0; i < 3; i++) {
        p->mu1[i] = t->mu1;
        p->mu2[i] = t->mu2;
    }
    p->ref_wn_radps = t->ref_wn;
    p->mass_kg = t->mass;
    p->motor_tau_s = t->motor_tau;
    p->tilt_max_rad = t->tilt_max_deg * DEG_TO_RAD;
    p->dhat1_limit_mps2 = t->dhat1_max;
    p->dhat2_limit_radps2 = t->dhat2_max;
}

/* Another sample time (pos500): the observer re-anchors at its next sample, keeping its
   estimate, so the one interval of the old length is not read as a disturbance. A change of
   observer kind or eps is carried over by hgdo_set_params itself. */
static void resync_on_rate_change(hgdo_controller_t *c, const hgdo_params_t *old,
                                  const hgdo_params_t *next)
{
    if (old->outer_rate_hz != next->outer_rate_hz || old->tick_rate_hz != next->tick_rate_hz) {
        hgdo_observer_resync(&c->obs1);
    }
    if (old->inner_rate_hz != next->inner_rate_hz || old->tick_rate_hz != next->tick_rate_hz) {
        hgdo_observer_resync(&c->obs2);
    }
}

static void publish(hgdo_adapter_t *self, const hgdo_params_t *p, uint8_t out_mode)
{
    self->published.seq++; /* odd: being written */
    atomic_signal_fence(memory_order_seq_cst);
    self->published.params = *p;
    self->published.out_mode = out_mode;
    atomic_signal_fence(memory_order_seq_cst);
    self->published.seq++; /* even: complete */
    atomic_signal_fence(memory_order_seq_cst);
    EVENTS(self)++;
}

/* Param task: a write is refused, every tunable back to the last accepted set and the
   rejection counted, then the event that makes the stabilizer task look (after the count,
   so that a step that sees the event sees the count). */
static void reject_write(hgdo_adapter_t *self)
{
    self->tunables = self->param_side.tunables;
    self->param_side.rejected++;
    atomic_signal_fence(memory_order_seq_cst);
    EVENTS(self)++;
}

/* Param task, after a write finished: build the full set from the tunables, validate it and
   publish it, or put every tunable back to the last accepted set (cflib then reads what
   flies) and count the rejection (hgdo.nRejPar). The stabilizer task never reads the
   tunables, so it can never see a value the param task is half way through copying. */
static void accept_or_restore(hgdo_adapter_t *self, const hgdo_params_t *next,
                              uint8_t preset_loaded)
{
    const adapter_tunables_t *t = &self->tunables;
    bool ok = t->out_mode <= HGDO_OUT_FORCE_TORQUE && t->pos_500hz <= 1u &&
              hgdo_params_check(next, 0, 0u) == HGDO_OK;
    if (!ok) {
        reject_write(self);
        return;
    }
    self->param_side.params = *next;
    tunables_from_params(&self->param_side.tunables, next, preset_loaded, t->out_mode);
    /* reads back as applied (float32 of the degrees etc.) */
    self->tunables = self->param_side.tunables;
    publish(self, next, t->out_mode);
}

static void on_param_write(hgdo_adapter_t *self)
{
    hgdo_params_t next = self->param_side.params;
    params_from_tunables(&next, &self->tunables);
    accept_or_restore(self, &next, self->param_side.tunables.preset);
}

static void on_preset_write(hgdo_adapter_t *self)
{
    hgdo_params_t next;
    if (preset_on_airframe(&next, &self->airframe, self->tunables.preset) != HGDO_OK) {
        reject_write(self);
        return;
    }
    uint8_t preset = self->tunables.preset;
    uint8_t out_mode = self->tunables.out_mode;
    tunables_from_params(&self->tunables, &next, preset, out_mode);
    accept_or_restore(self, &next, preset);
}

/* nRejPar from its three terms: it is written whenever one of them changes (init, a
   rejected apply, a step that sees a new param-task rejection: one after events.events
   moved), so it always equals
   rejected_at_last_step - rejected_at_init + apply_rejected. */
static void update_rejected_log(hgdo_adapter_t *self)
{
    self->logs.rejected_params = self->stab.rejected_at_last_step - self->stab.rejected_at_init +
                                 self->stab.apply_rejected;
}

/* A write the param task rejected since the last step shows in nRejPar at once (out of line:
   rare). */
static __attribute__((noinline)) void log_new_rejections(hgdo_adapter_t *self, uint32_t rejected)
{
    self->stab.rejected_at_last_step = rejected;
    update_rejected_log(self);
}

/* Apply the set published under seq if it was read whole (out of line: it runs only on the
   first step after a parameter write). */
static __attribute__((noinline)) void apply_params_published_as(hgdo_adapter_t *self,
                                                                uint32_t seq)
{
    atomic_signal_fence(memory_order_seq_cst);
    hgdo_params_t next = self->published.params;
    uint8_t out_mode = self->published.out_mode;
    atomic_signal_fence(memory_order_seq_cst);
    if (self->published.seq != seq) {
        return; /* written meanwhile: the next step reads it again */
    }
    self->stab.applied_seq = seq;
    clear_steady(&self->stab.steady); /* this step converts and writes control_t whole */
    hgdo_params_t old = self->stab.params;
    if (hgdo_set_params(&self->stab.ctrl, &next) == HGDO_OK) {
        resync_on_rate_change(&self->stab.ctrl, &old, &next);
        self->stab.params = next;
        self->stab.out_mode = out_mode;
    } else {
        self->stab.apply_rejected++;
        update_rejected_log(self);
    }
}

/* Stabilizer task: apply a newly published set. */
static inline __attribute__((always_inline)) void apply_published_params(hgdo_adapter_t *self)
{
    uint32_t seq = self->published.seq;
    if (seq != self->stab.applied_seq && (seq & 1u) == 0u) {
        apply_params_published_as(self, seq);
    }
}

/* Stabilizer task, after events.events moved (a step that saw it move, or init): log the
   rejections the param task counted meanwhile (a step only: init counts them itself, from
   the last step's baseline), apply a newly published set, and mark the events seen unless a
   set is still being written or was torn (then the next step looks again). events is read
   first: whatever the param task counted or published before bumping it is then visible. */
static inline __attribute__((always_inline)) void
catch_up_with_param_task(hgdo_adapter_t *self, bool log_rejections)
{
    uint32_t events = EVENTS(self);
    atomic_signal_fence(memory_order_seq_cst);
    uint32_t rejected = self->param_side.rejected;
    if (log_rejections && rejected != self->stab.rejected_at_last_step) {
        log_new_rejections(self, rejected);
    }
    apply_published_params(self);
    if (self->published.seq == self->stab.applied_seq) {
        self->events.seen = events;
    }
}

/* ---- conversions -------------------------------------------------------------------------- */

/* A quaternion is accepted when finite with | |q|^2 - 1 | <= 0.02 (|q| within 1 % of 1): the
   estimators renormalise every update, so anything further off is corrupt, not rounding. */
#define QUATERNION_NORM_SQ_TOLERANCE 0.02f
/* |yaw rate| above this (10 turns/s) is corrupt input: no pilot or planner commands it */
#define YAW_RATE_LIMIT_DEGPS 3600.0f

static bool finite_abs_below(float v, float limit)
{
    return v >= -limit && v <= limit; /* false for NaN */
}

/* |x| <= limit on the IEEE-754 patterns, sign shifted out: for non-negative floats the
   order of the patterns is the order of the values, and NaN and Inf lie above every finite
   limit, so this is exactly finite_abs_below(x, limit), in integer compares (no VCMP/VMRS). */
static inline uint32_t magnitude_bits(float x)
{
    uint32_t bits;
    memcpy(&bits, &x, sizeof bits);
    return bits << 1;
}

/* The norm check alone covers every component: a NaN or Inf component, or one whose square
   overflows, makes n NaN or Inf (the squares are >= 0, so no Inf - Inf), and |n - 1| <= 0.02
   bounds each |component| by sqrt(1.02). Inline: the state's quaternion is checked every
   step, and the call cost 7 instructions. The bound on the bit patterns (magnitude_bits):
   exactly finite_abs_below(n - 1, 0.02), one integer compare for two VCMP/VMRS pairs. */
static inline __attribute__((always_inline)) bool quaternion_valid(const quaternion_t *q)
{
    float n = q->x * q->x + q->y * q->y + q->z * q->z + q->w * q->w;
    return magnitude_bits(n - 1.0f) <= magnitude_bits(QUATERNION_NORM_SQ_TOLERANCE);
}

/* Estimator angles in degrees, accepted within their ranges (atan2: +-180, asin: +-90) plus a
   0.01 deg rounding margin; anything else (NaN, Inf, a corrupt value) is bad input. */
#define ATTITUDE_ROLL_YAW_LIMIT_DEG 180.01f
#define ATTITUDE_PITCH_LIMIT_DEG 90.01f

/* Inline: every step that reads the state checks it, and the call cost 5 instructions. */
static inline __attribute__((always_inline)) bool attitude_valid(const attitude_t *a)
{
    const uint32_t roll_yaw_limit = magnitude_bits(ATTITUDE_ROLL_YAW_LIMIT_DEG);
    return magnitude_bits(a->roll) <= roll_yaw_limit &&
           magnitude_bits(a->pitch) <= magnitude_bits(ATTITUDE_PITCH_LIMIT_DEG) &&
           magnitude_bits(a->yaw) <= roll_yaw_limit;
}

/* ZYX Euler angles from a valid body-to-world quaternion (stored x, y, z, w), normalised. */
static void euler_from_quaternion(const quaternion_t *q, float eta[3])
{
    float inv = 1.0f / sqrtf(q->x * q->x + q->y * q->y + q->z * q->z + q->w * q->w);
    float x = q->x * inv, y = q->y * inv, z = q->z * inv, w = q->w * inv;
    float sin_pitch = 2.0f * (w * y - z * x);
    sin_pitch = (sin_pitch > 1.0f) ? 1.0f : ((sin_pitch < -1.0f) ? -1.0f : sin_pitch);
    eta[0] = atan2f(2.0f * (w * x + y * z), 1.0f - 2.0f * (x * x + y * y));
    eta[1] = asinf(sin_pitch);
    eta[2] = atan2f(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z));
}

/* The attitude part of the measurement (eta, gyro), what an inner-only tick reads; false if
   the quaternion or the estimator's angles are bad (the rest is range-checked by the core). */
static inline __attribute__((always_inline)) bool
attitude_from_firmware(const state_t *state, const sensorData_t *sensors, hgdo_measurement_t *m)
{
    m->gyro_radps[0] = sensors->gyro.x * DEG_TO_RAD;
    m->gyro_radps[1] = sensors->gyro.y * DEG_TO_RAD;
    m->gyro_radps[2] = sensors->gyro.z * DEG_TO_RAD;
    /* The estimator's Euler angles, not our own from the quaternion (two atan2f and an asinf
       saved per tick): every estimator of the firmware (kalman_core.c, sensfusion6.c with
       estimator_complementary.c, estimator_ukf.c) writes state->attitude in the same update
       from the quaternion it stores, ZYX with roll = atan2(2(wx + yz), w^2 - x^2 - y^2 + z^2),
       pitch = asin(2(wy - xz)) and yaw = atan2(2(wz + xy), w^2 + x^2 - y^2 - z^2), in degrees
       with the legacy pitch sign. The quaternion is still checked: a bad one is bad input. */
    if (!quaternion_valid(&state->attitudeQuaternion) || !attitude_valid(&state->attitude)) {
        m->eta_rad[0] = m->eta_rad[1] = m->eta_rad[2] = 0.0f;
        return false;
    }
    m->eta_rad[0] = state->attitude.roll * DEG_TO_RAD;
    m->eta_rad[1] = -state->attitude.pitch * DEG_TO_RAD; /* legacy sign: + is nose up */
    m->eta_rad[2] = state->attitude.yaw * DEG_TO_RAD;
    return true;
}

/* Three floats copied as one struct (the firmware's x, y, z follow each other). */
typedef struct {
    float v[3];
} float3_t;
_Static_assert(offsetof(point_t, z) == offsetof(point_t, x) + 2u * sizeof(float) &&
                   offsetof(velocity_t, z) == offsetof(velocity_t, x) + 2u * sizeof(float),
               "point_t, velocity_t: x, y, z in a row");

/* The whole measurement; false as attitude_from_firmware. */
static inline __attribute__((always_inline)) bool
measurement_from_firmware(const state_t *state, const sensorData_t *sensors, hgdo_measurement_t *m)
{
    /* x, y, z as one struct each (LDM/STM) */
    *(float3_t *)(void *)m->position_m = *(const float3_t *)(const void *)&state->position.x;
    *(float3_t *)(void *)m->velocity_mps = *(const float3_t *)(const void *)&state->velocity.x;
    return attitude_from_firmware(state, sensors, m);
}

/* Candidate yaw target from the setpoint: absolute, integrated rate, the full-state
   quaternion's yaw, or held. Adapter state changes only after the core accepted the tick.
   valid: self->stab.yaw_target_valid (a steady tick passes the constant true it holds then). */
static inline __attribute__((always_inline)) bool
yaw_target_from(const hgdo_adapter_t *self, const setpoint_t *s, const hgdo_measurement_t *m,
                uint32_t tick, bool valid, float *yaw)
{
    float target = valid ? self->stab.yaw_target_rad : m->eta_rad[2];
    if (s->mode.quat == modeAbs) {
        float eta[3];
        euler_from_quaternion(&s->attitudeQuaternion, eta); /* validated by the caller */
        target = eta[2];
    } else if (s->mode.yaw == modeAbs) {
        target = s->attitude.yaw * DEG_TO_RAD;
    } else if (s->mode.yaw == modeVelocity) {
        if (!finite_abs_below(s->attitudeRate.yaw, YAW_RATE_LIMIT_DEGPS)) {
            return false;
        }
        /* over the ticks since the target was set: the setpoint is converted on the ticks
           that read it (every outer tick in steady flight), at most one outer period counts
           (a fault's gap is not made up), so at most 0.63 rad: one wrap keeps [-pi, pi] */
        uint32_t elapsed = valid ? tick - self->stab.yaw_target_tick : 1u;
        uint32_t period = (uint32_t)self->stab.ctrl.derived.ticks_per_outer;
        elapsed = (elapsed < period) ? elapsed : period;
        float dt_s = (float)elapsed / (float)self->stab.params.tick_rate_hz;
        target += s->attitudeRate.yaw * DEG_TO_RAD * dt_s;
        if (target > 3.14159265f) {
            target -= 6.28318531f;
        } else if (target < -3.14159265f) {
            target += 6.28318531f;
        }
    }
    *yaw = target;
    return true;
}

static bool full_state(const setpoint_mode_t *md)
{
    return md->x == modeAbs && md->y == modeAbs && md->z == modeAbs && md->quat == modeAbs &&
           md->roll == modeDisable && md->pitch == modeDisable;
}

static int32_t classify(const setpoint_t *s)
{
    const setpoint_mode_t *md = &s->mode;
    if (md->x == modeDisable && md->y == modeDisable && md->z == modeDisable &&
        md->roll == modeDisable && md->pitch == modeDisable && md->yaw == modeDisable &&
        md->quat == modeDisable) {
        return HGDO_SP_OFF;
    }
    bool attitude_abs = (md->roll == modeAbs && md->pitch == modeAbs) || md->quat == modeAbs;
    bool no_attitude = md->roll == modeDisable && md->pitch == modeDisable &&
                       md->quat == modeDisable;
    if ((md->z != modeDisable && no_attitude) || full_state(md)) {
        return HGDO_SP_POSITION;
    }
    if (md->z == modeDisable && attitude_abs) {
        return (s->thrust < MANUAL_THRUST_OFF) ? HGDO_SP_OFF : HGDO_SP_ATTITUDE;
    }
    return HGDO_SP_UNSUPPORTED;
}

/*
 * Position setpoint per axis: modeAbs tracks position with the velocity/acceleration
 * feed-forward the high-level commander (and a full-state setpoint) sends; modeVelocity (or
 * modeDisable on x/y) tracks velocity only (the position target follows the vehicle, so e = 0).
 */
static inline __attribute__((always_inline)) void
position_axis(stab_mode_t mode, float pos, float vel, float acc, float measured, float *sp_pos,
              float *sp_vel, float *sp_acc)
{
    bool abs = mode == modeAbs;
    *sp_pos = abs ? pos : measured;
    *sp_vel = (abs || mode == modeVelocity) ? vel : 0.0f;
    *sp_acc = abs ? acc : 0.0f;
}

/* The position, velocity and acceleration targets of a position setpoint (every input read
   before the first store: sp may be in the instance, which the compiler cannot tell apart
   from *s or *m). */
static inline __attribute__((always_inline)) void
position_targets(const setpoint_t *s, const hgdo_measurement_t *m, hgdo_setpoint_t *sp)
{
    float vx = s->velocity.x, vy = s->velocity.y;
    if (s->velocity_body) {
        /* body-yaw frame (the client's hover mode) to world */
        float c = cosf(m->eta_rad[2]), sn = sinf(m->eta_rad[2]);
        float bx = vx, by = vy;
        vx = c * bx - sn * by;
        vy = sn * bx + c * by;
    }
    float t[9];
    position_axis(s->mode.x, s->position.x, vx, s->acceleration.x, m->position_m[0], &t[0],
                  &t[3], &t[6]);
    position_axis(s->mode.y, s->position.y, vy, s->acceleration.y, m->position_m[1], &t[1],
                  &t[4], &t[7]);
    position_axis(s->mode.z, s->position.z, s->velocity.z, s->acceleration.z, m->position_m[2],
                  &t[2], &t[5], &t[8]);
    memcpy(sp->position_m, &t[0], sizeof sp->position_m);
    memcpy(sp->velocity_mps, &t[3], sizeof sp->velocity_mps);
    memcpy(sp->acceleration_mps2, &t[6], sizeof sp->acceleration_mps2);
}

/* Writes every field the core reads in position mode (the attitude fields to 0). Inline: it
   runs every step, and the call cost 10 instructions. */
static inline __attribute__((always_inline)) void
position_setpoint(const setpoint_t *s, const hgdo_measurement_t *m, hgdo_setpoint_t *sp)
{
    sp->mode = HGDO_MODE_POSITION;
    position_targets(s, m, sp);
    sp->eta_rad[0] = 0.0f;
    sp->eta_rad[1] = 0.0f;
    sp->eta_rad[2] = 0.0f;
    sp->thrust_n = 0.0f;
}

/* Writes every field the core reads in attitude mode (the position fields to 0). */
static void attitude_setpoint(const hgdo_adapter_t *self, const setpoint_t *s, bool level,
                              float yaw, hgdo_setpoint_t *sp)
{
    sp->mode = HGDO_MODE_ATTITUDE;
    for (int i = 0; i < 3; i++) {
        sp->position_m[i] = 0.0f;
        sp->velocity_mps[i] = 0.0f;
        sp->acceleration_mps2[i] = 0.0f;
    }
    sp->yaw_rad = 0.0f;
    if (level) {
        sp->eta_rad[0] = 0.0f;
        sp->eta_rad[1] = 0.0f;
    } else if (s->mode.quat == modeAbs) {
        euler_from_quaternion(&s->attitudeQuaternion, sp->eta_rad);
    } else {
        sp->eta_rad[0] = s->attitude.roll * DEG_TO_RAD;
        sp->eta_rad[1] = -s->attitude.pitch * DEG_TO_RAD; /* legacy sign: + is nose up */
    }
    sp->eta_rad[2] = yaw;
    /* legacy 0..65535 thrust scale: full scale is all four motors at THRUST_MAX */
    sp->thrust_n =
        s->thrust / LEGACY_THRUST_FULL_SCALE * 4.0f * self->stab.params.motor_thrust_max_n;
}

/* A mode value the core rejects: the adapter's own checks hand bad input to the core's
   hold/cut path this way. */
#define CORE_MODE_BAD_INPUT (-1)

/* Convert the setpoint; returns the kind, and *yaw the candidate yaw target. */
static int32_t setpoint_from_firmware(const hgdo_adapter_t *self, const setpoint_t *s,
                                      const hgdo_measurement_t *m, bool input_ok,
                                      uint32_t tick, hgdo_setpoint_t *sp, float *yaw)
{
    /* Every path writes each field the core reads: an invalid mode is rejected before any
       other field is read (hgdo_inputs_valid), position and attitude write all of theirs, and
       the rare off setpoint is cleared whole. */
    int32_t kind = classify(s);
    *yaw = 0.0f;
    if (kind == HGDO_SP_OFF) {
        memset(sp, 0, sizeof *sp);
        sp->mode = input_ok ? HGDO_MODE_OFF : CORE_MODE_BAD_INPUT;
        return kind;
    }
    if (!input_ok || (s->mode.quat == modeAbs && !quaternion_valid(&s->attitudeQuaternion)) ||
        !yaw_target_from(self, s, m, tick, self->stab.yaw_target_valid, yaw)) {
        memset(sp, 0, sizeof *sp);
        sp->mode = CORE_MODE_BAD_INPUT;
        *yaw = 0.0f;
        return kind;
    }
    if (kind == HGDO_SP_POSITION) {
        position_setpoint(s, m, sp);
        sp->yaw_rad = *yaw;
    } else if (kind == HGDO_SP_ATTITUDE) {
        attitude_setpoint(self, s, false, *yaw, sp);
    } else {
        /* Unsupported combination (e.g. rate mode on roll/pitch, or height hold with manual
           roll/pitch): fly it safely and count it. With a height reference, hold height and
           stop horizontally; without, fly level on the given thrust. */
        if (s->mode.z != modeDisable) {
            setpoint_t hold = *s;
            hold.mode.x = modeVelocity;
            hold.mode.y = modeVelocity;
            hold.velocity.x = 0.0f;
            hold.velocity.y = 0.0f;
            hold.velocity_body = false;
            position_setpoint(&hold, m, sp);
            sp->yaw_rad = *yaw;
        } else {
            attitude_setpoint(self, s, true, *yaw, sp);
        }
    }
    return kind;
}

static inline __attribute__((always_inline)) bool wrench_finite(const hgdo_output_t *o)
{
    /* the applied wrench of a mixer on clamped motor forces: far inside these bounds; compared
       on the bit patterns (magnitude_bits: exact, false for NaN), no VCMP/VMRS pairs */
    const uint32_t limit = magnitude_bits(1.0e3f);
    return magnitude_bits(o->thrust_n) <= limit && magnitude_bits(o->torque_nm[0]) <= limit &&
           magnitude_bits(o->torque_nm[1]) <= limit && magnitude_bits(o->torque_nm[2]) <= limit;
}

/* The applied wrench (thrust_n, then the three torque_nm) to the logs' thrust and torque, in
   one copy (LDM/STM). */
_Static_assert(offsetof(adapter_logs_t, torque) == offsetof(adapter_logs_t, thrust) + sizeof(float),
               "logs: thrust, then torque");
_Static_assert(offsetof(hgdo_output_t, torque_nm) ==
                   offsetof(hgdo_output_t, thrust_n) + sizeof(float),
               "hgdo_output_t: thrust_n, then torque_nm");

static inline __attribute__((always_inline)) void log_applied_wrench(adapter_logs_t *logs,
                                                                     const hgdo_output_t *o)
{
    memcpy((char *)logs + offsetof(adapter_logs_t, thrust),
           (const char *)o + offsetof(hgdo_output_t, thrust_n), 4u * sizeof(float));
}

/* Four motor forces, copied as one struct (LDM/STM; a memcpy into control_t became a loop). */
typedef struct {
    float f[4];
} motor4_t;

/* control_t and the logged wrench in force/torque mode: what was sent (out of line and cold,
   so that the default force mode is the fall-through of every step). */
static __attribute__((noinline, cold)) void write_control_torque(hgdo_adapter_t *self,
                                                                 control_t *control)
{
    const hgdo_output_t *o = &self->stab.out;
    {
        /* the wrench our mixer applied: the firmware's identical X allocation then gives the
           same motor forces. It follows the core's schedule: held while the core holds, zero
           once it cuts (and never a non-finite value). */
        bool cut = (o->event_flags & HGDO_FLAG_CUT) != 0u || !wrench_finite(o);
        float thrust = cut ? 0.0f : o->thrust_n;
        float torque[3] = {cut ? 0.0f : o->torque_nm[0], cut ? 0.0f : o->torque_nm[1],
                           cut ? 0.0f : o->torque_nm[2]};
        control->controlMode = controlModeForceTorque;
        control->thrustSi = thrust;
        control->torqueX = torque[0];
        control->torqueY = torque[1];
        control->torqueZ = torque[2];
        self->logs.thrust = thrust;
        copy3(self->logs.torque, torque);
    }
}

/* control_t from the output, and the logged wrench: in force/torque mode what was sent, in
   force mode the one the mixer applied. */
static inline __attribute__((always_inline)) void write_control(hgdo_adapter_t *self,
                                                                control_t *control)
{
    const hgdo_output_t *o = &self->stab.out;
    if (self->stab.out_mode != HGDO_OUT_FORCE_TORQUE) {
        control->controlMode = controlModeForce;
        *(motor4_t *)(void *)control->normalizedForces = *(const motor4_t *)(const void *)o->motor;
        log_applied_wrench(&self->logs, o);
    } else {
        write_control_torque(self, control);
    }
}

/* The other logs of a step that read its inputs; status: stab.out.status (passed in: the
   caller has it in a register, and the stores to control_t, which the compiler cannot tell
   apart from the instance, would make it reload it). */
static inline __attribute__((always_inline)) void update_logs(hgdo_adapter_t *self,
                                                              int32_t status)
{
    if (status != HGDO_OK) {
        self->logs.bad_input_ticks++;
    }
    /* a rejected param write: caught up with at the step's start (events.events) */
}

/* The cycle logs, on every step. */
static inline __attribute__((always_inline)) void log_cycles(hgdo_adapter_t *self,
                                                             uint32_t cycles)
{
    self->logs.cycles_last = cycles;
    if (cycles > self->logs.cycles_max) {
        self->logs.cycles_max = cycles;
    }
    /* mean over each complete window of 1000 calls, from an exact integer sum saturated at
       2^32 - 1 (1000 calls of 1 ms at 168 MHz are 1.7e8 cycles, far below). One 64-bit word
       holds the window: the exact sum in bits 0..41 (1000 terms below 2^32 each stay below
       2^42) and the calls from bit 42 on, so one 64-bit addition counts the call and adds
       its cycles; a sum of non-negative terms saturated at each addition (as the stored
       uint32 sum was) is the exact sum saturated once, at the end. */
    adapter_step_scratch_t *k = &self->step;
    uint64_t window = k->cycle_window + CYCLE_WINDOW_CALL + cycles;
    if ((uint32_t)(window >> 32) < (uint32_t)((CYCLE_WINDOW_CALLS * CYCLE_WINDOW_CALL) >> 32)) {
        k->cycle_window = window; /* below 1000 calls: the sum's bits reach bit 41 at most */
        return;
    }
    uint64_t sum = window & (CYCLE_WINDOW_CALL - 1u);
    uint32_t saturated = (sum > 0xFFFFFFFFu) ? 0xFFFFFFFFu : (uint32_t)sum;
    self->logs.cycles_mean = (float)saturated / (float)CYCLE_WINDOW_CALLS;
    k->cycle_window = 0u;
}

/* First init after boot. The tunables hold the crazyflie preset (their static initialiser)
   with any stored values over them (paramInit runs before the first init). A stored preset
   other than crazyflie supplies every tunable that still holds its crazyflie value; the set
   is then validated as a whole, and the preset alone is used if it fails. */
static void load_initial_params(hgdo_adapter_t *self)
{
    adapter_tunables_t *t = &self->tunables;
    int32_t preset = t->preset;
    uint8_t out_mode = (t->out_mode <= HGDO_OUT_FORCE_TORQUE) ? t->out_mode : HGDO_OUT_FORCE;
    hgdo_params_t base;
    uint32_t rejected = 0u;
    if (preset_on_airframe(&base, &self->airframe, preset) != HGDO_OK) {
        preset = HGDO_PRESET_CRAZYFLIE;
        preset_on_airframe(&base, &self->airframe, preset);
        rejected++;
    }
    hgdo_params_t next = base;
    if (preset != HGDO_PRESET_CRAZYFLIE) {
        hgdo_params_t cf;
        adapter_tunables_t cf_t, preset_t;
        preset_on_airframe(&cf, &self->airframe, HGDO_PRESET_CRAZYFLIE);
        tunables_from_params(&cf_t, &cf, HGDO_PRESET_CRAZYFLIE, out_mode);
        tunables_from_params(&preset_t, &base, (uint8_t)preset, out_mode);
        /* field by field: the three uint8 flags after preset singly, then the floats */
        _Static_assert(offsetof(adapter_tunables_t, eps1) == 4u, "tunables: 4 bytes, floats");
        const uint8_t *cf_bytes = (const uint8_t *)&cf_t;
        const uint8_t *pr_bytes = (const uint8_t *)&preset_t;
        uint8_t *t_bytes = (uint8_t *)t;
        for (size_t i = 1; i < sizeof *t; i += (i < 4u) ? 1u : sizeof(float)) {
            size_t n = (i < 4u) ? 1u : sizeof(float);
            if (memcmp(t_bytes + i, cf_bytes + i, n) == 0) {
                memcpy(t_bytes + i, pr_bytes + i, n);
            }
        }
    }
    params_from_tunables(&next, t);
    if (t->pos_500hz > 1u || hgdo_params_check(&next, 0, 0u) != HGDO_OK) {
        next = base;
        rejected++;
    }
    tunables_from_params(&self->param_side.tunables, &next, (uint8_t)preset, out_mode);
    self->param_side.params = next;
    self->param_side.rejected += rejected;
    *t = self->param_side.tunables; /* reads back as applied */
    self->stab.params = next;
    self->stab.out_mode = out_mode;
    publish(self, &next, out_mode);
    self->stab.applied_seq = self->published.seq;
    self->events.seen = EVENTS(self);
}

/* Both setpoint buffers cleared, *sp the first. The scratch needs nothing more: no tick is
   steady before step_converted has copied an accepted position setpoint into it. */
static void reset_setpoints(adapter_t *st)
{
    memset(st->sp_buf, 0, sizeof st->sp_buf);
    st->sp = &st->sp_buf[0];
    st->position_in = &st->sp_buf[1];
}

/* ---- the out-of-tree controller entry points ---------------------------------------------- */

void hgdo_adapter_init(hgdo_adapter_t *self)
{
    /* runs on every controller switch: all state and counters restart, tuned values stay */
    memset(&self->logs, 0, sizeof self->logs);
    if (!self->stab.params_loaded) {
        load_initial_params(self);
        self->stab.params_loaded = true;
    } else {
        catch_up_with_param_task(self, false); /* writes made while another controller was
                                                   active */
    }
    hgdo_init(&self->stab.ctrl, &self->stab.params);
    memset(&self->stab.out, 0, sizeof self->stab.out);
    memset(&self->stab.meas, 0, sizeof self->stab.meas);
    reset_setpoints(&self->stab);
    memset(&self->stab.attitude_in, 0, sizeof self->stab.attitude_in);
    self->stab.yaw_target_valid = false;
    self->stab.yaw_target_rad = 0.0f;
    self->stab.yaw_target_tick = 0u;
    clear_steady(&self->stab.steady);
    self->stab.steady_commander = false;
    self->stab.setpoint_kind = HGDO_SP_OFF;
    self->stab.rejected_at_init = self->stab.rejected_at_last_step;
    self->stab.rejected_at_last_step = self->param_side.rejected;
    self->stab.apply_rejected = 0u;
    update_rejected_log(self);
    self->step.cycle_window = 0u;
    cycle_counter_enable();
}

bool hgdo_adapter_test(const hgdo_adapter_t *self)
{
    return hgdo_params_check(&self->stab.params, 0, 0u) == HGDO_OK;
}

/* The attitude measurement (what an inner-only tick reads) into the kept input: eta_rad and
   gyro_radps in one copy (LDM/STM). */
_Static_assert(offsetof(hgdo_measurement_t, gyro_radps) ==
                   offsetof(hgdo_measurement_t, eta_rad) + 3u * sizeof(float),
               "hgdo_measurement_t: eta_rad, then gyro_radps");

static inline __attribute__((always_inline)) void keep_attitude(adapter_t *st,
                                                                const hgdo_measurement_t *m)
{
    memcpy(st->meas.eta_rad, m->eta_rad, 6u * sizeof(float));
}

/* Convert everything and step: every tick but the steady position-mode ones. The adapter
   keeps exactly what the core read of an accepted tick (hgdo_step_reads before the step,
   unless the caller knows it reads everything): a new position-mode setpoint that arrives off
   the outer grid is read (and kept) on the next outer tick, and the ticks until then convert
   again. Out of line: its frame is its own, and the ticks that do not convert need none. */
static __attribute__((noinline)) void step_converted(hgdo_adapter_t *self,
                                                     const setpoint_t *setpoint,
                                                     const sensorData_t *sensors,
                                                     const state_t *state, uint32_t tick,
                                                     bool reads_all)
{
    adapter_t *st = &self->stab;
    hgdo_measurement_t meas;
    hgdo_setpoint_t sp;
    float yaw;
    bool state_ok = measurement_from_firmware(state, sensors, &meas);
    int32_t kind = setpoint_from_firmware(self, setpoint, &meas, state_ok, tick, &sp, &yaw);
    st->setpoint_kind = kind;
    uint32_t reads = reads_all ? HGDO_READS_ALL : hgdo_step_reads(&st->ctrl, sp.mode, tick);
    hgdo_step(&st->ctrl, &meas, &sp, tick, &st->out);
    clear_steady(&st->steady);
    if (st->out.status != HGDO_OK) {
        return;
    }
    self->logs.unsupported_ticks += (kind == HGDO_SP_UNSUPPORTED) ? 1u : 0u;
    if (reads == HGDO_READS_ATTITUDE) {
        keep_attitude(st, &meas);
    }
    if (reads != HGDO_READS_ALL) {
        return;
    }
    st->meas = meas;
    *st->sp = sp;
    if (kind == HGDO_SP_OFF) {
        st->yaw_target_valid = false;
    } else {
        st->yaw_target_rad = yaw;
        st->yaw_target_tick = tick;
        st->yaw_target_valid = true;
    }
    if (kind == HGDO_SP_POSITION) {
        *st->position_in = sp; /* steady: the scratch's other fields are *sp's */
        set_steady(&st->steady, &setpoint->mode);
        st->steady_commander = commander_modes(&setpoint->mode);
    }
}

/* finish_output of an accepted steady tick in force mode: of control_t the motors only.
   controlMode is already controlModeForce: a steady tick follows the accepted tick that set
   stab.steady, which wrote control_t whole (write_control), and every steady tick since wrote
   it too or held it; out_mode changes only in a parameter apply, which clears stab.steady;
   control_t persists between calls (as the skipped tick's hold relies on). */
static inline __attribute__((always_inline)) void finish_steady_force_output(hgdo_adapter_t *self)
{
    const hgdo_output_t *o = &self->stab.out;
    control_t *control = self->step.control;
    *(motor4_t *)(void *)control->normalizedForces = *(const motor4_t *)(const void *)o->motor;
    log_applied_wrench(&self->logs, o);
    log_cycles(self, cycle_counter() - self->step.start);
}

_Static_assert(HGDO_OK == 0 && HGDO_OUT_FORCE == 0, "step_attitude: one test");

static inline __attribute__((always_inline)) void finish_output(hgdo_adapter_t *self);

/* An inner-only tick of steady flight: convert and keep only the attitude (the setpoint is
   the accepted one), step, write the output and the logs. False, with nothing done, if the
   state's attitude is bad: the caller then converts everything, which hands the bad input to
   the core's fault path. */
static inline __attribute__((always_inline)) bool step_attitude(hgdo_adapter_t *self,
                                                    const sensorData_t *sensors,
                                                    const state_t *state)
{
    adapter_t *st = &self->stab;
    /* The core reads eta_rad and gyro_radps only on this tick (hgdo_step_reads: a steady
       position-mode tick with only the inner loop due), so only they are converted; the
       scratch's position and velocity are never read (and never written: zero). */
    hgdo_measurement_t *meas = &st->attitude_in;
    if (!attitude_from_firmware(state, sensors, meas)) {
        return false;
    }
    /* a steady inner-only tick (the caller's hgdo_reads_of_steady): hgdo_step's path for it,
       without the schedule worked out again */
    hgdo_step_steady_inner(&st->ctrl, meas, &st->out);
    int32_t status = st->out.status;
    /* accepted, in force mode (HGDO_OK and HGDO_OUT_FORCE are 0): one test for both */
    if (__builtin_expect(((uint32_t)status | st->out_mode) == 0u, 1)) {
        keep_attitude(st, meas);
        finish_steady_force_output(self);
        return true;
    }
    if (status == HGDO_OK) {
        keep_attitude(st, meas);
    } else {
        clear_steady(&st->steady);
        update_logs(self, status); /* here, not after the output: one test of the status */
    }
    finish_output(self);
    return true;
}

/* Output and logs of a step that read its inputs: inline in the steady inner and outer
   paths (no second frame), out of line (finish_step, tail-called) for the others. */
static inline __attribute__((always_inline)) void finish_output(hgdo_adapter_t *self)
{
    control_t *control = self->step.control;
    write_control(self, control);
    log_cycles(self, cycle_counter() - self->step.start);
}

/* The steady paths count a rejected tick (update_logs) where they test its status, then
   finish_output; the others tail-call finish_step. */
static __attribute__((noinline)) void finish_step(hgdo_adapter_t *self)
{
    update_logs(self, self->stab.out.status);
    finish_output(self);
}

/*
 * The step's out-of-line parts, on the arguments in self->step (step_dispatch, below, picks
 * one and tail-calls it, so that the skipped tick's path needs no frame): step_inner for a
 * steady inner-only tick, step_outer for a steady tick that reads everything, step_any for
 * any other.
 */
static __attribute__((noinline)) void step_inner(hgdo_adapter_t *self)
{
    const adapter_step_scratch_t *k = &self->step;
    if (!step_attitude(self, k->sensors, k->state)) {
        step_converted(self, k->setpoint, k->sensors, k->state, k->tick, false);
        finish_step(self);
    }
}

_Static_assert(offsetof(acc_t, z) == offsetof(acc_t, x) + 2u * sizeof(float),
               "acc_t: x, y, z in a row");

/* A steady outer tick's targets and yaw (into *stab.position_in) for any modes but the
   commander's; false, with nothing written, if the setpoint is bad (step_outer). Out of line
   and cold, so that the commander's path is step_outer's fall-through. */
static __attribute__((noinline, cold)) bool outer_targets(hgdo_adapter_t *self,
                                                          const setpoint_t *s,
                                                          const hgdo_measurement_t *meas,
                                                          uint32_t tick)
{
    float yaw;
    if ((s->mode.quat == modeAbs && !quaternion_valid(&s->attitudeQuaternion)) ||
        !yaw_target_from(self, s, meas, tick, true, &yaw)) {
        return false;
    }
    position_targets(s, meas, self->stab.position_in);
    self->stab.position_in->yaw_rad = yaw;
    return true;
}

/* A steady outer tick: the setpoint's modes are those of the last tick, which the core
   accepted in position mode (step_dispatch), so classify() gives HGDO_SP_POSITION again (it
   reads only the modes on its way to that kind), setpoint_kind already holds it, the yaw
   target is valid (set by that tick), stab.steady already holds these modes and the tick
   reads everything (hgdo_reads_of). Input the adapter rejects takes step_converted's path,
   which converts all again and hands it to the core's fault path, as before. */
static __attribute__((noinline)) void step_outer(hgdo_adapter_t *self)
{
    const adapter_step_scratch_t *k = &self->step;
    adapter_t *st = &self->stab;
    const setpoint_t *s = k->setpoint;
    uint32_t tick = k->tick;
    hgdo_measurement_t meas;
    hgdo_setpoint_t *sp = st->position_in; /* its other fields: *st->sp's */
    bool ok = measurement_from_firmware(k->state, k->sensors, &meas);
    if (__builtin_expect(ok && st->steady_commander && !s->velocity_body, 1)) {
        /* position_targets and yaw_target_from for the commander's modes (commander_modes) */
        *(float3_t *)(void *)sp->position_m = *(const float3_t *)(const void *)&s->position.x;
        *(float3_t *)(void *)sp->velocity_mps = *(const float3_t *)(const void *)&s->velocity.x;
        *(float3_t *)(void *)sp->acceleration_mps2 =
            *(const float3_t *)(const void *)&s->acceleration.x;
        sp->yaw_rad = s->attitude.yaw * DEG_TO_RAD;
    } else if (!ok || !outer_targets(self, s, &meas, tick)) {
        step_converted(self, s, k->sensors, k->state, tick, true);
        finish_step(self);
        return;
    }
    hgdo_step(&st->ctrl, &meas, sp, tick, &st->out);
    int32_t status = st->out.status;
    if (__builtin_expect(status != HGDO_OK, 0)) {
        clear_steady(&st->steady);
        update_logs(self, status);
        finish_output(self);
        return;
    }
    st->meas = meas;
    /* *sp is now the last accepted setpoint: its other fields are those of the one before
       (steady), so the pointers swap (no copy) */
    st->position_in = st->sp;
    st->sp = sp;
    st->yaw_target_rad = sp->yaw_rad;
    st->yaw_target_tick = tick;
    if (__builtin_expect(st->out_mode == HGDO_OUT_FORCE, 1)) {
        finish_steady_force_output(self);
        return;
    }
    finish_output(self);
}

/* Any tick that is not a steady one: convert what the core reads (hgdo_step_reads), step,
   write control_t and the logs. */
static __attribute__((noinline)) void step_any(hgdo_adapter_t *self)
{
    const adapter_step_scratch_t *k = &self->step;
    step_converted(self, k->setpoint, k->sensors, k->state, k->tick, false);
    finish_step(self);
}

/* A steady skipped tick: the hold, which writes the flags only (see step_dispatch, and the
   flags log), and the cycle logs of a step that started at start. */
static inline __attribute__((always_inline)) void hold_steady_skipped_tick(hgdo_adapter_t *self,
                                                                           uint32_t start)
{
    self->stab.out.event_flags = 0u;
    log_cycles(self, cycle_counter() - start);
}

/* A steady tick that runs a loop, by what it reads (tail calls). */
static inline __attribute__((always_inline)) void step_steady_loop_tick(hgdo_adapter_t *self,
                                                                        uint32_t reads)
{
    if (reads == HGDO_READS_ATTITUDE) {
        step_inner(self);
        return;
    }
    if (reads == HGDO_READS_ALL) {
        step_outer(self);
        return;
    }
    step_any(self);
}

/*
 * The step after the parameter check, on the arguments in self->step. A steady position-mode
 * tick (the last one accepted, the same setpoint modes) reads less (hgdo_step_reads): the
 * setpoint on outer ticks only (meanwhile the accepted one stands), the state on inner ticks
 * only; a tick that reads neither (a steady skipped tick, every other tick at the default
 * rates) is done here. Its hold writes only the flags of what hgdo_hold_unread_tick writes,
 * because st->out holds the rest already: a steady tick follows a tick the core accepted in
 * position mode (stab.steady is set only then; init, a parameter apply and every rejected
 * tick clear it), so st->out.status is HGDO_OK, and st->out.motor equals ctrl.last_motor bit
 * for bit (hgdo_step ends every accepted position-mode tick with the two equal: an inner tick
 * commits last_motor from the bits of out->motor, any other tick copies last_motor into
 * out->motor, as the hold itself does; and nothing writes either between steps). control_t
 * still holds that output: the stabilizer's control_t persists between calls (the stock PID
 * controller writes it at 500 Hz only).
 */
static inline __attribute__((always_inline)) void step_dispatch(hgdo_adapter_t *self)
{
    adapter_step_scratch_t *k = &self->step;
    adapter_t *st = &self->stab;
    if (same_modes(&k->setpoint->mode, &st->steady)) { /* also: the last tick was steady */
        uint32_t reads = hgdo_reads_of(&st->ctrl, HGDO_MODE_POSITION, k->tick);
        if (reads == HGDO_READS_MODE) {
            hold_steady_skipped_tick(self, self->step.start);
            return;
        }
        step_steady_loop_tick(self, reads);
        return;
    }
    step_any(self);
}

/* A step after the param task published a set (or is writing one) or rejected a write:
   log the rejections, apply the set if it was read whole (a rejected or torn set leaves the
   controller as it was), then the step. */
static __attribute__((noinline)) void step_after_publish(hgdo_adapter_t *self)
{
    catch_up_with_param_task(self, true);
    step_dispatch(self);
}

/* The step's arguments and start to self->step, for its out-of-line parts (not on the
   steady skipped tick, which needs none of them). */
static inline __attribute__((always_inline)) void
keep_args(adapter_step_scratch_t *k, control_t *control, const setpoint_t *setpoint,
          const sensorData_t *sensors, const state_t *state, uint32_t tick, uint32_t start)
{
    k->tick = tick;
    k->start = start; /* next to tick: one STRD */
    k->control = control;
    k->sensors = sensors;
    k->state = state;
    k->setpoint = setpoint;
}

/* Every tick: step_dispatch's choice made on the arguments themselves, so that the steady
   skipped tick (done here) stores none of them; every other path stores them to self->step
   first (keep_args) and tail-calls its out-of-line part, which takes them from there. */
static inline __attribute__((always_inline)) void
adapter_step(hgdo_adapter_t *self, control_t *control, const setpoint_t *setpoint,
             const sensorData_t *sensors, const state_t *state,
             const stabilizerStep_t stabilizerStep)
{
    uint32_t start = cycle_counter();
    adapter_step_scratch_t *k = &self->step;
    adapter_t *st = &self->stab;
    uint64_t events_seen; /* events.events, then events.seen: one LDRD */
    memcpy(&events_seen, (const char *)&self->events, sizeof events_seen);
    if ((uint32_t)events_seen != (uint32_t)(events_seen >> 32)) {
        keep_args(k, control, setpoint, sensors, state, stabilizerStep, start);
        step_after_publish(self);
        return;
    }
    /* On a steady tick hgdo_reads_of(c, HGDO_MODE_POSITION, tick) is hgdo_reads_of_steady: the
       last tick was a position-mode tick the core accepted, so no fault is pending and an
       attitude command is held (hgdo_step_reads: "the last tick was valid", "a position-mode tick
       ran since init/reset/cut/off"; in hgdo_step an accepted tick ends with fault_ticks = 0, and
       a position-mode one has run the outer loop once since init or a restart, which set
       have_outer_cmd; the steady ticks between change neither, and every path that could (a
       rejected tick, a parameter apply, init) clears stab.steady), and what remains of it is the
       schedule on tick. */
    if (same_modes(&setpoint->mode, &st->steady)) { /* also: the last tick was steady */
        uint32_t reads = hgdo_reads_of_steady(&st->ctrl, stabilizerStep);
        if (reads != HGDO_READS_MODE) { /* the loop ticks fall through: no taken branch */
            keep_args(k, control, setpoint, sensors, state, stabilizerStep, start);
            step_steady_loop_tick(self, reads);
            return;
        }
        hold_steady_skipped_tick(self, start); /* start is not stored on this path */
        return;
    }
    keep_args(k, control, setpoint, sensors, state, stabilizerStep, start);
    step_any(self);
}

#if !defined(__ARM_ARCH_7EM__)
/* Host builds only (the instances of the Python harness): on the Cortex-M4 the step has one
   caller, controllerOutOfTree, which then inlines it on the static instance (10 instructions
   per tick fewer than through an extern step taking the instance). */
void hgdo_adapter_step(hgdo_adapter_t *self, control_t *control, const setpoint_t *setpoint,
                       const sensorData_t *sensors, const state_t *state,
                       const stabilizerStep_t stabilizerStep)
{
    adapter_step(self, control, setpoint, sensors, state, stabilizerStep);
}
#endif

const hgdo_measurement_t *hgdo_adapter_measurement_of(const hgdo_adapter_t *self)
{
    return &self->stab.meas;
}

const hgdo_setpoint_t *hgdo_adapter_setpoint_of(const hgdo_adapter_t *self)
{
    return self->stab.sp;
}

const hgdo_output_t *hgdo_adapter_output_of(const hgdo_adapter_t *self)
{
    return &self->stab.out;
}

const hgdo_params_t *hgdo_adapter_params_of(const hgdo_adapter_t *self)
{
    return &self->stab.params;
}

int32_t hgdo_adapter_setpoint_kind_of(const hgdo_adapter_t *self)
{
    return self->stab.setpoint_kind;
}

/* ---- state audit (tests and the fuzz harness) --------------------------------------------- */
static uint32_t count_nonfinite(const float *v, size_t n)
{
    uint32_t bad = 0u;
    for (size_t i = 0; i < n; i++) {
        bad += finite_abs_below(v[i], 3.4e38f) ? 0u : 1u;
    }
    return bad;
}

#define NONFINITE_FIELD(x) count_nonfinite((const float *)&(x), sizeof(x) / sizeof(float))

static uint32_t nonfinite_params(const hgdo_params_t *p)
{
    /* the float fields run from mass_kg up to observer */
    return count_nonfinite(&p->mass_kg,
                           (offsetof(hgdo_params_t, observer) - offsetof(hgdo_params_t, mass_kg)) /
                               sizeof(float));
}

uint32_t hgdo_adapter_nonfinite_count_of(const hgdo_adapter_t *self)
{
    const hgdo_controller_t *c = &self->stab.ctrl;
    uint32_t bad = nonfinite_params(&c->params) + nonfinite_params(&self->stab.params) +
                   nonfinite_params(&self->published.params) +
                   nonfinite_params(&self->param_side.params);
    bad += hgdo_state_finite(c) ? 0u : 1u; /* the core's own audit of its state */
    const hgdo_setpoint_t *sp = self->stab.sp;
    bad += NONFINITE_FIELD(self->stab.meas) + NONFINITE_FIELD(sp->position_m) +
           NONFINITE_FIELD(sp->velocity_mps) + NONFINITE_FIELD(sp->acceleration_mps2) +
           NONFINITE_FIELD(sp->yaw_rad) + NONFINITE_FIELD(sp->eta_rad) +
           NONFINITE_FIELD(sp->thrust_n) + NONFINITE_FIELD(self->stab.yaw_target_rad);
    bad += count_nonfinite(self->stab.out.motor,
                           offsetof(hgdo_output_t, status) / sizeof(float));
    /* the accepted tunables; the param variables themselves are the param task's input and
       hold whatever a write in progress put there until its callback checks it */
    bad += count_nonfinite(&self->param_side.tunables.eps1,
                           (sizeof(adapter_tunables_t) - offsetof(adapter_tunables_t, eps1)) /
                               sizeof(float));
    bad += count_nonfinite(&self->logs.thrust,
                           offsetof(adapter_logs_t, bad_input_ticks) / sizeof(float));
    return bad;
}

uint32_t hgdo_adapter_size(void)
{
    return (uint32_t)sizeof(hgdo_adapter_t);
}

void hgdo_adapter_defaults(hgdo_adapter_t *self)
{
    memset(self, 0, sizeof *self);
    clear_steady(&self->stab.steady);
    reset_setpoints(&self->stab);
    self->tunables = tunable_defaults;
    self->airframe = airframe_defaults;
}

#ifndef CRAZYFLIE_FW
int32_t hgdo_adapter_set_airframe(hgdo_adapter_t *self, float arm_length_m, float thrust_max_n,
                                  float thrust_min_n, float thrust_to_torque_m, float mass_kg)
{
    const adapter_airframe_t airframe = {arm_length_m, thrust_max_n, thrust_min_n,
                                         thrust_to_torque_m, mass_kg};
    /* before the first init the tunables are what load_initial_params will read */
    bool loaded = self->stab.params_loaded;
    const adapter_tunables_t *current = loaded ? &self->param_side.tunables : &self->tunables;
    uint8_t preset = current->preset;
    uint8_t out_mode = current->out_mode;
    hgdo_params_t next;
    if (preset_on_airframe(&next, &airframe, preset) != HGDO_OK ||
        hgdo_params_check(&next, 0, 0u) != HGDO_OK) {
        return HGDO_ERR_PARAM; /* nothing changed */
    }
    self->airframe = airframe;
    tunables_from_params(&self->tunables, &next, preset, out_mode);
    if (loaded) {
        accept_or_restore(self, &next, preset); /* applied at the start of the next step */
    }
    return HGDO_OK;
}
#endif

void hgdo_adapter_param_written(hgdo_adapter_t *self, bool preset_written)
{
    if (preset_written) {
        on_preset_write(self);
    } else {
        on_param_write(self);
    }
}

/* ---- the firmware's view: one static instance ---------------------------------------------- */
/* Initialised in .data: the firmware reports a parameter's default from the .data image. */
static hgdo_adapter_t firmware_adapter = {.stab = {.steady = STEADY_NONE,
                                                   .sp = &firmware_adapter.stab.sp_buf[0],
                                                   .position_in = &firmware_adapter.stab.sp_buf[1]},
                                          .tunables = ADAPTER_TUNABLE_DEFAULTS,
                                          .airframe = ADAPTER_AIRFRAME_DEFAULTS};

hgdo_adapter_t *hgdo_adapter_instance(void)
{
    return &firmware_adapter;
}

void controllerOutOfTreeInit(void)
{
    hgdo_adapter_init(&firmware_adapter);
}

bool controllerOutOfTreeTest(void)
{
    return hgdo_adapter_test(&firmware_adapter);
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep)
{
    adapter_step(&firmware_adapter, control, setpoint, sensors, state, stabilizerStep);
}

const hgdo_measurement_t *hgdo_adapter_measurement(void)
{
    return hgdo_adapter_measurement_of(&firmware_adapter);
}

const hgdo_setpoint_t *hgdo_adapter_setpoint(void)
{
    return hgdo_adapter_setpoint_of(&firmware_adapter);
}

const hgdo_output_t *hgdo_adapter_output(void)
{
    return hgdo_adapter_output_of(&firmware_adapter);
}

const hgdo_params_t *hgdo_adapter_params(void)
{
    return hgdo_adapter_params_of(&firmware_adapter);
}

int32_t hgdo_adapter_setpoint_kind(void)
{
    return hgdo_adapter_setpoint_kind_of(&firmware_adapter);
}

uint32_t hgdo_adapter_nonfinite_count(void)
{
    return hgdo_adapter_nonfinite_count_of(&firmware_adapter);
}

static void firmware_param_written(void)
{
    on_param_write(&firmware_adapter);
}

static void firmware_preset_written(void)
{
    on_preset_write(&firmware_adapter);
}

/* ---- params and logs: every group.name is at most 25 characters ---------------------------- */
#define HGDO_PARAM(type, name, address) \
    PARAM_ADD_WITH_CALLBACK((type) | PARAM_PERSISTENT, name, address, &firmware_param_written)

PARAM_GROUP_START(hgdo)
PARAM_ADD_WITH_CALLBACK(PARAM_UINT8 | PARAM_PERSISTENT, preset, &firmware_adapter.tunables.preset, &firmware_preset_written)
HGDO_PARAM(PARAM_UINT8, observer, &firmware_adapter.tunables.observer)
HGDO_PARAM(PARAM_UINT8, outMode, &firmware_adapter.tunables.out_mode)
HGDO_PARAM(PARAM_UINT8, pos500, &firmware_adapter.tunables.pos_500hz)
HGDO_PARAM(PARAM_FLOAT, eps1, &firmware_adapter.tunables.eps1)
HGDO_PARAM(PARAM_FLOAT, eps2, &firmware_adapter.tunables.eps2)
HGDO_PARAM(PARAM_FLOAT, lam1x, &firmware_adapter.tunables.lambda1[0])
HGDO_PARAM(PARAM_FLOAT, lam1y, &firmware_adapter.tunables.lambda1[1])
HGDO_PARAM(PARAM_FLOAT, lam1z, &firmware_adapter.tunables.lambda1[2])
HGDO_PARAM(PARAM_FLOAT, k1x, &firmware_adapter.tunables.k1[0])
HGDO_PARAM(PARAM_FLOAT, k1y, &firmware_adapter.tunables.k1[1])
HGDO_PARAM(PARAM_FLOAT, k1z, &firmware_adapter.tunables.k1[2])
HGDO_PARAM(PARAM_FLOAT, L1x, &firmware_adapter.tunables.gain_l1[0])
HGDO_PARAM(PARAM_FLOAT, L1y, &firmware_adapter.tunables.gain_l1[1])
HGDO_PARAM(PARAM_FLOAT, L1z, &firmware_adapter.tunables.gain_l1[2])
HGDO_PARAM(PARAM_FLOAT, mu1, &firmware_adapter.tunables.mu1)
HGDO_PARAM(PARAM_FLOAT, lam2r, &firmware_adapter.tunables.lambda2[0])
HGDO_PARAM(PARAM_FLOAT, lam2p, &firmware_adapter.tunables.lambda2[1])
HGDO_PARAM(PARAM_FLOAT, lam2y, &firmware_adapter.tunables.lambda2[2])
HGDO_PARAM(PARAM_FLOAT, k2r, &firmware_adapter.tunables.k2[0])
HGDO_PARAM(PARAM_FLOAT, k2p, &firmware_adapter.tunables.k2[1])
HGDO_PARAM(PARAM_FLOAT, k2y, &firmware_adapter.tunables.k2[2])
HGDO_PARAM(PARAM_FLOAT, L2r, &firmware_adapter.tunables.gain_l2[0])
HGDO_PARAM(PARAM_FLOAT, L2p, &firmware_adapter.tunables.gain_l2[1])
HGDO_PARAM(PARAM_FLOAT, L2y, &firmware_adapter.tunables.gain_l2[2])
HGDO_PARAM(PARAM_FLOAT, mu2, &firmware_adapter.tunables.mu2)
HGDO_PARAM(PARAM_FLOAT, refWn, &firmware_adapter.tunables.ref_wn)
HGDO_PARAM(PARAM_FLOAT, mass, &firmware_adapter.tunables.mass)
HGDO_PARAM(PARAM_FLOAT, motorTau, &firmware_adapter.tunables.motor_tau)
HGDO_PARAM(PARAM_FLOAT, tiltMax, &firmware_adapter.tunables.tilt_max_deg)
HGDO_PARAM(PARAM_FLOAT, dhat1Max, &firmware_adapter.tunables.dhat1_max)
HGDO_PARAM(PARAM_FLOAT, dhat2Max, &firmware_adapter.tunables.dhat2_max)
/* the airframe constants in use (the firmware's macros), read-only */
PARAM_ADD(PARAM_FLOAT | PARAM_RONLY, armLength, &firmware_adapter.airframe.arm_length_m)
PARAM_ADD(PARAM_FLOAT | PARAM_RONLY, thrustMax, &firmware_adapter.airframe.thrust_max_n)
PARAM_ADD(PARAM_FLOAT | PARAM_RONLY, thrustMin, &firmware_adapter.airframe.thrust_min_n)
PARAM_ADD(PARAM_FLOAT | PARAM_RONLY, thrust2Torque, &firmware_adapter.airframe.thrust_to_torque_m)
PARAM_ADD(PARAM_FLOAT | PARAM_RONLY, cfMass, &firmware_adapter.airframe.mass_kg)
PARAM_GROUP_STOP(hgdo)

LOG_GROUP_START(hgdo)
LOG_ADD(LOG_FLOAT, d1x, &firmware_adapter.stab.out.dhat1_mps2[0])
LOG_ADD(LOG_FLOAT, d1y, &firmware_adapter.stab.out.dhat1_mps2[1])
LOG_ADD(LOG_FLOAT, d1z, &firmware_adapter.stab.out.dhat1_mps2[2])
LOG_ADD(LOG_FLOAT, d2x, &firmware_adapter.stab.out.dhat2_radps2[0])
LOG_ADD(LOG_FLOAT, d2y, &firmware_adapter.stab.out.dhat2_radps2[1])
LOG_ADD(LOG_FLOAT, d2z, &firmware_adapter.stab.out.dhat2_radps2[2])
LOG_ADD(LOG_FLOAT, s1x, &firmware_adapter.stab.out.s1[0])
LOG_ADD(LOG_FLOAT, s1y, &firmware_adapter.stab.out.s1[1])
LOG_ADD(LOG_FLOAT, s1z, &firmware_adapter.stab.out.s1[2])
LOG_ADD(LOG_FLOAT, s2x, &firmware_adapter.stab.out.s2[0])
LOG_ADD(LOG_FLOAT, s2y, &firmware_adapter.stab.out.s2[1])
LOG_ADD(LOG_FLOAT, s2z, &firmware_adapter.stab.out.s2[2])
LOG_ADD(LOG_FLOAT, thrust, &firmware_adapter.logs.thrust)
LOG_ADD(LOG_FLOAT, tqx, &firmware_adapter.logs.torque[0])
LOG_ADD(LOG_FLOAT, tqy, &firmware_adapter.logs.torque[1])
LOG_ADD(LOG_FLOAT, tqz, &firmware_adapter.logs.torque[2])
LOG_ADD(LOG_INT8, status, &firmware_adapter.stab.out.status)
LOG_ADD(LOG_UINT8, spKind, &firmware_adapter.stab.setpoint_kind)
LOG_ADD(LOG_UINT16, flags, &firmware_adapter.stab.out.event_flags)
LOG_ADD(LOG_UINT32, nBadIn, &firmware_adapter.logs.bad_input_ticks)
LOG_ADD(LOG_UINT32, nRejPar, &firmware_adapter.logs.rejected_params)
LOG_ADD(LOG_UINT32, nUnsup, &firmware_adapter.logs.unsupported_ticks)
LOG_ADD(LOG_UINT32, cyc, &firmware_adapter.logs.cycles_last)
LOG_ADD(LOG_UINT32, cycMax, &firmware_adapter.logs.cycles_max)
LOG_ADD(LOG_FLOAT, cycMean, &firmware_adapter.logs.cycles_mean)
LOG_GROUP_STOP(hgdo)
