/* Walk of every float in a hgdo_controller_t (parameters, derived coefficients and state),
   independent of the core's own hgdo_state_finite: the struct is read as 32-bit words and the
   words that hold an int32_t are skipped by their offsetof. Shared by tests/c/test_safety.c and
   tests/fuzz/fuzz_core.c. */
#ifndef HGDO_TEST_STATE_WALK_H
#define HGDO_TEST_STATE_WALK_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "hgdo.h"

/* Offsets of every integer field of hgdo_controller_t (int32_t, and the uint32_t bit patterns
   of derived; all else is float). */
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
    offsetof(hgdo_controller_t, derived.dhat1_law_bits), /* uint32_t: a limit's bit pattern */
    offsetof(hgdo_controller_t, derived.dhat2_law_bits),
    offsetof(hgdo_controller_t, obs1.initialised),
    offsetof(hgdo_controller_t, obs2.initialised),
    offsetof(hgdo_controller_t, ref.initialised),
    offsetof(hgdo_controller_t, have_outer_cmd),
    offsetof(hgdo_controller_t, accel_count),
    offsetof(hgdo_controller_t, model_initialised),
    offsetof(hgdo_controller_t, fault_ticks),
};

/* Byte offset of the first non-finite float of c, or -1 if every float is finite. The mask
   of int32_t words is built on the first call (test code: a static is fine here). */
static long state_walk_first_nonfinite(const hgdo_controller_t *c)
{
    enum { WORDS = sizeof(hgdo_controller_t) / sizeof(float) };
    static unsigned char is_int[WORDS];
    static int mask_ready = 0;
    if (!mask_ready) {
        const size_t n_ints = sizeof state_walk_int_offsets / sizeof state_walk_int_offsets[0];
        for (size_t k = 0; k < n_ints; k++) {
            is_int[state_walk_int_offsets[k] / sizeof(float)] = 1;
        }
        mask_ready = 1;
    }
    uint32_t words[WORDS];
    memcpy(words, c, sizeof words);
    for (size_t w = 0; w < WORDS; w++) {
        /* exponent all ones: Inf or NaN */
        if (!is_int[w] && (words[w] & 0x7f800000u) == 0x7f800000u) {
            return (long)(w * sizeof(float));
        }
    }
    return -1;
}

#endif
