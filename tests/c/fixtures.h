/* Small fixtures shared by the C tests and the fuzz harness: presets, a level hover, the
   wrench fields of an output. */
#ifndef HGDO_TEST_FIXTURES_H
#define HGDO_TEST_FIXTURES_H

#include <string.h>

#include "hgdo.h"

static inline hgdo_params_t preset(int32_t which)
{
    hgdo_params_t p;
    hgdo_params_preset(&p, which);
    return p;
}

static inline hgdo_measurement_t level_at(float z)
{
    hgdo_measurement_t m;
    memset(&m, 0, sizeof m);
    m.position_m[2] = z;
    return m;
}

static inline hgdo_setpoint_t hover_at(float z)
{
    hgdo_setpoint_t sp;
    memset(&sp, 0, sizeof sp);
    sp.mode = HGDO_MODE_POSITION;
    sp.position_m[2] = z;
    return sp;
}

/* thrust_n, thrust_cmd_n, torque_nm[3], torque_cmd_nm[3] of an output, in that order. */
static inline void wrench_of(const hgdo_output_t *out, float w[8])
{
    w[0] = out->thrust_n;
    w[1] = out->thrust_cmd_n;
    for (int i = 0; i < 3; i++) {
        w[2 + i] = out->torque_nm[i];
        w[5 + i] = out->torque_cmd_nm[i];
    }
}

#endif
