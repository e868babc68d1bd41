/*
 * hgdo_adapter.h - what the firmware adapter exposes beyond the three out-of-tree controller
 * entry points: read-only views used by the host test harness (and harmless on the vehicle,
 * where the linker drops them).
 */
#ifndef HGDO_ADAPTER_H
#define HGDO_ADAPTER_H

#include <stdbool.h>
#include <stdint.h>

#include "hgdo.h"
#include "stabilizer_types.h"

/* HGDO_FW_CDEF_BEGIN */
/** Output modes of the adapter (param hgdo.outMode). */
enum {
    HGDO_OUT_FORCE = 0,          /**< controlModeForce: our mixer's normalised motor forces */
    HGDO_OUT_FORCE_TORQUE = 1    /**< controlModeForceTorque: applied thrust/torque, firmware mixes */
};

/** How the last setpoint was interpreted. */
enum {
    HGDO_SP_OFF = 0,             /**< null setpoint (all modes disabled) or zero manual thrust */
    HGDO_SP_POSITION = 1,        /**< x/y/z modeAbs or modeVelocity: full cascade */
    HGDO_SP_ATTITUDE = 2,        /**< roll/pitch (or quaternion) modeAbs, manual thrust */
    HGDO_SP_UNSUPPORTED = 3      /**< anything else: flown safely (see README), counted */
};

/** The core's view of the last tick: what the adapter converted and what the core returned. */
const hgdo_measurement_t *hgdo_adapter_measurement(void);
const hgdo_setpoint_t *hgdo_adapter_setpoint(void);
const hgdo_output_t *hgdo_adapter_output(void);
const hgdo_params_t *hgdo_adapter_params(void);
int32_t hgdo_adapter_setpoint_kind(void);
/** Non-finite floats in all adapter and controller state (0 after any input, any write). */
uint32_t hgdo_adapter_nonfinite_count(void);

/** One adapter instance: all its state (controller, applied and staged params, tunables, logs,
    yaw target). The functions above and controllerOutOfTree* work on the firmware's static
    instance (hgdo_adapter_instance()); the _of and hgdo_adapter_* functions below on any. */
typedef struct hgdo_adapter hgdo_adapter_t;
uint32_t hgdo_adapter_size(void);               /**< bytes to allocate for an instance */
void hgdo_adapter_defaults(hgdo_adapter_t *self); /**< a fresh instance, tunables at defaults */
hgdo_adapter_t *hgdo_adapter_instance(void);    /**< the firmware's static instance */
void hgdo_adapter_init(hgdo_adapter_t *self);   /**< controllerOutOfTreeInit */
bool hgdo_adapter_test(const hgdo_adapter_t *self);
void hgdo_adapter_step(hgdo_adapter_t *self, control_t *control, const setpoint_t *setpoint,
                       const sensorData_t *sensors, const state_t *state,
                       const stabilizerStep_t stabilizerStep);
/** What a param callback does after a write to this instance's tunables: the preset
    (preset_written true) reloads every tunable; any other validates the set. */
void hgdo_adapter_param_written(hgdo_adapter_t *self, bool preset_written);
const hgdo_measurement_t *hgdo_adapter_measurement_of(const hgdo_adapter_t *self);
const hgdo_setpoint_t *hgdo_adapter_setpoint_of(const hgdo_adapter_t *self);
const hgdo_output_t *hgdo_adapter_output_of(const hgdo_adapter_t *self);
const hgdo_params_t *hgdo_adapter_params_of(const hgdo_adapter_t *self);
int32_t hgdo_adapter_setpoint_kind_of(const hgdo_adapter_t *self);
uint32_t hgdo_adapter_nonfinite_count_of(const hgdo_adapter_t *self);
/** Defined in the host build only (the vehicle flies the firmware's macros; a call there does
    not link; the declaration stays unconditional for the cffi cdef): fly this instance on another
    airframe (per-motor thrusts [N], arm [m], thrust-to-torque [m], mass [kg]) and re-apply its
    current preset on it. HGDO_ERR_PARAM, nothing changed, if the resulting params fail
    hgdo_params_check. */
int32_t hgdo_adapter_set_airframe(hgdo_adapter_t *self, float arm_length_m, float thrust_max_n,
                                  float thrust_min_n, float thrust_to_torque_m, float mass_kg);
/* HGDO_FW_CDEF_END */

#endif
