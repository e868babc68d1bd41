/*
 * hgdo_adapter.h - what the firmware adapter exposes beyond the three out-of-tree controller
 * entry points: read-only views used by the host test harness (and harmless on the vehicle,
 * where the linker drops them).
 */
#ifndef HGDO_ADAPTER_H
#define HGDO_ADAPTER_H

#include <stdint.h>

#include "hgdo.h"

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
/* HGDO_FW_CDEF_END */

#endif
