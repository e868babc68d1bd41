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

/*
 * Bad input that a steady position-mode tick may not read (hgdo_step_reads): steps c with the
 * bad inputs (m, sp) from tick on while the tick reads less than `needs` (HGDO_READS_ATTITUDE
 * for a bad eta or gyro, HGDO_READS_ALL for any other field). Each such tick must return
 * HGDO_OK and leave the controller and the output byte for byte as the same tick on the good
 * inputs (good_m, sp) would (the bad field is not read); at most ticks_per_outer - 1 of them.
 * *ok is cleared on any failure. Returns the first tick that reads the bad field.
 */
static inline uint32_t until_bad_input_is_read(hgdo_controller_t *c, const hgdo_measurement_t *m,
                                               const hgdo_measurement_t *good_m,
                                               const hgdo_setpoint_t *sp, uint32_t tick,
                                               uint32_t needs, hgdo_output_t *out, int *ok)
{
    static hgdo_controller_t twin; /* static: keeps the stack small under ASan */
    for (int32_t k = 0; hgdo_step_reads(c, sp->mode, tick) < needs; k++, tick++) {
        hgdo_output_t twin_out;
        memcpy(&twin, c, sizeof twin);
        memcpy(&twin_out, out, sizeof twin_out);
        int32_t status = hgdo_step(c, m, sp, tick, out);
        hgdo_step(&twin, good_m, sp, tick, &twin_out);
        *ok &= status == HGDO_OK && memcmp(out, &twin_out, sizeof twin_out) == 0 &&
               memcmp(&twin, c, sizeof twin) == 0 && k < c->derived.ticks_per_outer - 1;
    }
    return tick;
}

#endif
