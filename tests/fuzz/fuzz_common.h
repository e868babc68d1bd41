/*
 * fuzz_common.h - the episode generator shared by the fuzz harnesses (fuzz_core.c drives
 * hgdo_step; a firmware-adapter harness can drive controllerOutOfTree with the same episodes,
 * converting the SI measurement/setpoint to firmware units).
 *
 * An episode is a valid synthetic flight (smooth, in range, not closed loop) on which a
 * schedule lays structured and random faults, one decision per tick (fuzz_episode_next):
 *   - bursts of bad values in one random input field: 1, 49, 50, 51 ticks and 2 s
 *     (NaN, +-Inf, just above the HGDO_LIMIT_*, huge, random bit patterns);
 *   - garbage setpoint modes (random int32);
 *   - random bit patterns in random fields (often still valid values);
 *   - null setpoints (mode OFF) and attitude-mode stretches;
 *   - parameter writes mid-flight: valid (a field moved inside its range, or another
 *     observer / discretisation / mixer) or invalid (random bits into a random field).
 * Everything is deterministic from the seed.
 */
#ifndef HGDO_FUZZ_COMMON_H
#define HGDO_FUZZ_COMMON_H

#include <stdint.h>

#include "hgdo.h"

/* The core's input limits (HGDO_LIMIT_* in csrc/hgdo_controller.c, not public): |x| <= limit
   is valid. fuzz_core.c checks at start that hgdo_input_check agrees with these copies. */
#define FUZZ_LIMIT_POSITION_M 1.0e4f
#define FUZZ_LIMIT_VELOCITY_MPS 1.0e3f
#define FUZZ_LIMIT_ACCEL_MPS2 1.0e4f
#define FUZZ_LIMIT_ANGLE_RAD 100.0f
#define FUZZ_LIMIT_RATE_RADPS 1.0e3f
#define FUZZ_LIMIT_THRUST_N 1.0e3f

/* ---- random numbers (splitmix64: tiny, good enough, no libc state) ---- */
typedef struct {
    uint64_t state;
} fuzz_rng_t;

void fuzz_rng_seed(fuzz_rng_t *r, uint64_t seed);
uint32_t fuzz_u32(fuzz_rng_t *r);
uint32_t fuzz_below(fuzz_rng_t *r, uint32_t n); /* uniform in 0 .. n-1 */
float fuzz_unit(fuzz_rng_t *r);                 /* uniform in [0, 1) */
float fuzz_range(fuzz_rng_t *r, float lo, float hi);
float fuzz_bits_float(fuzz_rng_t *r);           /* any 32-bit pattern, NaNs included */
float fuzz_bad_value(fuzz_rng_t *r, float limit); /* a value hgdo_step must reject */

/* ---- the valid synthetic flight ---- */
typedef struct {
    float centre[3], amplitude[3], omega[3], phase[3]; /* position = c + A sin(w t + phi) */
    float yaw_rate;        /* yaw drifts through +-pi */
    float tilt[2];         /* roll/pitch amplitudes [rad] */
    int32_t mode;          /* HGDO_MODE_POSITION or HGDO_MODE_ATTITUDE */
    float thrust_n;        /* attitude mode */
    int32_t at_limits;     /* 1: some fields sit exactly at their HGDO_LIMIT_* */
} fuzz_flight_t;

void fuzz_flight_start(fuzz_rng_t *r, fuzz_flight_t *f);
/* Valid inputs of tick (1 kHz time base). */
void fuzz_flight_sample(const fuzz_flight_t *f, uint32_t tick, hgdo_measurement_t *m,
                        hgdo_setpoint_t *sp);

/* ---- the fault schedule ---- */
enum {
    FUZZ_NONE = 0,         /* valid tick */
    FUZZ_BAD_FIELD = 1,    /* one field (fixed for the burst) set to a bad value */
    FUZZ_BAD_MODE = 2,     /* garbage setpoint mode */
    FUZZ_RANDOM_BITS = 3,  /* random bits in a random field (may be valid) */
    FUZZ_OFF = 4           /* null setpoint */
};
enum { FUZZ_PARAMS_KEEP = 0, FUZZ_PARAMS_VALID = 1, FUZZ_PARAMS_INVALID = 2 };

typedef struct {
    int32_t corruption;    /* FUZZ_* of this tick */
    uint32_t field;        /* float index into the measurement (< 12) or setpoint (12 ..) */
    int32_t param_write;   /* FUZZ_PARAMS_* before this tick */
    int32_t new_flight;    /* 1: the flight changed (new fuzz_flight_t) on this tick */
} fuzz_event_t;

typedef struct {
    fuzz_flight_t flight;
    uint32_t remaining;    /* ticks left in the current segment */
    int32_t corruption;    /* of the current segment */
    uint32_t field;
} fuzz_episode_t;

void fuzz_episode_start(fuzz_rng_t *r, fuzz_episode_t *e);
/* The inputs of tick: the flight's valid sample with this tick's corruption applied. */
void fuzz_episode_next(fuzz_rng_t *r, fuzz_episode_t *e, uint32_t tick, hgdo_measurement_t *m,
                       hgdo_setpoint_t *sp, fuzz_event_t *ev);

/* A parameter write starting from base: "valid" scales a float field by 1/30 .. 30 or sets
   it to 0, or switches observer, discretisation or mixer (mostly accepted); "invalid" puts
   random bits into a random field (mostly rejected). The caller asks hgdo_params_check. */
void fuzz_params_write(fuzz_rng_t *r, const hgdo_params_t *base, int32_t kind, hgdo_params_t *p);

/* A random parameter set for the validation fuzz: a preset with 1-3 fields replaced by random
   bits, random magnitudes from 1e-45 to 3e38 of either sign, or in-range values. */
void fuzz_params_random(fuzz_rng_t *r, hgdo_params_t *p);

/* ---- counts ---- */
typedef struct {
    uint64_t ticks, episodes, violations;
} fuzz_counts_t;

/* Prints at most the first 20 violations: "where: what" (and counts all). */
void fuzz_violation(fuzz_counts_t *counts, const char *where, const char *what, uint64_t tick);

#endif
