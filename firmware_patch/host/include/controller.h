/* Host stand-in for the firmware's controller.h: the out-of-tree controller entry points. */
#ifndef HGDO_HOST_CONTROLLER_H
#define HGDO_HOST_CONTROLLER_H

#include <stdbool.h>

#include "stabilizer_types.h"

/* HGDO_FW_CDEF_BEGIN */
void controllerOutOfTreeInit(void);
bool controllerOutOfTreeTest(void);
void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep);
/* HGDO_FW_CDEF_END */

#endif
