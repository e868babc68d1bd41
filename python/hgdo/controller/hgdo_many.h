/* Many independent controllers stepped in one call: the Python bindings' batched step
 * (hgdo.controller.arrays.ControllerArray). A pure addition compiled into hgdo._hgdo_cffi
 * next to the core; the core itself is unchanged. */
#ifndef HGDO_MANY_H
#define HGDO_MANY_H

#include "hgdo.h"

/* HGDO_MANY_CDEF_BEGIN */
/* One tick of n independent controllers: controller i steps with m[i], sp[i] into out[i]
 * (out[i] must hold its previous output: ticks that skip a loop keep its values, as
 * hgdo_step does). Returns how many controllers' status was not HGDO_OK (each one's status
 * is in out[i].status), or -1 for a NULL pointer. */
int32_t hgdo_step_many(hgdo_controller_t *controllers, const hgdo_measurement_t *m,
                       const hgdo_setpoint_t *sp, uint32_t tick, uint32_t n,
                       hgdo_output_t *out);
/* HGDO_MANY_CDEF_END */

#endif
