/* Walk of every float in a hgdo_controller_t (parameters, derived coefficients and state),
   independent of the core's own hgdo_state_finite: the struct is read as 32-bit words and the
   words that hold an int32_t are skipped by their offsetof. Shared by tests/c/test_safety.c and
   tests/fuzz/fuzz_common.c. */
#ifndef HGDO_TEST_STATE_WALK_H
#define HGDO_TEST_STATE_WALK_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "hgdo.h"

/* Offsets of every int32_t field of hgdo_controller_t (all else is float). */
static const size_t state_walk_int_offsets[] = {
    offsetof(hgdo_controller_t, params.observer),
    offsetof(hgdo_controller_t, params.discretisation),
    offsetof(hgdo_controller_t, params.mixer),
    offsetof(hgdo_controller_t, params.tick_rate_hz),
    offsetof(hgdo_controller_t, params.outer_rate_hz),
    offsetof(hgdo_controller_t, params.inner_rate_hz),
    offsetof(hgdo_controller_t, params.fault_hold_ticks),
    offsetof(hgdo_controller_t, derived.obs1.kind),
    offsetof(hgdo_controller_t, derived.obs2.kind),
    offsetof(hgdo_controller_t, derived.ticks_per_outer),
    offsetof(hgdo_controller_t, derived.ticks_per_inner),
    offsetof(hgdo_controller_t, obs1.initialised),
    offsetof(hgdo_controller_t, obs2.initialised),
    offsetof(hgdo_controller_t, ref.initialised),
    offsetof(hgdo_controller_t, have_outer_cmd),
    offsetof(hgdo_controller_t, accel_count),
    offsetof(hgdo_controller_t, model_initialised),
    offsetof(hgdo_controller_t, fault_ticks),
};

/* Byte offset of the first non-finite float of c, or -1 if every float is finite. */
static long state_walk_first_nonfinite(const hgdo_controller_t *c)
{
    const size_t n_ints = sizeof state_walk_int_offsets / sizeof state_walk_int_offsets[0];
    for (size_t offset = 0; offset + sizeof(float) <= sizeof *c; offset += sizeof(float)) {
        int is_int = 0;
        for (size_t k = 0; k < n_ints; k++) {
            is_int |= state_walk_int_offsets[k] == offset;
        }
        if (is_int) {
            continue;
        }
        uint32_t bits;
        memcpy(&bits, (const unsigned char *)c + offset, sizeof bits);
        if ((bits & 0x7f800000u) == 0x7f800000u) { /* exponent all ones: Inf or NaN */
            return (long)offset;
        }
    }
    return -1;
}

#endif
