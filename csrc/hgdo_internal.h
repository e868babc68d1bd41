/*
 * hgdo_internal.h - small float32 helpers shared by the core's sources (not public).
 *
 * Cost rules for the Cortex-M4 (measured by tools/emu, docs/cost.md):
 *  - clamps are written as compares: newlib's fminf/fmaxf are library calls that classify
 *    their arguments, far slower than two VCMP/VMOV pairs;
 *  - these helpers are forced inline (HGDO_INLINE): at the firmware's -Os GCC otherwise keeps
 *    small ones such as hgdo_wrap_pi out of line and pays a call per use;
 *  - per-axis loops carry HGDO_UNROLL: -Os never unrolls, and a 3-trip loop spends about as
 *    many instructions on its counter and addressing as on its arithmetic;
 *  - sin/cos of an angle are computed once per tick (hgdo_trig_t) and shared;
 *  - divisions by parameters are multiplications by reciprocals derived once
 *    (hgdo_derived_t), except the two that are deliberate (hgdo_controller.c).
 */
#ifndef HGDO_INTERNAL_H
#define HGDO_INTERNAL_H

#include <math.h>
#include <stdint.h>

#include "hgdo.h"

#if defined(__GNUC__)
#define HGDO_INLINE static inline __attribute__((always_inline))
#define HGDO_UNROLL _Pragma("GCC unroll 4")
#else
#define HGDO_INLINE static inline
#define HGDO_UNROLL
#endif

/* HGDO_KEEP_BRANCH(x) inside a rarely taken if: an empty asm on float x, which the compiler
   cannot predicate, so the if stays a branch. Left to itself -Os turns a short if into IT
   blocks, whose every instruction executes (as a no-op when skipped) on every tick. */
#if defined(__GNUC__) && defined(__arm__) && defined(__ARM_FP)
#define HGDO_KEEP_BRANCH(x) __asm__("" : "+t"(x))
#else
#define HGDO_KEEP_BRANCH(x) ((void)0)
#endif

#define HGDO_PI_F 3.14159265358979f
#define HGDO_TWO_PI_F 6.28318530717959f
#define HGDO_INV_TWO_PI_F 0.159154943091895f
#define HGDO_WRAP_FAST_TURNS_F 0x1.fffffep-2f /* 0.5 - 2^-25, the largest float below 0.5 */
/* The smallest float x whose turns, x * HGDO_INV_TWO_PI_F rounded, reach HGDO_WRAP_FAST_TURNS_F
   (3.1415925): the rounded product is monotonic in |x|, so |x| below it is exactly |turns|
   below HGDO_WRAP_FAST_TURNS_F (tests/c/test_fastmath.c checks both sides of it) */
#define HGDO_WRAP_FAST_MAX_RAD_F 0x1.921fb4p+1f

HGDO_INLINE float hgdo_clampf(float x, float lo, float hi)
{
    return (x < lo) ? lo : ((x > hi) ? hi : x);
}

/* The saturation's test on z's doubled bit pattern (z's bits << 1): |z| > 1, Inf included,
   NaN not (1.0f and Inf, doubled, are 0x7f000000 and 0xff000000). */
HGDO_INLINE int hgdo_beyond_unit_layer(uint32_t magnitude)
{
    return magnitude > 0x7f000000u && magnitude <= 0xff000000u;
}

/* sat(z) of the paper's boundary-layer SMC: min(max(z, -1), 1), on the bit patterns (no FPU
   compare; twice the pattern drops the sign, see hgdo_magnitude_bits): z itself inside the
   boundary layer (|z| <= 1) and for NaN (as the clamp leaves it), else +-1 with the sign of z
   (Inf included). */
HGDO_INLINE float hgdo_satf(float z)
{
    union {
        float f;
        uint32_t u;
    } v;
    v.f = z;
    const uint32_t magnitude = v.u << 1;
    if (hgdo_beyond_unit_layer(magnitude)) {
        v.u = (v.u & 0x80000000u) | 0x3f800000u; /* +-1.0f */
    }
    return v.f;
}

HGDO_INLINE float hgdo_maxf(float a, float b)
{
    return (a > b) ? a : b;
}

HGDO_INLINE float hgdo_minf(float a, float b)
{
    return (a < b) ? a : b;
}

/* True when |x| <= limit; false for NaN and +-Inf (every compare with NaN is false). */
HGDO_INLINE int hgdo_within(float x, float limit)
{
    return fabsf(x) <= limit;
}

/*
 * |x| <= limit without the FPU: twice the magnitude's IEEE-754 bit pattern (the sign shifted
 * out), compared as an unsigned integer with the same of the limit. For non-negative floats
 * the order of the patterns is the order of the values, and Inf and every NaN lie above any
 * finite limit, so hgdo_magnitude_bits(x) <= hgdo_magnitude_bits(limit) is exactly
 * hgdo_within(x, limit) (false for NaN). On the Cortex-M4 it is one CMP with a shifted operand.
 */
HGDO_INLINE uint32_t hgdo_float_bits(float x)
{
    union {
        float f;
        uint32_t u;
    } v;
    v.f = x;
    return v.u;
}

HGDO_INLINE uint32_t hgdo_magnitude_bits(float x)
{
    return hgdo_float_bits(x) << 1;
}

/* |x| <= 3.0e38 (hgdo_within(x, 3.0e38f), the finiteness test with a margin below FLT_MAX) on
   the bit patterns: no FPU compare. */
HGDO_INLINE int hgdo_is_finite(float x)
{
    return hgdo_magnitude_bits(x) <= hgdo_magnitude_bits(3.0e38f);
}

HGDO_INLINE float hgdo_float_of_bits(uint32_t u)
{
    union {
        uint32_t u;
        float f;
    } v;
    v.u = u;
    return v.f;
}

/* hgdo_satf(z), the same bits, with a branch: inside the boundary layer (the common case) z
   stays in its FPU register, no round trip through an integer one, and outside it +-1.0f
   comes from VFP immediates. The attitude law: 5 instructions instead of 8 per axis with its
   multiply-add inside the layer, no more cycles outside. */
HGDO_INLINE float hgdo_satf_branch(float z)
{
    const uint32_t bits = hgdo_float_bits(z);
    float sat = z;
    if (__builtin_expect(hgdo_beyond_unit_layer(bits << 1), 0)) {
        sat = 1.0f;
        if ((int32_t)bits < 0) {
            sat = -sat;
        }
    }
    return sat;
}

/*
 * Wrap an angle to [-pi, pi] by subtracting the nearest multiple of 2 pi. The float-to-int
 * conversion is one VCVT on the target (no floorf call); callers keep |x| far below 2^31 rad.
 */
HGDO_INLINE float hgdo_wrap_pi(float x)
{
    /* The common case, an angle already inside: n below is 0 for every |turns| < 0.5 - 2^-25
       (at 0.5 - 2^-25, turns + 0.5 rounds to 1), and x - 0 * 2 pi is x, so x is returned as
       the general path returns it; decided on x's bit pattern, the same set of x as on the
       turns' (HGDO_WRAP_FAST_MAX_RAD_F), without the product (NaN takes the general path). */
    if (hgdo_magnitude_bits(x) < hgdo_magnitude_bits(HGDO_WRAP_FAST_MAX_RAD_F)) {
        return x;
    }
    float turns = x * HGDO_INV_TWO_PI_F;
    int32_t n = (int32_t)(turns + ((turns >= 0.0f) ? 0.5f : -0.5f));
    return x - (float)n * HGDO_TWO_PI_F;
}

#include "hgdo_fastmath.h" /* hgdo_sincosf: sin and cos of one angle, inline */

/* sin and cos of roll, pitch and yaw, computed once per tick and shared. */
typedef struct {
    float sphi, cphi;             /**< sin, cos of phi */
    float sth, cth;               /**< sin, cos of theta */
    float spsi, cpsi;             /**< sin, cos of psi */
} hgdo_trig_t;

/* Up to this |x| hgdo_sincosf_in_domain takes its k = 0 path: |x| 2/pi <= 0.78 * 0.6366198 <
   0.4966 < 0.5, so fmaf(x, 2/pi, 1.5 2^23) rounds to 1.5 2^23 itself (every attitude angle in
   normal flight is below it). */
#define HGDO_SINCOS_K0_MAX_RAD 0.78f

/* hgdo_sincosf_in_domain with its k = 0 path entered on the bit pattern of x (one integer
   compare instead of the fmaf and its compare): that path's result for |x| <=
   HGDO_SINCOS_K0_MAX_RAD, which is the one hgdo_sincosf_in_domain returns there; and
   *beyond |= |x| > limit (limit_bits = hgdo_magnitude_bits(limit), limit >=
   HGDO_SINCOS_K0_MAX_RAD) or NaN, tested on the general path only. For |x| beyond the limit
   the results are meaningless (they may lie outside hgdo_sincosf's domain) and the caller
   must not use them. */
HGDO_INLINE void hgdo_sincosf_k0_first_within(float x, uint32_t limit_bits, uint32_t *beyond,
                                              float *sin_out, float *cos_out)
{
    if (hgdo_magnitude_bits(x) <= hgdo_magnitude_bits(HGDO_SINCOS_K0_MAX_RAD)) {
        hgdo_sincos_k0(x, sin_out, cos_out);
        return;
    }
    *beyond |= hgdo_magnitude_bits(x) > limit_bits;
    hgdo_sincosf_in_domain(x, sin_out, cos_out);
}

/* sin and cos of the three angles (hgdo_trig_t), with the range check of the angles on the
   way: 1 if every |eta| <= limit (limit_bits as above), else 0 and t must not be used. On an
   inner-only tick this is the check of eta; elsewhere hgdo_step's input check has already
   limited every angle to HGDO_LIMIT_ANGLE_RAD (100 rad, inside hgdo_sincosf's domain). */
HGDO_INLINE int hgdo_trig_of_within(const float eta[3], uint32_t limit_bits, hgdo_trig_t *t)
{
    uint32_t beyond = 0u;
    hgdo_sincosf_k0_first_within(eta[0], limit_bits, &beyond, &t->sphi, &t->cphi);
    hgdo_sincosf_k0_first_within(eta[1], limit_bits, &beyond, &t->sth, &t->cth);
    hgdo_sincosf_k0_first_within(eta[2], limit_bits, &beyond, &t->spsi, &t->cpsi);
    return beyond == 0u;
}

/* Up to this sum of the squared angles hgdo_trig_k0 applies (a VFP immediate, 19/32): the
   rounded sum of non-negative squares is at least each square, so every |eta[i]| <=
   sqrt(0.59375) (1 + 2^-24) < 0.771 < HGDO_SINCOS_K0_MAX_RAD. */
#define HGDO_TRIG_K0_MAX_SQ 0.59375f

/* 1 when phi^2 + theta^2 + psi^2 (rounded) <= HGDO_TRIG_K0_MAX_SQ (false for NaN, Inf): then
   hgdo_trig_k0 gives hgdo_trig_of_within's t (its k = 0 path on each angle, none beyond any
   limit >= HGDO_SINCOS_K0_MAX_RAD), and cos(theta) >= 0.71. One float compare instead of a
   test per angle; the squares are the ones hgdo_sincos_k0 computes (z). */
HGDO_INLINE int hgdo_trig_all_k0(const float eta[3])
{
    return eta[0] * eta[0] + eta[1] * eta[1] + eta[2] * eta[2] <= HGDO_TRIG_K0_MAX_SQ;
}

/* hgdo_trig_of_within's t where hgdo_trig_all_k0(eta) holds. */
HGDO_INLINE void hgdo_trig_k0(const float eta[3], hgdo_trig_t *t)
{
    hgdo_sincos_k0(eta[0], &t->sphi, &t->cphi);
    hgdo_sincos_k0(eta[1], &t->sth, &t->cth);
    hgdo_sincos_k0(eta[2], &t->spsi, &t->cpsi);
}

/* Third column of R = Rz(psi) Ry(theta) Rx(phi): b(eta) of eq:statespaceform (y-row fixed). */
HGDO_INLINE void hgdo_thrust_direction(const hgdo_trig_t *t, float b[3])
{
    b[0] = t->cphi * t->sth * t->cpsi + t->sphi * t->spsi;
    b[1] = t->cphi * t->sth * t->spsi - t->sphi * t->cpsi;
    b[2] = t->cphi * t->cth;
}

#endif /* HGDO_INTERNAL_H */
