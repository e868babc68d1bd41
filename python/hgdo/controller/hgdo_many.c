/* See hgdo_many.h. */
#include <stddef.h>

#include "hgdo_many.h"

int32_t hgdo_step_many(hgdo_controller_t *controllers, const hgdo_measurement_t *m,
                       const hgdo_setpoint_t *sp, uint32_t tick, uint32_t n,
                       hgdo_output_t *out)
{
    if (controllers == NULL || m == NULL || sp == NULL || out == NULL) {
        return -1;
    }
    int32_t not_ok = 0;
    for (uint32_t i = 0; i < n; ++i) {
        if (hgdo_step(&controllers[i], &m[i], &sp[i], tick, &out[i]) != HGDO_OK) {
            ++not_ok;
        }
    }
    return not_ok;
}
