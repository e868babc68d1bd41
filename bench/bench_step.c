/* Rough host cost of hgdo_step per tick kind (full = outer + inner + mixer, inner only,
   skipped), over a synthetic smooth flight. Prints min / median / p99 ns per tick.
   Speed is measured here, in C, never in a timed test (a cffi call alone costs more). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hgdo.h"

enum { TICKS = 200000, REPEAT = 16 };

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int compare_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void synthetic_inputs(uint32_t tick, hgdo_measurement_t *m, hgdo_setpoint_t *sp)
{
    float t = (float)tick * 1e-3f, w = 6.2831853f / 40.0f;
    memset(m, 0, sizeof *m);
    memset(sp, 0, sizeof *sp);
    sp->mode = HGDO_MODE_POSITION;
    sp->position_m[0] = 0.5f * sinf(w * t);
    sp->position_m[1] = sinf(w * t) * cosf(w * t);
    sp->position_m[2] = 0.5f;
    m->position_m[0] = sp->position_m[0] + 0.01f * sinf(3.0f * t);
    m->position_m[1] = sp->position_m[1] - 0.01f * cosf(2.0f * t);
    m->position_m[2] = 0.5f + 0.005f * sinf(t);
    m->velocity_mps[0] = 0.03f * cosf(3.0f * t);
    m->eta_rad[0] = 0.02f * sinf(5.0f * t);
    m->eta_rad[1] = -0.03f * cosf(4.0f * t);
    m->gyro_radps[0] = 0.1f * cosf(5.0f * t);
    m->gyro_radps[1] = 0.12f * sinf(4.0f * t);
}

int main(void)
{
    static hgdo_measurement_t meas[TICKS];
    static hgdo_setpoint_t sps[TICKS];
    static double cost[3][TICKS];
    int count[3] = {0, 0, 0};
    for (uint32_t i = 0; i < TICKS; i++) {
        synthetic_inputs(i + 1u, &meas[i], &sps[i]);
    }
    hgdo_params_t p;
    hgdo_params_preset(&p, HGDO_PRESET_CRAZYFLIE);
    hgdo_controller_t c;
    hgdo_output_t out;
    memset(&out, 0, sizeof out);
    double total_ns = 0.0;
    for (int rep = 0; rep < REPEAT; rep++) {
        hgdo_init(&c, &p);
        for (uint32_t i = 0; i < TICKS; i++) {
            uint32_t tick = i + 1u;
            double t0 = now_ns();
            hgdo_step(&c, &meas[i], &sps[i], tick, &out);
            double dt = now_ns() - t0;
            total_ns += dt;
            int kind = (tick % 10u == 0u) ? 0 : ((tick % 2u == 0u) ? 1 : 2);
            /* keep the fastest of the repeats per tick: removes scheduler noise */
            if (rep == 0) {
                cost[kind][count[kind]++] = dt;
            } else {
                int idx = (kind == 0) ? (int)(tick / 10u) - 1
                          : (kind == 1) ? (int)(tick / 2u - tick / 10u) - 1
                                        : (int)(tick - tick / 2u) - 1;
                if (dt < cost[kind][idx]) {
                    cost[kind][idx] = dt;
                }
            }
        }
    }
    const char *names[3] = {"full tick (outer+inner+mixer)", "inner-only tick", "skipped tick"};
    printf("hgdo_step host cost, crazyflie preset, %d ticks x %d repeats "
           "(clock_gettime overhead included)\n", TICKS, REPEAT);
    printf("%-32s %10s %10s %10s\n", "tick kind", "min ns", "median ns", "p99 ns");
    for (int k = 0; k < 3; k++) {
        qsort(cost[k], (size_t)count[k], sizeof(double), compare_double);
        printf("%-32s %10.0f %10.0f %10.0f\n", names[k], cost[k][0], cost[k][count[k] / 2],
               cost[k][(int)(0.99 * count[k])]);
    }
    printf("mean over all ticks: %.0f ns\n", total_ns / ((double)TICKS * REPEAT));
    return (out.status == HGDO_OK) ? 0 : 1;
}
