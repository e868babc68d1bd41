/*
 * hgdo_internal.h - small float32 helpers shared by the core's sources (not public).
 *
 * Clamps are written as compares: newlib's fminf/fmaxf are library calls that classify their
 * arguments, far slower on the Cortex-M4 than two VCMP/VMOV pairs.
 */
#ifndef HGDO_INTERNAL_H
#define HGDO_INTERNAL_H

#include <math.h>
#include <stdint.h>

#include "hgdo.h"

#define HGDO_PI_F 3.14159265358979f
#define HGDO_TWO_PI_F 6.28318530717959f
#define HGDO_INV_TWO_PI_F 0.159154943091895f

static inline float hgdo_clampf(float x, float lo, float hi)
{
    return (x < lo) ? lo : ((x > hi) ? hi : x);
}

/* sat(z) of the paper's boundary-layer SMC: min(max(z, -1), 1). */
static inline float hgdo_satf(float z)
{
    return hgdo_clampf(z, -1.0f, 1.0f);
}

static inline float hgdo_maxf(float a, float b)
{
    return (a > b) ? a : b;
}

static inline float hgdo_minf(float a, float b)
{
    return (a < b) ? a : b;
}

/* True when |x| <= limit; false for NaN and +-Inf (every compare with NaN is false). */
static inline int hgdo_within(float x, float limit)
{
    return fabsf(x) <= limit;
}

static inline int hgdo_is_finite(float x)
{
    return hgdo_within(x, 3.0e38f);
}

/*
 * Wrap an angle to [-pi, pi] by subtracting the nearest multiple of 2 pi. The float-to-int
 * conversion is one VCVT on the target (no floorf call); callers keep |x| far below 2^31 rad.
 */
static inline float hgdo_wrap_pi(float x)
{
    float turns = x * HGDO_INV_TWO_PI_F;
    int32_t n = (int32_t)(turns + ((turns >= 0.0f) ? 0.5f : -0.5f));
    return x - (float)n * HGDO_TWO_PI_F;
}

/* Third column of R = Rz(psi) Ry(theta) Rx(phi): b(eta) of eq:statespaceform (y-row fixed). */
static inline void hgdo_thrust_direction(const float eta[3], float b[3])
{
    float sphi = sinf(eta[0]), cphi = cosf(eta[0]);
    float sth = sinf(eta[1]), cth = cosf(eta[1]);
    float spsi = sinf(eta[2]), cpsi = cosf(eta[2]);
    b[0] = cphi * sth * cpsi + sphi * spsi;
    b[1] = cphi * sth * spsi - sphi * cpsi;
    b[2] = cphi * cth;
}

#endif /* HGDO_INTERNAL_H */
