/*
 * hgdo_fastmath.h - sin and cos of one float32 angle, inline, for the core's per-tick paths
 * (included by hgdo_internal.h; not public).
 *
 * hgdo_sincosf(x) returns sin(x) and cos(x) from one shared range reduction, in float32
 * arithmetic only. Measured against double-precision sin/cos on every float32 with
 * |x| <= HGDO_SINCOS_MAX_RAD, both signs (tests/c/test_fastmath.c): maximum error 0.642 ulp
 * (sin) and 0.878 ulp (cos), both on the k = 0 path (|x| < pi/4); 0.632 and 0.629 ulp where
 * the reduction runs, 98.7 % of those results correctly rounded.
 * Outside that domain (and for NaN, +-Inf) both results are NaN: the reduction below is exact
 * only while |k| < 128, so the domain is enforced, not assumed.
 *
 * fmaf is one VFMA on the Cortex-M4 (fpv4-sp-d16) and an exactly rounded libm call on a host
 * without FMA; every operation is a single IEEE-754 rounding (-ffp-contract=off), so the host
 * and the target return the same bits.
 *
 * Method:
 *  1. k = nearest integer to x 2/pi: fmaf(x, 2/pi, 1.5 2^23) rounds x 2/pi to an integer in
 *     the float's low mantissa bits (k mod 4 is the quadrant), no float-to-int conversion.
 *  2. Cody-Waite reduction r = x - k pi/2 with pi/2 = P1 + P2 + P3: P1 (pi/2 rounded down to
 *     float) times k is subtracted by one fmaf, exactly (k != 0 needs |x| >= pi/4, so x and
 *     k P1 are multiples of 2^-24 and |r| < 1 fits 24 bits); P2 has 17 significant bits, so
 *     k P2 is exact for |k| < 128; r1 - k P2 rounds to rh and its rounding error is recovered
 *     exactly ((r1 - rh) - k P2: either rh is exact, or |rh| >= 2^-16 and Sterbenz applies);
 *     rl = that error - k P3. rh + rl is r to about 2^-58 absolute; the float32 closest to a
 *     multiple of pi/2 in the domain leaves |r| >= 1.19e-8 (x = 4.712389, k = 3).
 *  3. On |r| <= pi/4 (+1e-4): sin r = r + r^3 S(r^2), cos r = 1 - r^2/2 + r^4 C(r^2), minimax
 *     polynomials fitted for relative error with each coefficient rounded to float32 and the
 *     rest refitted (tools/fastmath_coefficients.py): 1.6e-10 and 1.2e-10 relative. cos
 *     computes 1 - r^2/2 compensated (r^2/2 as an exact product pair, 1 - hz by Fast2Sum), and
 *     both fold in rl to first order (sin: rl cos rh, cos: -rl sin rh).
 *  4. The quadrant swaps sin and cos and flips their signs (conditional moves, no branch).
 *  k = 0 skips steps 2 and 4 (exact no-ops there) and evaluates the same polynomials by plain
 *  Horner, one fmaf per step, without the compensation: at most one float32 step from the
 *  general path, and 9 fewer operations per angle.
 */
#ifndef HGDO_FASTMATH_H
#define HGDO_FASTMATH_H

#include <math.h>
#include <stdint.h>

/* Largest |x| (rad) hgdo_sincosf evaluates; the core's angle inputs are limited to 100 rad. */
#define HGDO_SINCOS_MAX_RAD 128.0f

#define HGDO_TWO_OVER_PI_F 0x1.45f306p-1f
#define HGDO_ROUND_SHIFT_F 0x1.8p23f      /* 1.5 2^23: adding it rounds |v| < 2^22 to integer */
#define HGDO_PIO2_P1_F 0x1.921fb4p+0f     /* pi/2 rounded down to float32 */
#define HGDO_PIO2_P2_F 0x1.4442p-24f      /* next 17 bits of pi/2 (k P2 exact for |k| < 128) */
#define HGDO_PIO2_P3_F 0x1.a308d4p-41f    /* the rest, rounded; pi/2 - P1 - P2 - P3 = -2.5e-20 */

/* sin r = r + r^3 (S1 + S2 z + S3 z^2 + S4 z^3), z = r^2, |r| <= 0.7854 */
#define HGDO_SIN_S1_F -0x1.555556p-3f
#define HGDO_SIN_S2_F 0x1.111174p-7f
#define HGDO_SIN_S3_F -0x1.a05954p-13f
#define HGDO_SIN_S4_F 0x1.7c2c4ep-19f
/* cos r = 1 - z/2 + z^2 (C1 + C2 z + C3 z^2) */
#define HGDO_COS_C1_F 0x1.55554ap-5f
#define HGDO_COS_C2_F -0x1.6c0c28p-10f
#define HGDO_COS_C3_F 0x1.99e80cp-16f

/* Step 3 for k = 0 (r = x exactly, |x| < pi/4): sin x and cos x by plain Horner in z = x^2,
   the last step of each one fmaf (sin: x + x^3 S, cos: 1 + z (-1/2 + z C), so 1 - x^2/2 is
   rounded once, with the rest), no compensation: 9 fewer operations per angle than
   hgdo_sincos_reduced, three angles per inner tick. Every float32 with |x| < pi/4 within
   0.642 ulp (sin) and 0.878 ulp (cos), tests/c/test_fastmath.c; sin(-x) = -sin(x),
   cos(-x) = cos(x) exactly (each operation is odd or even in x). A cos of 1 - x^2/2 rounded
   on its own (1.24 ulp) took the ESO lockstep flight's torque past its tolerance (9.1e-8 of
   8e-8). */
HGDO_INLINE void hgdo_sincos_k0(float x, float *sin_x, float *cos_x)
{
    const float z = x * x;
    const float ps = fmaf(fmaf(fmaf(HGDO_SIN_S4_F, z, HGDO_SIN_S3_F), z, HGDO_SIN_S2_F), z,
                          HGDO_SIN_S1_F);
    *sin_x = fmaf(x * z, ps, x);
    *cos_x = fmaf(fmaf(fmaf(fmaf(HGDO_COS_C3_F, z, HGDO_COS_C2_F), z, HGDO_COS_C1_F), z, -0.5f),
                  z, 1.0f);
}

/* Step 3 on the reduced r = rh + rl: sin r and cos r, with r^2, r^3 and 1 - r^2/2 carried
   with their rounding errors and rl folded in to first order. */
HGDO_INLINE void hgdo_sincos_reduced(float rh, float rl, float *sin_r, float *cos_r)
{
    /* r^2 and r^3 as exact pairs (z + z_lo, r3 + r3_lo), r^2/2 = hz + hz_lo */
    float z = rh * rh;
    float z_lo = fmaf(rh, rh, -z);
    float hz = 0.5f * z;
    float hz_lo = 0.5f * z_lo;
    float r3 = rh * z;
    float r3_lo = fmaf(rh, z_lo, fmaf(rh, z, -r3));
    float ps = fmaf(fmaf(fmaf(HGDO_SIN_S4_F, z, HGDO_SIN_S3_F), z, HGDO_SIN_S2_F), z,
                    HGDO_SIN_S1_F);
    float sin_tail = fmaf(r3_lo, HGDO_SIN_S1_F, fmaf(-hz, rl, rl));
    *sin_r = rh + fmaf(r3, ps, sin_tail);
    float pc = fmaf(fmaf(HGDO_COS_C3_F, z, HGDO_COS_C2_F), z, HGDO_COS_C1_F);
    float w = 1.0f - hz;
    float w_err = (1.0f - w) - hz;          /* Fast2Sum: 1 - hz = w + w_err exactly */
    float cos_tail = fmaf(-rh, rl, w_err - hz_lo);
    *cos_r = w + fmaf(z * z, pc, cos_tail);
}

/* Steps 2 to 4 from step 1's shifted = fmaf(x, 2/pi, 1.5 2^23): any k (the general path). */
HGDO_INLINE void hgdo_sincosf_reduce(float x, float shifted, float *sin_out, float *cos_out)
{
    uint32_t quadrant = hgdo_float_bits(shifted);
    float k = shifted - HGDO_ROUND_SHIFT_F;
    /* 2. r = rh + rl = x - k pi/2 */
    float r1 = fmaf(-k, HGDO_PIO2_P1_F, x);
    float kp2 = k * HGDO_PIO2_P2_F;
    float rh = r1 - kp2;
    float rl = fmaf(-k, HGDO_PIO2_P3_F, (r1 - rh) - kp2);
    /* 3. polynomials */
    float sin_r, cos_r;
    hgdo_sincos_reduced(rh, rl, &sin_r, &cos_r);
    /* 4. quadrant: odd swaps sin and cos; sin flips sign in quadrants 2, 3, cos in 1, 2 */
    float s = (quadrant & 1u) ? cos_r : sin_r;
    float c = (quadrant & 1u) ? sin_r : cos_r;
    *sin_out = (quadrant & 2u) ? -s : s;
    *cos_out = ((quadrant + 1u) & 2u) ? -c : c;
}

/*
 * sin(x) and cos(x) for |x| <= HGDO_SINCOS_MAX_RAD (NaN in, NaN out), without the domain
 * check: only for arguments whose range the caller has enforced (hgdo_trig_of_within: the
 * angles within HGDO_LIMIT_ANGLE_RAD = 100 rad, checked by it or by hgdo_step's input check).
 */
HGDO_INLINE void hgdo_sincosf_in_domain(float x, float *sin_out, float *cos_out)
{
    /* 1. k and the quadrant: k in the float's low mantissa bits */
    float shifted = fmaf(x, HGDO_TWO_OVER_PI_F, HGDO_ROUND_SHIFT_F);
    if (hgdo_float_bits(shifted) == hgdo_float_bits(HGDO_ROUND_SHIFT_F)) {
        /* k = 0 (|x| below about pi/4: every attitude angle in normal flight). Steps 2 and 4
           give exactly rh = x, rl = +0 and no swap or flip there (r1 = -0 P1 + x = x,
           rh = x - (+0) = x, rl = -0 P3 + ((x - x) - 0) = +0); the polynomials without
           compensation are at most one float32 step from the general path's result
           (tests/c/test_fastmath.c compares the two on every such x). */
        hgdo_sincos_k0(x, sin_out, cos_out);
        return;
    }
    hgdo_sincosf_reduce(x, shifted, sin_out, cos_out);
}

/* sin(x) and cos(x); NaN for |x| > HGDO_SINCOS_MAX_RAD, NaN or +-Inf. */
HGDO_INLINE void hgdo_sincosf(float x, float *sin_out, float *cos_out)
{
    if (hgdo_magnitude_bits(x) > hgdo_magnitude_bits(HGDO_SINCOS_MAX_RAD)) {
        x = NAN;
    }
    hgdo_sincosf_in_domain(x, sin_out, cos_out);
}

/*
 * atan2(y, x) for x > 0 (the core's only use: the attitude command, atan2(., u_z) with
 * u_z >= uz_min > 0), in float32 arithmetic only, the same bits on the host and the target.
 * Measured against double-precision atan (tests/c/test_fastmath.c): the kernel atan(t) has a
 * maximum error of 0.837 ulp on every float32 with |t| <= 1, both signs (99.87 % correctly
 * rounded); atan2 at most 1.67 ulp over its whole domain (x > 0, finite y: a bound from every
 * rounded quotient and its rounding interval) and 1.52 ulp measured on 2.1e8 sampled (y, x)
 * pairs. The quotient's rounding (0.5 ulp of y/x) is the larger part: where atan(t) falls a
 * binade below t it is 1 ulp of the result. newlib's and glibc's atan2f use the same quotient.
 *
 * Method: |y| <= x: atan(y/x); |y| > x: sign(y) pi/2 - atan(x/y), pi/2 in two parts. atan(t)
 * on |t| <= 1 is t + t^3 A(t^2), a minimax polynomial of degree 8 in t^2 for the relative
 * error (2.7e-9 with the coefficients rounded to float32, tools/fastmath_coefficients.py),
 * evaluated with its main rounding errors compensated (hgdo_atan_unit).
 */
#define HGDO_ATAN_A1_F -0x1.55553ep-2f
#define HGDO_ATAN_A2_F 0x1.9991e4p-3f
#define HGDO_ATAN_A3_F -0x1.242086p-3f
#define HGDO_ATAN_A4_F 0x1.c08c48p-4f
#define HGDO_ATAN_A5_F -0x1.5808c4p-4f
#define HGDO_ATAN_A6_F 0x1.da272ep-5f
#define HGDO_ATAN_A7_F -0x1.fd73aep-6f
#define HGDO_ATAN_A8_F 0x1.641384p-7f
#define HGDO_ATAN_A9_F -0x1.d32e8ap-10f
#define HGDO_PIO2_HI_F 0x1.921fb6p+0f   /* pi/2 rounded to float32 (4.4e-8 high) */
#define HGDO_PIO2_LO_F -0x1.777a5cp-25f /* pi/2 - HGDO_PIO2_HI_F, rounded */

/* atan(t) for |t| <= 1 (NaN in, NaN out): t + s with s = t^3 A(t^2) compensated: the
   rounding errors of t^2 (z_lo), of t^3 (t3_lo) and of A's last step (a_lo, exact by
   Sterbenz: A lies within a factor 2 of A1) folded into s to first order, so that s carries
   about 0.1 ulp of the result and t + s rounds once. */
HGDO_INLINE float hgdo_atan_unit(float t)
{
    float z = t * t;
    float z_lo = fmaf(t, t, -z);
    float b = fmaf(fmaf(fmaf(fmaf(HGDO_ATAN_A9_F, z, HGDO_ATAN_A8_F), z, HGDO_ATAN_A7_F), z,
                        HGDO_ATAN_A6_F),
                   z, HGDO_ATAN_A5_F);
    b = fmaf(fmaf(fmaf(b, z, HGDO_ATAN_A4_F), z, HGDO_ATAN_A3_F), z, HGDO_ATAN_A2_F);
    float a = fmaf(b, z, HGDO_ATAN_A1_F);
    float a_lo = fmaf(b, z_lo, fmaf(b, z, HGDO_ATAN_A1_F - a));
    float t3 = t * z;
    float t3_lo = fmaf(t, z_lo, fmaf(t, z, -t3));
    float s = fmaf(t3, a, fmaf(t3, a_lo, t3_lo * a));
    return t + s;
}

/* atan2(y, x) for 0 < x < Inf and finite y, without the domain check (the caller's: see
   hgdo_atan2f_positive_x). */
HGDO_INLINE float hgdo_atan2f_in_domain(float y, float x)
{
    if (hgdo_magnitude_bits(y) <= hgdo_magnitude_bits(x)) {
        return hgdo_atan_unit(y / x); /* |y| <= x: |y/x| <= 1 */
    }
    float pio2_hi = (y < 0.0f) ? -HGDO_PIO2_HI_F : HGDO_PIO2_HI_F;
    float pio2_lo = (y < 0.0f) ? -HGDO_PIO2_LO_F : HGDO_PIO2_LO_F;
    return pio2_hi + (pio2_lo - hgdo_atan_unit(x / y)); /* |x/y| < 1 */
}

/* atan2(y, x): the inline path for 0 < x < Inf and finite y (the domain is checked here),
   libm's atan2f for everything else (x <= 0, NaN, Inf: never reached from a valid step). */
HGDO_INLINE float hgdo_atan2f_positive_x(float y, float x)
{
    const uint32_t x_bits = hgdo_float_bits(x);
    if (x_bits - 1u < 0x7f7fffffu && hgdo_magnitude_bits(y) < hgdo_magnitude_bits(INFINITY)) {
        return hgdo_atan2f_in_domain(y, x); /* x's pattern in 1 .. 0x7f7fffff: 0 < x < Inf */
    }
    return atan2f(y, x);
}

#endif /* HGDO_FASTMATH_H */
