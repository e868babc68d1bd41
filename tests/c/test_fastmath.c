/*
 * hgdo_sincosf (csrc/hgdo_fastmath.h) on EVERY float32 of its domain |x| <= 128 rad, both
 * signs, denormals and zeros included (2 x 1 124 073 473 arguments), against double-precision
 * sin/cos: prints the maximum error in ulp of the float32 result and the fraction correctly
 * rounded (equal to the double result rounded to float32), and asserts both against the
 * figures the README states. Then the domain guard (NaN outside), and on x86-64 that the FMA
 * instruction and libm's fmaf give the same bits (the Cortex-M4's VFMA is that same IEEE-754
 * operation). Then hgdo_atan_unit (atan) on every float32 with |t| <= 1; a bound on
 * hgdo_atan2f_in_domain's error over its whole domain (x > 0, finite y) from a sweep of every
 * rounded quotient; atan2 on 2.1e8 sampled pairs, all against double-precision atan/atan2; and
 * the libm fallback of hgdo_atan2f_positive_x outside its domain.
 *
 * The sweep is split over two threads; x86-64 hosts with FMA run it with the instruction
 * (function multiversioning), others through libm's fmaf (slower, same bits).
 */
#define _GNU_SOURCE
#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "hgdo_internal.h"

/* The stated accuracy (README "Testing"): maximum error in ulp over the whole domain, and the
   smallest fraction of correctly rounded results over |x| >= pi/4, where the reduction is
   active (below pi/4 almost every float is tiny and trivially correct). Both are the measured
   figures of this exhaustive sweep, rounded up: the sweep is deterministic. */
#define STATED_MAX_ULP_SIN 0.65
#define STATED_MAX_ULP_COS 0.88
#define STATED_MIN_CORRECT_REDUCED 0.986

typedef struct {
    double max_ulp;
    float max_at;
    uint64_t correct, count;                  /* whole domain */
    uint64_t correct_reduced, count_reduced;  /* |x| >= pi/4 */
} err_stats_t;

typedef struct {
    uint32_t first_bits, last_bits, stride_chunks, chunk;
    err_stats_t sin, cos;
} sweep_job_t;

static float from_bits(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* 1/ulp of a float32 in the binade of the exact value y, 2^(23 - e) with e >= -126, built
   from the bits of y (a power of 2, so err * inverse is exact; no frexp call in the sweep) */
static double inverse_ulp_of(double y)
{
    uint64_t bits;
    memcpy(&bits, &y, sizeof bits);
    int64_t binade = (int64_t)((bits >> 52) & 0x7ffu) - 1023;
    if (binade < -126) {
        binade = -126;
    }
    uint64_t inv_bits = (uint64_t)(23 - binade + 1023) << 52;
    double inv;
    memcpy(&inv, &inv_bits, sizeof inv);
    return inv;
}

static inline void account(err_stats_t *st, float got, double want, float x, int reduced)
{
    double err = fabs((double)got - want) * inverse_ulp_of(want);
    int correct = (got == (float)want);
    if (!(err <= st->max_ulp)) { /* NaN counts as the worst */
        st->max_ulp = isnan(err) ? (double)INFINITY : err;
        st->max_at = x;
    }
    st->correct += (uint64_t)correct;
    st->count++;
    st->correct_reduced += (uint64_t)(correct & reduced);
    st->count_reduced += (uint64_t)reduced;
}

/* hgdo_sincosf on a block of arguments: the plain build (libm fmaf on x86-64 without -mfma)
   and, where the CPU has them, AVX2 + FMA with the loop vectorized (8 arguments per
   instruction: float32 ops that produce subnormals are slow on x86, per instruction). Both
   are the same IEEE-754 single-rounding operations; fma_instruction_and_libm_agree checks it. */
#define BLOCK 1024

typedef void (*sincos_block_fn)(const float *x, float *s, float *c);

static void sincos_block_plain(const float *x, float *s, float *c)
{
    for (int i = 0; i < BLOCK; i++) {
        hgdo_sincosf(x[i], &s[i], &c[i]);
    }
}

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define HAVE_FMA_VARIANT 1
__attribute__((target("avx2,fma"), optimize("O3"))) static void
sincos_block_fma(const float *x, float *s, float *c)
{
    for (int i = 0; i < BLOCK; i++) {
        hgdo_sincosf(x[i], &s[i], &c[i]);
    }
}

static int use_fma_instruction(void)
{
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#else
#define HAVE_FMA_VARIANT 0
static int use_fma_instruction(void)
{
    return 0;
}
#endif

static sincos_block_fn sweep_kernel(void)
{
#if HAVE_FMA_VARIANT
    if (use_fma_instruction()) {
        return sincos_block_fma;
    }
#endif
    return sincos_block_plain;
}

static void *sweep_thread(void *arg)
{
    sweep_job_t *job = (sweep_job_t *)arg;
    sincos_block_fn kernel = sweep_kernel();
    float x[BLOCK], xn[BLOCK], s[BLOCK], c[BLOCK], sn[BLOCK], cn[BLOCK];
    const uint64_t chunk_len = 1u << 16;
    for (uint64_t start = (uint64_t)job->first_bits + (uint64_t)job->chunk * chunk_len;
         start <= job->last_bits; start += (uint64_t)job->stride_chunks * chunk_len) {
        uint64_t end = start + chunk_len - 1u;
        if (end > job->last_bits) {
            end = job->last_bits;
        }
        for (uint64_t block = start; block <= end; block += BLOCK) {
            int n = (end - block + 1u < BLOCK) ? (int)(end - block + 1u) : BLOCK;
            for (int i = 0; i < BLOCK; i++) { /* a short last block repeats its last x */
                x[i] = from_bits((uint32_t)(block + (uint64_t)(i < n ? i : n - 1)));
                xn[i] = -x[i];
            }
            kernel(x, s, c);
            kernel(xn, sn, cn);
            for (int i = 0; i < n; i++) {
                double s_ref, c_ref;
                sincos((double)x[i], &s_ref, &c_ref);
                int reduced = x[i] >= 0.78539816f;
                account(&job->sin, s[i], s_ref, x[i], reduced);
                account(&job->cos, c[i], c_ref, x[i], reduced);
                account(&job->sin, sn[i], -s_ref, xn[i], reduced);
                account(&job->cos, cn[i], c_ref, xn[i], reduced);
            }
        }
    }
    return NULL;
}

static void merge(err_stats_t *into, const err_stats_t *from)
{
    if (from->max_ulp > into->max_ulp) {
        into->max_ulp = from->max_ulp;
        into->max_at = from->max_at;
    }
    into->correct += from->correct;
    into->count += from->count;
    into->correct_reduced += from->correct_reduced;
    into->count_reduced += from->count_reduced;
}

static void report(const char *name, const err_stats_t *st, double stated_max_ulp)
{
    printf("%s: %llu arguments, max error %.4f ulp at x = %.9g (0x%08x); correctly rounded "
           "%.6f overall, %.6f of %llu with |x| >= pi/4\n",
           name, (unsigned long long)st->count, st->max_ulp, (double)st->max_at,
           (unsigned)hgdo_float_bits(st->max_at), (double)st->correct / (double)st->count,
           (double)st->correct_reduced / (double)st->count_reduced,
           (unsigned long long)st->count_reduced);
    CHECK(st->max_ulp <= stated_max_ulp);
    CHECK((double)st->correct_reduced >= STATED_MIN_CORRECT_REDUCED * (double)st->count_reduced);
}

static uint32_t sweep_first_bits = 0u, sweep_last_bits = 0u;

static void exhaustive_sweep_of_the_domain(void)
{
    enum { N_THREADS = 2 };
    sweep_job_t jobs[N_THREADS];
    pthread_t threads[N_THREADS];
    memset(jobs, 0, sizeof jobs);
    for (uint32_t t = 0; t < N_THREADS; t++) {
        jobs[t].first_bits = sweep_first_bits; /* +0 (and -0 through the sign loop) */
        jobs[t].last_bits = sweep_last_bits;
        jobs[t].stride_chunks = N_THREADS;
        jobs[t].chunk = t;
        CHECK(pthread_create(&threads[t], NULL, sweep_thread, &jobs[t]) == 0);
    }
    err_stats_t sin_all = {0}, cos_all = {0};
    for (uint32_t t = 0; t < N_THREADS; t++) {
        CHECK(pthread_join(threads[t], NULL) == 0);
        merge(&sin_all, &jobs[t].sin);
        merge(&cos_all, &jobs[t].cos);
    }
    printf("sweep with %s\n", use_fma_instruction() ? "AVX2 + FMA" : "the plain build");
    /* every float32 with |x| <= 128, each sign: bits 0 .. bits(128) */
    CHECK(sin_all.count == 2ull * ((uint64_t)sweep_last_bits - sweep_first_bits + 1u));
    report("sin", &sin_all, STATED_MAX_ULP_SIN);
    report("cos", &cos_all, STATED_MAX_ULP_COS);
}

static void outside_the_domain_is_nan(void)
{
    const float bad[] = {nextafterf(HGDO_SINCOS_MAX_RAD, INFINITY), 200.0f, 1.0e6f, 3.0e38f,
                         INFINITY, NAN};
    for (unsigned i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        for (int sign = -1; sign <= 1; sign += 2) {
            float s = 0.0f, c = 0.0f;
            hgdo_sincosf((float)sign * bad[i], &s, &c);
            CHECK(isnan(s) && isnan(c));
        }
    }
    float s, c;
    hgdo_sincosf(HGDO_SINCOS_MAX_RAD, &s, &c); /* the bound itself is inside */
    CHECK(fabs((double)s - sin(128.0)) < 1e-7 && fabs((double)c - cos(128.0)) < 1e-7);
}

/* The public entry points that take an unchecked angle keep the domain: NaN, never a wrong
   number, beyond +-128 rad; inside it they match double-precision H(eta) to float rounding. */
static void public_entry_points_enforce_the_domain(void)
{
    const float gyro[3] = {0.3f, -0.2f, 0.1f};
    float eta_dot[3];
    const float inside[3] = {0.4f, -0.3f, 2.0f};
    hgdo_euler_rates(inside, gyro, eta_dot);
    double yaw_rate = (sin(0.4) * -0.2 + cos(0.4) * 0.1) / cos(-0.3);
    CHECK(fabs((double)eta_dot[2] - yaw_rate) < 1e-6); /* a few float32 roundings of ~0.1 */
    const float outside[3] = {129.0f, -0.3f, 0.0f};
    hgdo_euler_rates(outside, gyro, eta_dot);
    CHECK(isnan(eta_dot[0]) && isnan(eta_dot[1]) && isnan(eta_dot[2]));

    hgdo_params_t p;
    hgdo_params_preset(&p, HGDO_PRESET_CRAZYFLIE);
    hgdo_controller_t c;
    CHECK(hgdo_init(&c, &p) == HGDO_OK);
    hgdo_measurement_t m;
    hgdo_setpoint_t sp;
    memset(&m, 0, sizeof m);
    memset(&sp, 0, sizeof sp);
    sp.mode = HGDO_MODE_POSITION;
    sp.position_m[0] = 0.5f; /* a tilt command, so both angles depend on the yaw */
    sp.position_m[1] = -0.3f;
    const float dhat[3] = {0.0f, 0.0f, 0.0f};
    hgdo_output_t out;
    sp.yaw_rad = 1.0f;
    hgdo_smc_position(&c, &m, &sp, dhat, &out);
    CHECK(isfinite(out.eta_cmd_rad[0]) && isfinite(out.eta_cmd_rad[1]));
    CHECK(out.eta_cmd_rad[0] != 0.0f && out.eta_cmd_rad[1] != 0.0f);
    sp.yaw_rad = 129.0f;
    hgdo_smc_position(&c, &m, &sp, dhat, &out);
    CHECK(isnan(out.eta_cmd_rad[0]) && isnan(out.eta_cmd_rad[1]));
}

/* x86-64: the vectorized FMA-instruction kernel of the sweep and the plain build (libm's fmaf,
   the library's path without -mfma) return the same bits on every 251st float32 of the
   domain, both signs. */
static void fma_instruction_and_libm_agree(void)
{
#if HAVE_FMA_VARIANT
    if (!use_fma_instruction()) {
        printf("no AVX2/FMA on this host: identity check skipped\n");
        return;
    }
    uint64_t differ = 0, n = 0;
    float x[BLOCK], s1[BLOCK], c1[BLOCK], s2[BLOCK], c2[BLOCK];
    const uint32_t last = hgdo_float_bits(HGDO_SINCOS_MAX_RAD);
    for (uint64_t u = 0; u <= last; u += 251u * BLOCK / 2u) {
        for (int i = 0; i < BLOCK; i++) {
            uint64_t v = u + 251u * (uint64_t)(i / 2);
            x[i] = from_bits((uint32_t)(v <= last ? v : last) | ((uint32_t)(i & 1) << 31));
        }
        sincos_block_plain(x, s1, c1);
        sincos_block_fma(x, s2, c2);
        for (int i = 0; i < BLOCK; i++) {
            differ += (hgdo_float_bits(s1[i]) != hgdo_float_bits(s2[i])) +
                      (hgdo_float_bits(c1[i]) != hgdo_float_bits(c2[i]));
        }
        n += BLOCK;
    }
    printf("libm fmaf vs vectorized FMA instruction: %llu of %llu arguments differ\n",
           (unsigned long long)differ, (unsigned long long)n);
    CHECK(differ == 0u);
#endif
}

/* Checks over [first, last] of the non-negative float32 patterns, both signs: the k = 0 fast
   path of hgdo_sincosf_in_domain (hgdo_sincos_k0, uncompensated) against the general path
   (hgdo_sincosf_reduce, compensated) wherever the fast path is taken, their distance in ulp;
   and hgdo_wrap_pi's early return against its general formula, bit for bit. Vectorized with
   the FMA instruction where the sweep is (same bits as libm's fmaf:
   fma_instruction_and_libm_agree). */
typedef struct {
    uint64_t taken, differ;
    uint32_t max_apart; /* the largest distance in ulp seen (fast path vs general path) */
} identity_count_t;

/* How many float32 steps lie between a and b (same sign: both approximate one value). */
static uint32_t ulps_apart(float a, float b)
{
    uint32_t ua = hgdo_float_bits(a), ub = hgdo_float_bits(b);
    return (ua > ub) ? ua - ub : ub - ua;
}

#define IDENTITY_KERNELS(suffix, attrs)                                                        \
    attrs static void fast_path_block_##suffix(uint32_t first, identity_count_t *n)            \
    {                                                                                          \
        const uint32_t shift_bits = hgdo_float_bits(HGDO_ROUND_SHIFT_F);                       \
        for (uint32_t i = 0; i < 2u * BLOCK; i++) {                                            \
            float x = from_bits((first + (i >> 1)) | ((i & 1u) << 31));                        \
            float shifted = fmaf(x, HGDO_TWO_OVER_PI_F, HGDO_ROUND_SHIFT_F);                   \
            float s1, c1, s2, c2;                                                              \
            hgdo_sincos_k0(x, &s1, &c1);                                                       \
            hgdo_sincosf_reduce(x, shifted, &s2, &c2);                                         \
            uint32_t taken = hgdo_float_bits(shifted) == shift_bits;                           \
            uint32_t ds = ulps_apart(s1, s2), dc = ulps_apart(c1, c2);                         \
            n->taken += taken;                                                                 \
            n->differ += taken & ((ds | dc) != 0u);                                            \
            n->max_apart = (taken && ds > n->max_apart) ? ds : n->max_apart;                   \
            n->max_apart = (taken && dc > n->max_apart) ? dc : n->max_apart;                   \
        }                                                                                      \
    }                                                                                          \
    attrs static void wrap_block_##suffix(uint32_t first, identity_count_t *n)                 \
    {                                                                                          \
        for (uint32_t i = 0; i < 2u * BLOCK; i++) {                                            \
            float x = from_bits((first + (i >> 1)) | ((i & 1u) << 31));                        \
            float turns = x * HGDO_INV_TWO_PI_F;                                               \
            int32_t k = (int32_t)(turns + ((turns >= 0.0f) ? 0.5f : -0.5f));                   \
            float formula = x - (float)k * HGDO_TWO_PI_F;                                      \
            n->taken++;                                                                        \
            n->differ += hgdo_float_bits(hgdo_wrap_pi(x)) != hgdo_float_bits(formula);        \
        }                                                                                      \
    }

IDENTITY_KERNELS(plain, )
#if HAVE_FMA_VARIANT
IDENTITY_KERNELS(fma, __attribute__((target("avx2,fma"), optimize("O3"))))
#endif

typedef void (*identity_block_fn)(uint32_t first, identity_count_t *n);

/* The FMA-instruction kernel where one is built (x86-64 with GCC), else none. */
#if HAVE_FMA_VARIANT
#define FMA_KERNEL_OR_NONE(name) name##_fma
#else
#define FMA_KERNEL_OR_NONE(name) NULL
#endif

typedef struct {
    identity_block_fn kernel;
    uint32_t first_bits, last_bits, chunk, stride_chunks;
    identity_count_t n;
} identity_job_t;

static void *identity_thread(void *arg)
{
    identity_job_t *job = (identity_job_t *)arg;
    for (uint64_t u = job->first_bits + (uint64_t)job->chunk * BLOCK; u <= job->last_bits;
         u += (uint64_t)job->stride_chunks * BLOCK) {
        job->kernel((uint32_t)u, &job->n);
    }
    return NULL;
}

/* Blocks of BLOCK patterns from the sweep's first pattern to last_bits, or to the sweep's
   last if that is lower (rounded up to a block), on two threads. */
static identity_count_t identity_sweep(identity_block_fn plain, identity_block_fn fma,
                                       uint32_t last_bits)
{
    if (sweep_last_bits < last_bits) {
        last_bits = sweep_last_bits;
    }
    enum { N_THREADS = 2 };
    identity_block_fn kernel = plain;
#if HAVE_FMA_VARIANT
    if (use_fma_instruction()) {
        kernel = fma;
    }
#else
    (void)fma;
#endif
    identity_job_t jobs[N_THREADS];
    pthread_t threads[N_THREADS];
    identity_count_t n = {0, 0, 0u};
    for (uint32_t t = 0; t < N_THREADS; t++) {
        jobs[t] = (identity_job_t){kernel, sweep_first_bits, last_bits, t, N_THREADS, {0, 0, 0u}};
        CHECK(pthread_create(&threads[t], NULL, identity_thread, &jobs[t]) == 0);
    }
    for (uint32_t t = 0; t < N_THREADS; t++) {
        CHECK(pthread_join(threads[t], NULL) == 0);
        n.taken += jobs[t].n.taken;
        n.differ += jobs[t].n.differ;
        n.max_apart = (jobs[t].n.max_apart > n.max_apart) ? jobs[t].n.max_apart : n.max_apart;
    }
    return n;
}

/* The k = 0 path is the general path's polynomials without their compensation: taken for
   every |x| below pi/4, never more than one float32 step from the general path's result
   (each is within its stated bound of the exact value; one step apart is all the cheaper
   evaluation may cost). */
static void fast_path_within_one_step_of_the_general_path(void)
{
    /* k = 0 needs |x| < pi/4: every pattern up to 1.0 covers it */
    identity_count_t n = identity_sweep(fast_path_block_plain,
                                        FMA_KERNEL_OR_NONE(fast_path_block),
                                        hgdo_float_bits(1.0f));
    printf("k = 0 fast path: %llu arguments, %llu differ from the general path, at most %u "
           "float32 steps apart\n",
           (unsigned long long)n.taken, (unsigned long long)n.differ, (unsigned)n.max_apart);
    if (sweep_first_bits == 0u && sweep_last_bits >= hgdo_float_bits(1.0f)) {
        CHECK(n.taken > 2000000000ull); /* every float below pi/4 in magnitude, both signs */
    }
    CHECK(n.max_apart <= 1u);
}

/* The inner tick's entry (hgdo_sincosf_k0_first_within, as hgdo_trig_of_within calls it):
   the k = 0 path is the one hgdo_sincosf_in_domain takes up to HGDO_SINCOS_K0_MAX_RAD (the
   shifted sum is the shift at the bound, and |x| 2/pi grows with |x|), and the entry returns
   its bits without flagging the angle: on every 97th pattern up to 1.0 and on every pattern
   near the bound, both signs; NaN and an angle past the limit are flagged. */
static void k0_entry_equals_hgdo_sincosf_in_domain(void)
{
    const uint32_t shift_bits = hgdo_float_bits(HGDO_ROUND_SHIFT_F);
    for (int sign = 0; sign < 2; sign++) {
        float bound = sign ? -HGDO_SINCOS_K0_MAX_RAD : HGDO_SINCOS_K0_MAX_RAD;
        CHECK(hgdo_float_bits(fmaf(bound, HGDO_TWO_OVER_PI_F, HGDO_ROUND_SHIFT_F)) ==
              shift_bits);
    }
    const uint32_t edge = hgdo_float_bits(HGDO_SINCOS_K0_MAX_RAD);
    const float limit = 100.0f; /* hgdo_controller.c's HGDO_LIMIT_ANGLE_RAD */
    const uint32_t limit_bits = hgdo_magnitude_bits(limit);
    uint64_t n = 0, differ = 0;
    for (uint64_t u = 0; u <= hgdo_float_bits(1.0f); u++) {
        if (u % 97u != 0u && (u + 100000u < edge || u > edge + 100000u)) {
            continue;
        }
        for (uint32_t sign = 0; sign < 2u; sign++) {
            float x = from_bits((uint32_t)u | (sign << 31)), s1, c1, s2, c2;
            uint32_t beyond = 0u;
            hgdo_sincosf_k0_first_within(x, limit_bits, &beyond, &s1, &c1);
            hgdo_sincosf_in_domain(x, &s2, &c2);
            n++;
            differ += hgdo_float_bits(s1) != hgdo_float_bits(s2) ||
                      hgdo_float_bits(c1) != hgdo_float_bits(c2) || beyond != 0u;
        }
    }
    float s, c;
    uint32_t nan_beyond = 0u, past_limit = 0u;
    hgdo_sincosf_k0_first_within(NAN, limit_bits, &nan_beyond, &s, &c);
    float s_far, c_far;
    hgdo_sincosf_k0_first_within(nextafterf(limit, INFINITY), limit_bits,
                                 &past_limit, &s_far, &c_far);
    printf("k = 0 entry on the bit pattern: %llu of %llu arguments differ\n",
           (unsigned long long)differ, (unsigned long long)n);
    CHECK(differ == 0u && n > 20000000u && s != s && c != c);
    CHECK(nan_beyond == 1u && past_limit == 1u);
}

/* The inner tick's test of all three angles at once (hgdo_trig_all_k0, a bound on the sum of
   the squares): where it holds, every angle is within HGDO_SINCOS_K0_MAX_RAD and hgdo_trig_k0
   gives hgdo_trig_of_within's bits with cos(theta) >= 0.7: on 4e6 sampled triples below
   0.8 rad and one angle (the others 0) on every 256th pattern up to 1.0; the largest single
   angle it admits, from every pattern near sqrt(0.59375); NaN and Inf fail it. */
static void trig_all_k0_equals_trig_of_within(void)
{
    const uint32_t limit_bits = hgdo_magnitude_bits(100.0f);
    uint64_t admitted = 0, differ = 0, n = 0;
    uint32_t rng = 12345u;
    for (uint64_t k = 0; k < 4000000u + 3u * ((uint64_t)hgdo_float_bits(1.0f) + 1u) / 256u;
         k++) {
        float eta[3] = {0.0f, 0.0f, 0.0f};
        if (k < 4000000u) {
            for (int i = 0; i < 3; i++) {
                rng = rng * 1664525u + 1013904223u;
                eta[i] = ((float)(rng >> 8) * 0x1p-24f * 1.6f - 0.8f);
            }
        } else {
            const uint64_t j = k - 4000000u;
            /* one angle on every 256th pattern up to 1.0, the others 0 */
            eta[j % 3u] = from_bits((uint32_t)((j / 3u) * 256u));
        }
        n++;
        if (!hgdo_trig_all_k0(eta)) {
            continue;
        }
        admitted++;
        hgdo_trig_t fast, general;
        hgdo_trig_k0(eta, &fast);
        const int within = hgdo_trig_of_within(eta, limit_bits, &general);
        differ += !within || memcmp(&fast, &general, sizeof fast) != 0 ||
                  !(fast.cth >= 0.7f);
        for (int i = 0; i < 3; i++) {
            differ += !(fabsf(eta[i]) <= HGDO_SINCOS_K0_MAX_RAD);
        }
    }
    /* the largest single angle admitted, from every pattern near the bound */
    float largest = 0.0f;
    const uint32_t root = hgdo_float_bits(0.7705517f); /* sqrt(0.59375) */
    for (uint32_t u = root - 65536u; u <= root + 65536u; u++) {
        for (int i = 0; i < 3; i++) {
            float eta[3] = {0.0f, 0.0f, 0.0f};
            eta[i] = from_bits(u);
            if (hgdo_trig_all_k0(eta)) {
                largest = fmaxf(largest, eta[i]);
            }
        }
    }
    const float bad[3][3] = {{NAN, 0.0f, 0.0f}, {0.0f, INFINITY, 0.0f}, {0.0f, 0.0f, -NAN}};
    for (int i = 0; i < 3; i++) {
        CHECK(!hgdo_trig_all_k0(bad[i]));
    }
    printf("all three angles on the k = 0 path: %llu of %llu admitted, %llu differ; largest "
           "single angle %.9g\n", (unsigned long long)admitted, (unsigned long long)n,
           (unsigned long long)differ, (double)largest);
    CHECK(differ == 0u && admitted > 1000000u);
    CHECK(largest > 0.77f && largest <= HGDO_SINCOS_K0_MAX_RAD);
}

static void wrap_fast_path_equals_the_formula(void)
{
    /* |x| <= 8 rad: the early return (below 3.1416 rad), its edge and the general path */
    identity_count_t n = identity_sweep(wrap_block_plain,
                                        FMA_KERNEL_OR_NONE(wrap_block),
                                        hgdo_float_bits(8.0f));
    printf("hgdo_wrap_pi: %llu of %llu arguments differ from the formula\n",
           (unsigned long long)n.differ, (unsigned long long)n.taken);
    CHECK(n.differ == 0u);
    /* the early return's bound on x is the one on the turns: HGDO_WRAP_FAST_MAX_RAD_F's turns
       reach HGDO_WRAP_FAST_TURNS_F, the float below stays under it */
    const float bound = HGDO_WRAP_FAST_MAX_RAD_F;
    const float below = from_bits(hgdo_float_bits(bound) - 1u);
    CHECK(bound * HGDO_INV_TWO_PI_F >= HGDO_WRAP_FAST_TURNS_F);
    CHECK(below * HGDO_INV_TWO_PI_F < HGDO_WRAP_FAST_TURNS_F);
}

/* ---- atan and atan2 (hgdo_atan_unit, hgdo_atan2f_in_domain) ---- */

/* The stated accuracy (README "Testing"): the measured maxima of the sweeps below, rounded up. */
#define STATED_MAX_ULP_ATAN 0.84
#define STATED_MAX_ULP_ATAN2 1.52

#define ATAN_KERNELS(suffix, attrs)                                                            \
    attrs static void atan_block_##suffix(const float *t, float *out)                          \
    {                                                                                          \
        for (int i = 0; i < BLOCK; i++) {                                                      \
            out[i] = hgdo_atan_unit(t[i]);                                                     \
        }                                                                                      \
    }                                                                                          \
    attrs static void atan2_block_##suffix(const float *y, float x, float *out)                \
    {                                                                                          \
        for (int i = 0; i < BLOCK; i++) {                                                      \
            out[i] = hgdo_atan2f_in_domain(y[i], x);                                           \
        }                                                                                      \
    }

ATAN_KERNELS(plain, )
#if HAVE_FMA_VARIANT
ATAN_KERNELS(fma, __attribute__((target("avx2,fma"), optimize("O3"))))
#endif

/* atan2(y, t) with the quotient t / y exact for |y| = 1: the |y| > x branch at every t */
#define ATAN2_OVER_UNIT_Y(suffix, attrs)                                                       \
    attrs static void atan2_unit_y_block_##suffix(float y, const float *t, float *out)         \
    {                                                                                          \
        for (int i = 0; i < BLOCK; i++) {                                                      \
            out[i] = hgdo_atan2f_in_domain(y, t[i]);                                           \
        }                                                                                      \
    }

ATAN2_OVER_UNIT_Y(plain, )
#if HAVE_FMA_VARIANT
ATAN2_OVER_UNIT_Y(fma, __attribute__((target("avx2,fma"), optimize("O3"))))
#endif

typedef struct {
    uint32_t first_bits, last_bits, stride, chunk, n_threads;
    float x;           /* atan2's x; 0: the atan kernel */
    err_stats_t err;
} atan_job_t;

/* Every stride-th pattern of [first, last] (both signs), chunked over the threads. */
static void *atan_thread(void *arg)
{
    atan_job_t *job = (atan_job_t *)arg;
    void (*unit)(const float *, float *) = atan_block_plain;
    void (*two)(const float *, float, float *) = atan2_block_plain;
#if HAVE_FMA_VARIANT
    if (use_fma_instruction()) {
        unit = atan_block_fma;
        two = atan2_block_fma;
    }
#endif
    float in[BLOCK], out[BLOCK];
    const uint64_t step = (uint64_t)job->stride * BLOCK / 2u;
    for (uint64_t u = job->first_bits + (uint64_t)job->chunk * step; u <= job->last_bits;
         u += (uint64_t)job->n_threads * step) {
        for (int i = 0; i < BLOCK; i++) {
            uint64_t v = u + (uint64_t)job->stride * (uint64_t)(i / 2);
            in[i] = from_bits((uint32_t)(v <= job->last_bits ? v : job->last_bits) |
                              ((uint32_t)(i & 1) << 31));
        }
        if (job->x > 0.0f) {
            two(in, job->x, out);
        } else {
            unit(in, out);
        }
        for (int i = 0; i < BLOCK; i++) {
            double want = (job->x > 0.0f) ? atan2((double)in[i], (double)job->x)
                                          : atan((double)in[i]);
            account(&job->err, out[i], want, in[i], 0);
        }
    }
    return NULL;
}

static err_stats_t atan_sweep(float x, uint32_t first_bits, uint32_t last_bits, uint32_t stride)
{
    enum { N_THREADS = 2 };
    atan_job_t jobs[N_THREADS];
    pthread_t threads[N_THREADS];
    err_stats_t all;
    memset(&all, 0, sizeof all);
    for (uint32_t t = 0; t < N_THREADS; t++) {
        memset(&jobs[t], 0, sizeof jobs[t]);
        jobs[t].first_bits = first_bits;
        jobs[t].last_bits = last_bits;
        jobs[t].stride = stride;
        jobs[t].chunk = t;
        jobs[t].n_threads = N_THREADS;
        jobs[t].x = x;
        CHECK(pthread_create(&threads[t], NULL, atan_thread, &jobs[t]) == 0);
    }
    for (uint32_t t = 0; t < N_THREADS; t++) {
        CHECK(pthread_join(threads[t], NULL) == 0);
        merge(&all, &jobs[t].err);
    }
    return all;
}

/* atan(t) on every float32 with |t| <= 1 (within the sweep's range), both signs. */
static void atan_kernel_on_every_float(void)
{
    uint32_t last = hgdo_float_bits(1.0f);
    if (sweep_last_bits < last) {
        last = sweep_last_bits;
    }
    err_stats_t st = atan_sweep(0.0f, sweep_first_bits, last, 1u);
    printf("atan kernel: %llu arguments (|t| <= 1), max error %.4f ulp at t = %.9g; correctly "
           "rounded %.6f\n", (unsigned long long)st.count, st.max_ulp, (double)st.max_at,
           (double)st.correct / (double)st.count);
    CHECK(st.max_ulp <= STATED_MAX_ULP_ATAN);
}

/* atan2(y, x), x > 0: every 31st float32 y (every finite y up to FLT_MAX, both signs) for
   x = 9.81 (u_z at hover), and every 4099th for 64 x spread over [0.01, 50] (uz_min's range to
   the largest u_z) and for the binade edges of x. */
static void atan2_positive_x(void)
{
    const uint32_t finite_last = 0x7f7fffffu;
    err_stats_t all, st = atan_sweep(9.81f, 0u, finite_last, 31u);
    printf("atan2(y, 9.81): %llu y, max error %.4f ulp at y = %.9g\n",
           (unsigned long long)st.count, st.max_ulp, (double)st.max_at);
    all = st;
    float xs[72];
    int n = 0;
    for (int i = 0; i < 64; i++) {
        xs[n++] = 0.01f * powf(5000.0f, (float)i / 63.0f); /* 0.01 .. 50, log-spaced */
    }
    const float edges[] = {1.0f, 0x1.fffffep-1f, 2.0f, 0x1.fffffep0f, 0x1p-126f, 0x1p100f,
                           3.0e38f, 1.0e-30f};
    for (int i = 0; i < 8; i++) {
        xs[n++] = edges[i];
    }
    for (int i = 0; i < n; i++) {
        st = atan_sweep(xs[i], 0u, finite_last, 4099u);
        merge(&all, &st);
    }
    printf("atan2(y, x > 0): %llu pairs, max error %.4f ulp at y = %.9g\n",
           (unsigned long long)all.count, all.max_ulp, (double)all.max_at);
    CHECK(all.max_ulp <= STATED_MAX_ULP_ATAN2);
}

/*
 * A bound on atan2's error over its WHOLE domain (every finite y, every 0 < x < Inf), from a
 * sweep over one variable. hgdo_atan2f_in_domain's result depends on (y, x) only through the
 * branch, the sign of y and the rounded quotient q:
 *   |y| <= x: atan_unit(q), q = fl(y/x) in [-1, 1];
 *   |y| >  x: sign(y) pi/2_hi + (sign(y) pi/2_lo - atan_unit(q)), q = fl(x/y), 0 <= |q| < 1
 *             (q = 1 would need x/y >= 1 - 2^-25 with x < |y|: no such floats).
 * Rounding to nearest puts the exact quotient u in q's rounding interval [q-, q+] (the
 * midpoints to its neighbours, ends included for ties). The exact atan2(y, x) is then atan(u)
 * or sign(y) pi/2 - atan(u), monotonic in u, so its distance to the computed value is largest
 * at an end of the interval. Hence, for every float q:
 *   error <= max over the two ends of |computed(q) - exact(end)|, in ulp of the smaller end,
 * and the maximum over every q bounds every (y, x) pair. The computed values come from the
 * code itself: atan_unit(q), and the second branch as hgdo_atan2f_in_domain(+-1, |q|), whose
 * quotient |q|/1 is exact. The double-precision references add < 1e-8 ulp.
 */
#define STATED_BOUND_ULP_ATAN2 1.67 /* the sweep's bound, 1.6667, rounded up */

typedef struct {
    uint32_t first_bits, last_bits, chunk, n_threads;
    double bound_ulp; /* the largest interval error seen */
    float bound_at;   /* its q */
    uint64_t count;   /* quotients q >= 0 swept (each with both signs and both branches) */
} atan2_bound_job_t;

static void note_bound(atan2_bound_job_t *job, float got, double end_a, double end_b, float q)
{
    double small = (fabs(end_a) < fabs(end_b)) ? end_a : end_b;
    double err = fmax(fabs((double)got - end_a), fabs((double)got - end_b)) * inverse_ulp_of(small);
    if (!(err <= job->bound_ulp)) { /* NaN counts as the worst */
        job->bound_ulp = isnan(err) ? (double)INFINITY : err;
        job->bound_at = q;
    }
}

static void *atan2_bound_thread(void *arg)
{
    atan2_bound_job_t *job = (atan2_bound_job_t *)arg;
    void (*unit)(const float *, float *) = atan_block_plain;
    void (*over_unit_y)(float, const float *, float *) = atan2_unit_y_block_plain;
#if HAVE_FMA_VARIANT
    if (use_fma_instruction()) {
        unit = atan_block_fma;
        over_unit_y = atan2_unit_y_block_fma;
    }
#endif
    float q[BLOCK], qn[BLOCK], a1[BLOCK], a1n[BLOCK], a2[BLOCK], a2n[BLOCK];
    const uint64_t step = BLOCK;
    for (uint64_t u = job->first_bits + (uint64_t)job->chunk * step; u <= job->last_bits;
         u += (uint64_t)job->n_threads * step) {
        int n = (job->last_bits - u + 1u < BLOCK) ? (int)(job->last_bits - u + 1u) : BLOCK;
        for (int i = 0; i < BLOCK; i++) { /* a short last block repeats its last q */
            q[i] = from_bits((uint32_t)(u + (uint64_t)(i < n ? i : n - 1)));
            qn[i] = -q[i];
        }
        unit(q, a1);
        unit(qn, a1n);
        over_unit_y(1.0f, q, a2);
        over_unit_y(-1.0f, q, a2n);
        for (int i = 0; i < n; i++) {
            uint32_t bits = hgdo_float_bits(q[i]);
            /* q's rounding interval [lo, hi] (q >= 0; -q's is its mirror image) */
            double lo = (bits == 0u) ? -0x1p-150 : 0.5 * ((double)from_bits(bits - 1u) + (double)q[i]);
            double hi = 0.5 * ((double)from_bits(bits + 1u) + (double)q[i]);
            double at_lo = atan(lo), at_hi = atan(hi);
            note_bound(job, a1[i], at_lo, at_hi, q[i]);    /* |y| <= x, y >= 0 */
            note_bound(job, a1n[i], -at_lo, -at_hi, qn[i]); /* |y| <= x, y < 0 */
            if (q[i] < 1.0f) {
                /* |y| > x: q = x/y has y's sign; the exact u lies in [max(lo, 0), hi] */
                double lo2 = fmax(lo, 0.0), at_lo2 = atan(lo2);
                if (bits == 0u) { /* x/y underflowed: no (1, x > 0) pair has q = 0 */
                    a2[i] = hgdo_atan2f_in_domain(FLT_MAX, 0x1p-149f);
                    a2n[i] = hgdo_atan2f_in_domain(-FLT_MAX, 0x1p-149f);
                }
                note_bound(job, a2[i], M_PI_2 - at_lo2, M_PI_2 - at_hi, q[i]);
                note_bound(job, a2n[i], -(M_PI_2 - at_lo2), -(M_PI_2 - at_hi), qn[i]);
            }
            job->count++;
        }
    }
    return NULL;
}

static void atan2_whole_domain_bound(void)
{
    enum { N_THREADS = 2 };
    uint32_t last = hgdo_float_bits(1.0f);
    if (sweep_last_bits < last) {
        last = sweep_last_bits;
    }
    atan2_bound_job_t jobs[N_THREADS];
    pthread_t threads[N_THREADS];
    for (uint32_t t = 0; t < N_THREADS; t++) {
        jobs[t] = (atan2_bound_job_t){sweep_first_bits, last, t, N_THREADS, 0.0, 0.0f, 0u};
        CHECK(pthread_create(&threads[t], NULL, atan2_bound_thread, &jobs[t]) == 0);
    }
    double bound = 0.0;
    float at = 0.0f;
    uint64_t count = 0u;
    for (uint32_t t = 0; t < N_THREADS; t++) {
        CHECK(pthread_join(threads[t], NULL) == 0);
        if (jobs[t].bound_ulp > bound) {
            bound = jobs[t].bound_ulp;
            at = jobs[t].bound_at;
        }
        count += jobs[t].count;
    }
    printf("atan2 over its whole domain (x > 0, finite y): every quotient |q| <= 1 (%llu, both "
           "signs, both branches): error at most %.4f ulp (worst interval at q = %.9g)\n",
           (unsigned long long)count, bound, (double)at);
    CHECK(count == (uint64_t)last - sweep_first_bits + 1u);
    CHECK(bound <= STATED_BOUND_ULP_ATAN2);
}

/* Outside its domain hgdo_atan2f_positive_x is libm's atan2f, bit for bit. */
static void atan2_outside_the_domain_is_libm(void)
{
    const float xs[] = {0.0f, -0.0f, -1.0f, -9.81f, INFINITY, -INFINITY, NAN, 1.0f, 9.81f};
    const float ys[] = {0.0f, -0.0f, 1.0f, -1.0f, INFINITY, -INFINITY, NAN, 1e-30f, 3e38f};
    for (int i = 0; i < 9; i++) {
        for (int j = 0; j < 9; j++) {
            float x = xs[i], y = ys[j];
            int in_domain = x > 0.0f && x < INFINITY && fabsf(y) < INFINITY;
            float got = hgdo_atan2f_positive_x(y, x);
            float want = in_domain ? hgdo_atan2f_in_domain(y, x) : atan2f(y, x);
            CHECK(hgdo_float_bits(got) == hgdo_float_bits(want) || (isnan(got) && isnan(want)));
        }
    }
}

/* No arguments: the whole domain. "test_fastmath FIRST LAST" (float32 bit patterns, hex)
   sweeps that range only, for development; the stated figures hold for the whole domain. */
int main(int argc, char **argv)
{
    sweep_last_bits = hgdo_float_bits(HGDO_SINCOS_MAX_RAD);
    if (argc == 3) {
        sweep_first_bits = (uint32_t)strtoul(argv[1], NULL, 16);
        sweep_last_bits = (uint32_t)strtoul(argv[2], NULL, 16);
    }
    RUN_TEST(outside_the_domain_is_nan);
    RUN_TEST(public_entry_points_enforce_the_domain);
    RUN_TEST(fma_instruction_and_libm_agree);
    RUN_TEST(fast_path_within_one_step_of_the_general_path);
    RUN_TEST(k0_entry_equals_hgdo_sincosf_in_domain);
    RUN_TEST(trig_all_k0_equals_trig_of_within);
    RUN_TEST(wrap_fast_path_equals_the_formula);
    RUN_TEST(exhaustive_sweep_of_the_domain);
    RUN_TEST(atan_kernel_on_every_float);
    RUN_TEST(atan2_whole_domain_bound);
    RUN_TEST(atan2_outside_the_domain_is_libm);
    if (argc != 3) { /* the 2-D sample: whole range only */
        RUN_TEST(atan2_positive_x);
    }
    return check_summary();
}
