/*
 * harness_controller.c - main of an emulated Cortex-M4 image that runs a firmware controller
 * through the entry points stabilizer.c calls: EMU_CONTROLLER_INIT() once, EMU_CONTROLLER_TEST(),
 * then EMU_CONTROLLER_STEP(&control, &setpoint, &sensors, &state, stabilizerStep) per 1 kHz tick
 * (stabilizerStep = first_tick + i). Built twice (tools/emu/README.md):
 *
 *  - hgdo as flown (CMake target hgdo_emu_flown.elf): controllerOutOfTree, i.e. the adapter in
 *    firmware_patch/src and the core, against the project's mirrors of the firmware types
 *    (firmware_patch/host/include) compiled for the target, so with the ARM layout;
 *  - a stock controller (hgdo-bench --firmware DIR): the firmware's own sources and headers,
 *    built at bench time in a temporary folder, never committed.
 *
 * The input stream is the core's own records (hgdo_measurement_t, hgdo_setpoint_t). Before
 * each call the harness converts a record into what the firmware hands every controller (its
 * units: degrees, legacy pitch sign, x,y,z,w quaternion, gyro in deg/s; a position setpoint as
 * the high-level commander sends it). That conversion is outside the counted region: the
 * emulator counts from the entry of EMU_CONTROLLER_STEP to the instruction after its call site.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "stabilizer_types.h"

#include "hgdo.h"

#include "emu_stack.h"

#if !defined(EMU_CONTROLLER_INIT) || !defined(EMU_CONTROLLER_TEST) || !defined(EMU_CONTROLLER_STEP)
#error "define EMU_CONTROLLER_INIT, EMU_CONTROLLER_TEST and EMU_CONTROLLER_STEP"
#endif

/* The entry points, declared as the firmware's controller.c table expects them. */
void EMU_CONTROLLER_INIT(void);
bool EMU_CONTROLLER_TEST(void);
void EMU_CONTROLLER_STEP(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep);

#ifdef EMU_HGDO_ADAPTER
#include "hgdo_adapter.h"
#endif

/* The vehicle's layout: short enums (1 byte) make setpoint_t 128 bytes (CRAZYFLIE.md). */
_Static_assert(sizeof(stab_mode_t) == 1, "enums must be 1 byte as on the Crazyflie");
_Static_assert(sizeof(setpoint_t) == 128, "setpoint_t must have the vehicle's layout");


/* Same head and results as harness.c (emulate.py reads both), with no params in between. */
typedef struct {
    uint32_t magic;
    uint32_t mode;
    uint32_t n_ticks;
    uint32_t first_tick;
    uint32_t meas_addr;           /* hgdo_measurement_t[n_ticks] */
    uint32_t sp_addr;             /* hgdo_setpoint_t[n_ticks] */
    uint32_t out_addr;            /* emu_tick_out_t[n_ticks] written back, or 0 */
    int32_t init_status;          /* 0: EMU_CONTROLLER_TEST() passed after init, 1: failed */
    uint32_t failures;            /* records the harness could not convert (unsupported mode) */
    uint32_t stack_max_bytes;     /* deepest stack below the SP at the call of the step */
    uint32_t known_loop_result;
    uint32_t sizes[4];            /* sizeof setpoint_t, state_t, sensorData_t, control_t */
    uint32_t done;
} emu_mailbox_t;

/* What one tick left behind (for the tick kind and a sanity check of the output). */
typedef struct {
    uint32_t event_flags;         /* hgdo: the core's event flags; stock controllers: 0 */
    uint32_t control_mode;        /* control_t.controlMode */
    float value[4];               /* normalizedForces / thrustSi + torques / legacy fields */
} emu_tick_out_t;

extern volatile emu_mailbox_t emu_mailbox;
_Static_assert(sizeof(emu_mailbox_t) <= 1024, "the mailbox is 1 KiB in link.ld");


static control_t control;
static setpoint_t setpoint;
static sensorData_t sensors;
static state_t state;

#define RAD_TO_DEG 57.2957795f

/* The estimator's view of the measurement: angles in degrees (legacy pitch sign), the same
   attitude as a body-to-world quaternion (ZYX Euler), gyro in deg/s, gravity in the body frame
   as the accelerometer sees it at rest. */
static void firmware_state(const hgdo_measurement_t *m, uint32_t tick)
{
    float phi = m->eta_rad[0], theta = m->eta_rad[1], psi = m->eta_rad[2];
    float cr = cosf(0.5f * phi), sr = sinf(0.5f * phi);
    float cp = cosf(0.5f * theta), sp = sinf(0.5f * theta);
    float cy = cosf(0.5f * psi), sy = sinf(0.5f * psi);
    memset(&state, 0, sizeof state);
    memset(&sensors, 0, sizeof sensors);
    state.attitude.timestamp = tick;
    state.attitude.roll = phi * RAD_TO_DEG;
    state.attitude.pitch = -theta * RAD_TO_DEG;
    state.attitude.yaw = psi * RAD_TO_DEG;
    state.attitudeQuaternion.w = cr * cp * cy + sr * sp * sy;
    state.attitudeQuaternion.x = sr * cp * cy - cr * sp * sy;
    state.attitudeQuaternion.y = cr * sp * cy + sr * cp * sy;
    state.attitudeQuaternion.z = cr * cp * sy - sr * sp * cy;
    state.position.timestamp = tick;
    state.position.x = m->position_m[0];
    state.position.y = m->position_m[1];
    state.position.z = m->position_m[2];
    state.velocity.timestamp = tick;
    state.velocity.x = m->velocity_mps[0];
    state.velocity.y = m->velocity_mps[1];
    state.velocity.z = m->velocity_mps[2];
    sensors.gyro.x = m->gyro_radps[0] * RAD_TO_DEG;
    sensors.gyro.y = m->gyro_radps[1] * RAD_TO_DEG;
    sensors.gyro.z = m->gyro_radps[2] * RAD_TO_DEG;
    sensors.acc.x = -sinf(theta);
    sensors.acc.y = sinf(phi) * cosf(theta);
    sensors.acc.z = cosf(phi) * cosf(theta);
}

/* A position record as the high-level commander sends it (x/y/z and yaw modeAbs with velocity
   and acceleration feed-forward); an off record as the null setpoint. */
static bool firmware_setpoint(const hgdo_setpoint_t *s, uint32_t tick)
{
    memset(&setpoint, 0, sizeof setpoint);
    setpoint.timestamp = tick;
    if (s->mode == HGDO_MODE_OFF) {
        return true;
    }
    if (s->mode != HGDO_MODE_POSITION) {
        return false;
    }
    setpoint.mode.x = modeAbs;
    setpoint.mode.y = modeAbs;
    setpoint.mode.z = modeAbs;
    setpoint.mode.yaw = modeAbs;
    setpoint.position.x = s->position_m[0];
    setpoint.position.y = s->position_m[1];
    setpoint.position.z = s->position_m[2];
    setpoint.velocity.x = s->velocity_mps[0];
    setpoint.velocity.y = s->velocity_mps[1];
    setpoint.velocity.z = s->velocity_mps[2];
    setpoint.acceleration.x = s->acceleration_mps2[0];
    setpoint.acceleration.y = s->acceleration_mps2[1];
    setpoint.acceleration.z = s->acceleration_mps2[2];
    setpoint.attitude.yaw = s->yaw_rad * RAD_TO_DEG;
    return true;
}

static void record_tick(emu_tick_out_t *out)
{
#ifdef EMU_HGDO_ADAPTER
    out->event_flags = hgdo_adapter_output()->event_flags;
#else
    out->event_flags = 0u;
#endif
    out->control_mode = (uint32_t)control.controlMode;
    for (int k = 0; k < 4; k++) {
        out->value[k] = control.normalizedForces[k];
    }
}

__attribute__((noinline)) static void emu_run_ticks(volatile emu_mailbox_t *mb)
{
    const hgdo_measurement_t *m = (const hgdo_measurement_t *)mb->meas_addr;
    const hgdo_setpoint_t *sp = (const hgdo_setpoint_t *)mb->sp_addr;
    emu_tick_out_t *outs = (emu_tick_out_t *)mb->out_addr;
    uint32_t failures = 0u;
    uint32_t sp_at_call = emu_current_sp();
    emu_paint_stack();
    for (uint32_t i = 0; i < mb->n_ticks; i++) {
        uint32_t tick = mb->first_tick + i;
        firmware_state(&m[i], tick);
        if (!firmware_setpoint(&sp[i], tick)) {
            failures++;
        }
        EMU_CONTROLLER_STEP(&control, &setpoint, &sensors, &state, tick);
        if (outs != 0) {
            record_tick(&outs[i]);
        }
    }
    mb->failures = failures;
    mb->stack_max_bytes = sp_at_call - emu_deepest_written();
}

int main(void)
{
    volatile emu_mailbox_t *mb = &emu_mailbox;
    mb->sizes[0] = sizeof(setpoint_t);
    mb->sizes[1] = sizeof(state_t);
    mb->sizes[2] = sizeof(sensorData_t);
    mb->sizes[3] = sizeof(control_t);
    if (mb->magic != EMU_MAGIC) {
        return 1;
    }
    if (mb->mode == EMU_MODE_KNOWN_LOOP) {
        mb->known_loop_result = emu_known_loop(mb->n_ticks);
    } else {
        EMU_CONTROLLER_INIT();
        mb->init_status = EMU_CONTROLLER_TEST() ? 0 : 1;
        memset(&control, 0, sizeof control);
        if (mb->init_status == 0) {
            emu_run_ticks(mb);
        }
    }
    mb->done = 1u;
    return 0;
}
