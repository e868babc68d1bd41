/*
 * bench_step.c - host cost of the controller, per tick kind and per module, over the recorded
 * input stream bench/flight_inputs.bin (a 9 s lemniscate flight, see bench/make_inputs.py).
 *
 * Cases (each with at least --samples timings, 1e5 by default):
 *   full      hgdo_step on a tick where the outer loop, the inner loop and the mixer run
 *   inner     hgdo_step on an inner-only tick (attitude loop + mixer)
 *   skipped   hgdo_step on a tick where no loop runs (input check, hold the motors)
 *   observer  hgdo_observer_update alone (attitude observer, inner dt, recorded x4 and w2)
 *   smc_pos   hgdo_smc_position alone (SMC1, tilt cone, angle extraction)
 *   smc_att   hgdo_euler_rates + hgdo_smc_attitude (SMC2 and the x4 it needs)
 *   ref       hgdo_ref_step alone (the reference filter)
 *   mixer     the variant's mixer alone (hgdo_mix_x, hgdo_mix_plus, ...)
 *
 * Method. The stream is replayed from a fresh hgdo_init as often as needed. Steps are timed
 * one call at a time with CLOCK_MONOTONIC; the timer's own cost (the median of as many empty
 * timings) is subtracted from every sample and printed. Modules cost about as much as the
 * timer, so they are timed in blocks of 64 consecutive calls on consecutive recorded inputs,
 * and a sample is the block time / 64. "mean" of the 1 kHz row is an untimed replay of the
 * whole stream divided by its ticks. Host timings are noisy (shared machine, frequency
 * scaling): read the median and the minimum, and never gate on them.
 *
 * Usage: bench_step [--inputs FILE] [--samples N] [--observer K] [--mixer K] [--outer-hz HZ]
 *                   [--json]
 * Speed is measured here, in C, never in a timed test (a cffi call alone costs more).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hgdo.h"

#ifndef HGDO_BENCH_INPUTS
#define HGDO_BENCH_INPUTS "bench/flight_inputs.bin"
#endif
#ifndef HGDO_BENCH_OPT
#define HGDO_BENCH_OPT "?"
#endif
#ifndef HGDO_BENCH_FLAGS
#define HGDO_BENCH_FLAGS "?"
#endif

enum { BLOCK = 64, N_STEP_CASES = 3, N_CASES = 8 };

static const char *const case_names[N_CASES] = {"full", "inner", "skipped", "observer",
                                                "smc_pos", "smc_att", "ref", "mixer"};
static const char *const case_text[N_CASES] = {
    "full tick (outer + inner + mixer)", "inner-only tick", "skipped tick",
    "observer alone (HGDO2 update)", "SMC position loop alone", "SMC attitude loop + H(eta)",
    "reference filter alone", "mixer alone"};

typedef struct {
    double *v;
    size_t n, cap;
} samples_t;

static void push(samples_t *s, double x)
{
    if (s->n == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 4096;
        s->v = realloc(s->v, s->cap * sizeof(double));
        if (s->v == NULL) {
            fprintf(stderr, "out of memory\n");
            exit(2);
        }
    }
    s->v[s->n++] = x;
}

static int compare_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double pct(const samples_t *s, double q)
{
    size_t i = (size_t)(q * (double)(s->n - 1u));
    return s->v[i];
}

static inline double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* Keeps the compiler from dropping a result. */
static volatile float sink;

static int load_inputs(const char *path, hgdo_measurement_t **meas, hgdo_setpoint_t **sps,
                       uint32_t *n)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        fprintf(stderr, "cannot open %s (run bench/make_inputs.py)\n", path);
        return -1;
    }
    unsigned char head[16];
    if (fread(head, 1, sizeof head, f) != sizeof head || memcmp(head, "HGDOIN01", 8) != 0) {
        fprintf(stderr, "%s: not an hgdo input stream\n", path);
        fclose(f);
        return -1;
    }
    uint32_t count = (uint32_t)head[8] | (uint32_t)head[9] << 8 | (uint32_t)head[10] << 16 |
                     (uint32_t)head[11] << 24;
    unsigned msize = head[12] | head[13] << 8, ssize = head[14] | head[15] << 8;
    if (msize != sizeof(hgdo_measurement_t) || ssize != sizeof(hgdo_setpoint_t) || count == 0) {
        fprintf(stderr, "%s: record sizes %u/%u do not match this build\n", path, msize, ssize);
        fclose(f);
        return -1;
    }
    *meas = malloc(count * sizeof(hgdo_measurement_t));
    *sps = malloc(count * sizeof(hgdo_setpoint_t));
    int ok = *meas && *sps && fread(*meas, msize, count, f) == count &&
             fread(*sps, ssize, count, f) == count;
    fclose(f);
    if (!ok) {
        fprintf(stderr, "%s: truncated\n", path);
        return -1;
    }
    *n = count;
    return 0;
}

/* Module inputs recorded from one replay of the stream through the whole controller. */
typedef struct {
    float x4[3], w2[3], eta[3], gyro[3], cmd[3];
    float ref[3], ref_dot[3], ref_ddot[3], dhat2[3];
    float thrust_cmd, torque_cmd[3];
} inner_in_t;

typedef struct {
    uint32_t tick;
    float dhat1[3];
} outer_in_t;

int main(int argc, char **argv)
{
    const char *path = HGDO_BENCH_INPUTS;
    long samples_wanted = 100000;
    int observer = -1, mixer = -1, outer_hz = -1, json = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--inputs") && i + 1 < argc) {
            path = argv[++i];
        } else if (!strcmp(argv[i], "--samples") && i + 1 < argc) {
            samples_wanted = atol(argv[++i]);
        } else if (!strcmp(argv[i], "--observer") && i + 1 < argc) {
            observer = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--mixer") && i + 1 < argc) {
            mixer = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--outer-hz") && i + 1 < argc) {
            outer_hz = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--json")) {
            json = 1;
        } else {
            fprintf(stderr, "usage: %s [--inputs FILE] [--samples N] [--observer K] "
                            "[--mixer K] [--outer-hz HZ] [--json]\n", argv[0]);
            return 2;
        }
    }
    hgdo_measurement_t *meas;
    hgdo_setpoint_t *sps;
    uint32_t n;
    if (load_inputs(path, &meas, &sps, &n) != 0) {
        return 2;
    }

    hgdo_params_t p;
    hgdo_params_preset(&p, HGDO_PRESET_CRAZYFLIE);
    if (observer >= 0) {
        p.observer = observer;
    }
    if (mixer >= 0) {
        p.mixer = mixer;
    }
    if (outer_hz > 0) {
        p.outer_rate_hz = outer_hz;
    }
    char why[96];
    if (hgdo_params_check(&p, why, sizeof why) != HGDO_OK) {
        fprintf(stderr, "invalid variant: %s\n", why);
        return 2;
    }
    static hgdo_controller_t c;
    hgdo_output_t out;

    /* ---- timer overhead ---- */
    samples_t timer = {0};
    for (long k = 0; k < samples_wanted; k++) {
        double t0 = now_ns();
        double t1 = now_ns();
        push(&timer, t1 - t0);
    }
    qsort(timer.v, timer.n, sizeof(double), compare_double);
    double overhead = pct(&timer, 0.5);

    /* ---- record module inputs from one replay ---- */
    inner_in_t *inner = malloc(n * sizeof *inner);
    outer_in_t *outer = malloc(n * sizeof *outer);
    uint32_t n_inner = 0, n_outer = 0;
    hgdo_init(&c, &p);
    memset(&out, 0, sizeof out);
    float prev_torque[3] = {0.0f, 0.0f, 0.0f};
    for (uint32_t i = 0; i < n; i++) {
        hgdo_step(&c, &meas[i], &sps[i], i + 1u, &out);
        if (out.event_flags & HGDO_FLAG_INNER_RAN) {
            inner_in_t *r = &inner[n_inner++];
            for (int k = 0; k < 3; k++) {
                r->x4[k] = out.eta_dot_radps[k];
                r->w2[k] = -prev_torque[k] * c.derived.inv_inertia[k];
                r->eta[k] = meas[i].eta_rad[k];
                r->gyro[k] = meas[i].gyro_radps[k];
                r->cmd[k] = c.eta_cmd_rad[k];
                r->ref[k] = out.eta_ref_rad[k];
                r->ref_dot[k] = out.eta_ref_dot_radps[k];
                r->ref_ddot[k] = out.eta_ref_ddot_radps2[k];
                r->dhat2[k] = out.dhat2_radps2[k];
                r->torque_cmd[k] = out.torque_cmd_nm[k];
                prev_torque[k] = out.torque_nm[k];
            }
            r->thrust_cmd = out.thrust_cmd_n;
        }
        if (out.event_flags & HGDO_FLAG_OUTER_RAN) {
            outer_in_t *r = &outer[n_outer++];
            r->tick = i;
            for (int k = 0; k < 3; k++) {
                r->dhat1[k] = out.dhat1_mps2[k];
            }
        }
    }

    samples_t s[N_CASES];
    memset(s, 0, sizeof s);

    /* ---- hgdo_step per tick kind ---- */
    double mean_sum = 0.0;
    long mean_ticks = 0;
    for (int pass = 0;; pass++) {
        int enough = 1;
        for (int k = 0; k < N_STEP_CASES; k++) {
            /* a kind absent from the first timed pass (inner-only ticks with all loops at
               500 Hz) stays absent */
            enough = enough && ((long)s[k].n >= samples_wanted || (pass > 0 && s[k].n == 0));
        }
        if (enough && pass >= 3) {
            break;
        }
        hgdo_init(&c, &p);
        memset(&out, 0, sizeof out);
        if (pass % 2 == 1) {
            /* untimed replay: the 1 kHz mean without any timer in the loop */
            double t0 = now_ns();
            for (uint32_t i = 0; i < n; i++) {
                hgdo_step(&c, &meas[i], &sps[i], i + 1u, &out);
            }
            mean_sum += now_ns() - t0;
            mean_ticks += n;
            continue;
        }
        for (uint32_t i = 0; i < n; i++) {
            double t0 = now_ns();
            hgdo_step(&c, &meas[i], &sps[i], i + 1u, &out);
            double dt = now_ns() - t0 - overhead;
            uint32_t ran = out.event_flags & (HGDO_FLAG_OUTER_RAN | HGDO_FLAG_INNER_RAN);
            /* the first position-mode tick runs the outer loop alone, off the grid: none */
            int kind = (ran == (HGDO_FLAG_OUTER_RAN | HGDO_FLAG_INNER_RAN)) ? 0
                       : (ran == HGDO_FLAG_INNER_RAN)                       ? 1
                       : (ran == 0u)                                        ? 2
                                                                            : -1;
            if (kind >= 0) {
                push(&s[kind], dt > 0.0 ? dt : 0.0);
            }
        }
    }

    /* ---- modules, timed in blocks of BLOCK consecutive calls ---- */
    const hgdo_derived_t *d = &c.derived;
    hgdo_init(&c, &p);
    while ((long)s[3].n < samples_wanted && n_inner >= BLOCK) { /* observer */
        hgdo_observer_t o;
        hgdo_observer_reset(&o);
        for (uint32_t b = 0; b + BLOCK <= n_inner; b += BLOCK) {
            double t0 = now_ns();
            for (int j = 0; j < BLOCK; j++) {
                hgdo_observer_update(&o, &d->obs2, inner[b + j].x4, inner[b + j].w2);
            }
            push(&s[3], (now_ns() - t0) / BLOCK);
            sink = o.dhat[0];
        }
    }
    while ((long)s[4].n < samples_wanted && n_outer >= BLOCK) { /* SMC position */
        for (uint32_t b = 0; b + BLOCK <= n_outer; b += BLOCK) {
            double t0 = now_ns();
            for (int j = 0; j < BLOCK; j++) {
                const outer_in_t *r = &outer[b + j];
                sink = (float)hgdo_smc_position(&c, &meas[r->tick], &sps[r->tick], r->dhat1,
                                                &out);
            }
            push(&s[4], (now_ns() - t0) / BLOCK);
        }
    }
    while ((long)s[5].n < samples_wanted && n_inner >= BLOCK) { /* SMC attitude with H(eta) */
        for (uint32_t b = 0; b + BLOCK <= n_inner; b += BLOCK) {
            double t0 = now_ns();
            for (int j = 0; j < BLOCK; j++) {
                const inner_in_t *r = &inner[b + j];
                float x4[3];
                hgdo_euler_rates(r->eta, r->gyro, x4);
                hgdo_smc_attitude(&c, r->eta, x4, r->ref, r->ref_dot, r->ref_ddot, r->dhat2,
                                  &out);
            }
            push(&s[5], (now_ns() - t0) / BLOCK);
            sink = out.torque_cmd_nm[0];
        }
    }
    while ((long)s[6].n < samples_wanted && n_inner >= BLOCK) { /* reference filter */
        hgdo_ref_filter_t f;
        memset(&f, 0, sizeof f);
        float v[3], r1[3], r2[3];
        for (uint32_t b = 0; b + BLOCK <= n_inner; b += BLOCK) {
            double t0 = now_ns();
            for (int j = 0; j < BLOCK; j++) {
                hgdo_ref_step(&f, &d->ref, inner[b + j].cmd, v, r1, r2);
            }
            push(&s[6], (now_ns() - t0) / BLOCK);
            sink = v[0] + r2[0];
        }
    }
    while ((long)s[7].n < samples_wanted && n_inner >= BLOCK) { /* mixer */
        float motor[4], thrust_app, torque_app[3];
        for (uint32_t b = 0; b + BLOCK <= n_inner; b += BLOCK) {
            double t0 = now_ns();
            for (int j = 0; j < BLOCK; j++) {
                const inner_in_t *r = &inner[b + j];
                if (p.mixer == HGDO_MIXER_PLUS_PAPER) {
                    sink = (float)hgdo_mix_plus(&c, r->thrust_cmd, r->torque_cmd, motor,
                                                &thrust_app, torque_app);
                } else {
                    sink = (float)hgdo_mix_x(&c, r->thrust_cmd, r->torque_cmd, motor,
                                             &thrust_app, torque_app);
                }
            }
            push(&s[7], (now_ns() - t0) / BLOCK);
            sink = motor[0];
        }
    }

    for (int k = 0; k < N_CASES; k++) {
        if (s[k].n > 0) {
            qsort(s[k].v, s[k].n, sizeof(double), compare_double);
        }
    }
    double mean = mean_sum / (double)mean_ticks;
    if (json) {
        printf("{\"opt\": \"%s\", \"flags\": \"%s\", \"compiler\": \"%s\", \"inputs\": \"%s\", "
               "\"ticks_in_stream\": %u, \"observer\": %d, \"mixer\": %d, \"outer_rate_hz\": %d, "
               "\"timer_overhead_ns\": %.1f, \"mean_1khz_ns\": %.2f, \"cases\": {",
               HGDO_BENCH_OPT, HGDO_BENCH_FLAGS, __VERSION__, path, n, p.observer, p.mixer,
               p.outer_rate_hz, overhead, mean);
        for (int k = 0; k < N_CASES; k++) {
            if (s[k].n == 0) {
                printf("%s\"%s\": null", k ? ", " : "", case_names[k]);
                continue;
            }
            printf("%s\"%s\": {\"samples\": %zu, \"min_ns\": %.2f, \"median_ns\": %.2f, "
                   "\"p99_ns\": %.2f}", k ? ", " : "", case_names[k], s[k].n, s[k].v[0],
                   pct(&s[k], 0.5), pct(&s[k], 0.99));
        }
        printf("}}\n");
    } else {
        printf("hgdo host cost, core at %s (%s), gcc %s\n", HGDO_BENCH_OPT, HGDO_BENCH_FLAGS,
               __VERSION__);
        printf("inputs %s (%u ticks), observer %d, mixer %d, outer %d Hz; timer overhead "
               "%.0f ns subtracted from step samples\n", path, n, p.observer, p.mixer,
               p.outer_rate_hz, overhead);
        printf("%-36s %9s %9s %9s %9s\n", "case", "samples", "min ns", "median ns", "p99 ns");
        for (int k = 0; k < N_CASES; k++) {
            if (s[k].n == 0) {
                printf("%-36s %9s\n", case_text[k], "none");
                continue;
            }
            printf("%-36s %9zu %9.1f %9.1f %9.1f\n", case_text[k], s[k].n, s[k].v[0],
                   pct(&s[k], 0.5), pct(&s[k], 0.99));
        }
        printf("%-36s %9ld %9s %9.1f %9s\n", "1 kHz mean (untimed replay)", mean_ticks, "",
               mean, "");
    }
    return 0;
}
