/*
 * fuzz_core.c - fuzz harness of the core (issue 9, "Prove it"): episodes of valid flight with
 * structured and random faults (fuzz_common.h) through hgdo_step, and random parameter sets
 * through hgdo_params_check / hgdo_init.
 *
 * After every tick it asserts:
 *  - motors finite and in [0, 1]; the wrench (thrust_n, torque_nm, thrust_cmd_n,
 *    torque_cmd_nm) finite;
 *  - what the tick reads follows the schedule of hgdo_step_reads (modelled here: on steady
 *    position-mode ticks off the outer grid only the mode, plus eta and gyro on inner ticks);
 *    status HGDO_ERR_INPUT exactly when hgdo_input_check_reads rejects what it reads; a
 *    field it does not read changes nothing (a twin fed 0 there ends byte for byte equal);
 *    never HGDO_ERR_OUTPUT (ranged inputs and parameters keep every value finite);
 *  - on fault tick f: f <= fault_hold_ticks -> motors and wrench equal the last valid ones
 *    (flag HOLD), else all zero (flag CUT): the wrench is cut on the motors' schedule;
 *  - no non-finite float anywhere in hgdo_controller_t (tests/c/state_walk.h);
 *  - recovery: the first valid tick after a hold is status OK (0 ticks); from the first valid
 *    tick after a cut, motors, wrench and the whole controller struct equal bit for bit those
 *    of a controller freshly initialised at that tick and fed the same inputs (0 ticks);
 *  - a rejected set_params changes nothing, and it agrees with hgdo_params_check.
 * Random parameter sets: every accepted set runs 20 ticks of valid flight with status OK,
 * motors in range and a finite state ("breaks the controller" otherwise).
 *
 * Usage: fuzz_core [--full] [--seed N]. Quick mode (ctest): >= 1.2e6 ticks and 1e6 parameter
 * sets; --full: ten times the ticks. Prints the counts; exit status 1 on any violation.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fixtures.h"
#include "fuzz_common.h"
#include "state_walk.h"

typedef struct {
    uint64_t cut_recoveries, hold_recoveries, shadow_ticks;
    uint64_t writes_valid, writes_accepted, writes_invalid, writes_rejected;
    uint64_t input_faults, holds, cuts;
    uint64_t steady_ticks, unread_bad_ticks;
} fuzz_stats_t;

static int all_finite(const float *v, int n)
{
    for (int i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

static int motors_ok(const float motor[4])
{
    for (int i = 0; i < 4; i++) {
        if (!(motor[i] >= 0.0f && motor[i] <= 1.0f)) {
            return 0;
        }
    }
    return 1;
}

/* The local copies of the input limits agree with the core: at the limit valid, above not. */
static void check_limits(fuzz_counts_t *counts)
{
    const float limits[] = {FUZZ_LIMIT_POSITION_M, FUZZ_LIMIT_VELOCITY_MPS,
                            FUZZ_LIMIT_ANGLE_RAD, FUZZ_LIMIT_RATE_RADPS};
    for (int k = 0; k < 12; k++) {
        hgdo_measurement_t m;
        hgdo_setpoint_t sp;
        memset(&m, 0, sizeof m);
        memset(&sp, 0, sizeof sp);
        sp.mode = HGDO_MODE_POSITION;
        ((float *)(void *)&m)[k] = limits[k / 3];
        if (hgdo_input_check(&m, &sp, 0, 0u) != HGDO_OK) {
            fuzz_violation(counts, "limits", "a value at its limit is rejected", 0u);
        }
        ((float *)(void *)&m)[k] = nextafterf(limits[k / 3], INFINITY);
        if (hgdo_input_check(&m, &sp, 0, 0u) != HGDO_ERR_INPUT) {
            fuzz_violation(counts, "limits", "a value above its limit is accepted", 0u);
        }
    }
}

static void run_episode(fuzz_rng_t *r, uint32_t n_ticks, fuzz_counts_t *counts,
                        fuzz_stats_t *stats)
{
    static hgdo_controller_t c, fresh, before; /* static: keeps the stack small under ASan */
    hgdo_params_t p;
    hgdo_params_preset(&p, (fuzz_below(r, 3u) == 0u) ? HGDO_PRESET_PAPER : HGDO_PRESET_CRAZYFLIE);
    if (fuzz_below(r, 4u) == 0u) {
        p.observer = (int32_t)fuzz_below(r, 5u);
    }
    if (hgdo_init(&c, &p) != HGDO_OK) {
        fuzz_violation(counts, "episode", "a preset was rejected", counts->ticks);
        return;
    }
    fuzz_episode_t e;
    fuzz_episode_start(r, &e);
    hgdo_output_t out, fresh_out;
    memset(&out, 0, sizeof out);
    float held_motor[4] = {0.0f, 0.0f, 0.0f, 0.0f}, held_wrench[8] = {0.0f};
    int32_t faults = 0, shadow = 0, have_cmd = 0, compare_twin = 0;
    static hgdo_controller_t twin;
    hgdo_output_t twin_out;
    /* a random start tick, sometimes just before the 32-bit counter wraps */
    uint32_t tick = (fuzz_below(r, 8u) == 0u) ? 0xffffffffu - fuzz_below(r, 3000u) : fuzz_u32(r);
    for (uint32_t k = 0; k < n_ticks; k++, tick++) {
        hgdo_measurement_t m;
        hgdo_setpoint_t sp;
        fuzz_event_t ev;
        fuzz_episode_next(r, &e, tick, &m, &sp, &ev);
        if (ev.param_write != FUZZ_PARAMS_KEEP) {
            hgdo_params_t q;
            fuzz_params_write(r, &c.params, ev.param_write, &q);
            before = c;
            int32_t status = hgdo_set_params(&c, &q);
            int valid = ev.param_write == FUZZ_PARAMS_VALID;
            stats->writes_valid += valid;
            stats->writes_invalid += !valid;
            stats->writes_accepted += valid && status == HGDO_OK;
            stats->writes_rejected += !valid && status != HGDO_OK;
            if (status != hgdo_params_check(&q, 0, 0u)) {
                fuzz_violation(counts, "set_params", "disagrees with hgdo_params_check", tick);
            }
            if (status != HGDO_OK && memcmp(&before, &c, sizeof c) != 0) {
                fuzz_violation(counts, "set_params", "a rejected write changed the state", tick);
            }
            if (status == HGDO_OK && shadow) {
                hgdo_set_params(&fresh, &q);
            }
        }
        /* what this tick reads, modelled from the schedule of csrc/hgdo.h (hgdo_step_reads):
           on a steady position-mode tick (no fault pending, a command held) off the outer
           grid, the mode and the attitude measurement on inner ticks, the mode alone else */
        int32_t per_outer = c.params.tick_rate_hz / c.params.outer_rate_hz;
        int32_t per_inner = c.params.tick_rate_hz / c.params.inner_rate_hz;
        int steady = sp.mode == HGDO_MODE_POSITION && faults == 0 && have_cmd &&
                     tick % (uint32_t)per_outer != 0u;
        uint32_t reads = !steady ? (uint32_t)HGDO_READS_ALL
                         : (tick % (uint32_t)per_inner == 0u) ? (uint32_t)HGDO_READS_ATTITUDE
                                                              : (uint32_t)HGDO_READS_MODE;
        if (hgdo_step_reads(&c, sp.mode, tick) != reads) {
            fuzz_violation(counts, "reads", "hgdo_step_reads disagrees with the schedule", tick);
        }
        stats->steady_ticks += reads != HGDO_READS_ALL;
        int32_t expected_input = hgdo_input_check_reads(&m, &sp, reads, 0, 0u);
        /* an unread field cannot matter: a twin on the same state, fed the inputs with every
           unread field replaced by 0, must end byte for byte the same */
        if (reads != HGDO_READS_ALL) {
            hgdo_measurement_t read_m;
            hgdo_setpoint_t read_sp;
            memset(&read_m, 0, sizeof read_m);
            memset(&read_sp, 0, sizeof read_sp);
            read_sp.mode = sp.mode;
            if (reads == HGDO_READS_ATTITUDE) {
                memcpy(read_m.eta_rad, m.eta_rad, sizeof m.eta_rad);
                memcpy(read_m.gyro_radps, m.gyro_radps, sizeof m.gyro_radps);
            }
            memcpy(&twin, &c, sizeof twin);
            memcpy(&twin_out, &out, sizeof twin_out);
            hgdo_step(&twin, &read_m, &read_sp, tick, &twin_out);
            compare_twin = 1;
            stats->unread_bad_ticks += hgdo_input_check(&m, &sp, 0, 0u) != HGDO_OK &&
                                       expected_input == HGDO_OK;
        } else {
            compare_twin = 0;
        }
        if (expected_input == HGDO_OK && faults > c.params.fault_hold_ticks) {
            /* valid input after a cut: from here on c must behave as a fresh controller */
            hgdo_init(&fresh, &c.params);
            memset(&fresh_out, 0, sizeof fresh_out);
            shadow = 1;
            stats->cut_recoveries++;
        } else if (expected_input == HGDO_OK && faults > 0) {
            stats->hold_recoveries++;
        }
        int32_t status = hgdo_step(&c, &m, &sp, tick, &out);
        counts->ticks++;
        if (compare_twin && (memcmp(&twin, &c, sizeof c) != 0 ||
                             memcmp(&twin_out, &out, sizeof out) != 0)) {
            fuzz_violation(counts, "reads", "a field the tick does not read changed the tick",
                           tick);
        }
        /* the model's "a command is held": set by a valid flying tick, cleared by off, a cut
           and init (hgdo_step_reads) */
        if (status == HGDO_OK) {
            have_cmd = sp.mode != HGDO_MODE_OFF;
        } else if (faults + 1 > c.params.fault_hold_ticks) {
            have_cmd = 0;
        }

        float wrench[8];
        wrench_of(&out, wrench);
        if (!motors_ok(out.motor)) {
            fuzz_violation(counts, "motors", "not finite or outside [0, 1]", tick);
        }
        if (!all_finite(wrench, 8)) {
            fuzz_violation(counts, "wrench", "not finite", tick);
        }
        if ((expected_input != HGDO_OK) != (status == HGDO_ERR_INPUT)) {
            fuzz_violation(counts, "input check", "hgdo_step and hgdo_input_check disagree", tick);
        }
        if (status == HGDO_ERR_OUTPUT) {
            fuzz_violation(counts, "output", "HGDO_ERR_OUTPUT on ranged inputs", tick);
        }
        if (status == HGDO_OK) {
            faults = 0;
            memcpy(held_motor, out.motor, sizeof held_motor);
            memcpy(held_wrench, wrench, sizeof held_wrench);
        } else {
            faults++;
            stats->input_faults++;
            int hold = faults <= c.params.fault_hold_ticks;
            stats->holds += hold;
            stats->cuts += !hold;
            const float zero[8] = {0.0f};
            const float *want_motor = hold ? held_motor : zero;
            const float *want_wrench = hold ? held_wrench : zero;
            if (memcmp(out.motor, want_motor, sizeof out.motor) != 0) {
                fuzz_violation(counts, "fault", hold ? "motors not held" : "motors not cut", tick);
            }
            if (memcmp(wrench, want_wrench, sizeof wrench) != 0) {
                fuzz_violation(counts, "fault", hold ? "wrench not held" : "wrench not cut", tick);
            }
            if (out.event_flags != (hold ? (uint32_t)HGDO_FLAG_HOLD : (uint32_t)HGDO_FLAG_CUT)) {
                fuzz_violation(counts, "fault", "flag is not HOLD/CUT", tick);
            }
            if (!hold) {
                memset(held_motor, 0, sizeof held_motor);
                memset(held_wrench, 0, sizeof held_wrench);
            }
        }
        long bad = state_walk_first_nonfinite(&c);
        if (bad >= 0) {
            char what[64];
            snprintf(what, sizeof what, "non-finite float at byte %ld of the controller", bad);
            fuzz_violation(counts, "state", what, tick);
        }
        if (shadow) {
            if (expected_input != HGDO_OK) {
                shadow = 0; /* the next fault ends the comparison */
            } else {
                hgdo_step(&fresh, &m, &sp, tick, &fresh_out);
                float fresh_wrench[8];
                wrench_of(&fresh_out, fresh_wrench);
                stats->shadow_ticks++;
                if (memcmp(out.motor, fresh_out.motor, sizeof out.motor) != 0 ||
                    memcmp(wrench, fresh_wrench, sizeof wrench) != 0 ||
                    memcmp(&c, &fresh, sizeof c) != 0) {
                    fuzz_violation(counts, "recovery", "differs from a fresh start", tick);
                    shadow = 0;
                }
            }
        }
    }
    counts->episodes++;
}

/* Random parameter sets: rejected, or they fly 20 ticks of valid input cleanly. */
static void run_param_sets(fuzz_rng_t *r, uint64_t n_sets, fuzz_counts_t *counts,
                           uint64_t *accepted)
{
    static hgdo_controller_t c;
    for (uint64_t n = 0; n < n_sets; n++) {
        hgdo_params_t p;
        char msg[160];
        fuzz_params_random(r, &p);
        if (hgdo_params_check(&p, msg, sizeof msg) != HGDO_OK) {
            if (strstr(msg, ": ") == 0 || msg[0] == ':') {
                fuzz_violation(counts, "params", "a rejection does not name the field", n);
            }
            continue;
        }
        (*accepted)++;
        if (hgdo_init(&c, &p) != HGDO_OK) {
            fuzz_violation(counts, "params", "accepted by the check, refused by init", n);
            continue;
        }
        fuzz_flight_t f;
        fuzz_flight_start(r, &f);
        f.at_limits = 0;
        hgdo_output_t out;
        memset(&out, 0, sizeof out);
        int broke = 0;
        for (uint32_t tick = 0; tick < 20u; tick++) {
            hgdo_measurement_t m;
            hgdo_setpoint_t sp;
            fuzz_flight_sample(&f, tick, &m, &sp);
            broke |= hgdo_step(&c, &m, &sp, tick, &out) != HGDO_OK;
            broke |= !motors_ok(out.motor);
            broke |= state_walk_first_nonfinite(&c) >= 0;
        }
        if (broke) {
            fuzz_violation(counts, "params", "an accepted set broke the controller", n);
        }
    }
}

int main(int argc, char **argv)
{
    uint64_t seed = 20261215u;
    int full = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--full") == 0) {
            full = 1;
        } else if (strcmp(argv[i], "--seed") == 0 && i + 1 < argc) {
            seed = strtoull(argv[++i], 0, 10);
        } else {
            fprintf(stderr, "usage: fuzz_core [--full] [--seed N]\n");
            return 2;
        }
    }
    const uint64_t min_ticks = full ? 12000000u : 1200000u;
    fuzz_rng_t r;
    fuzz_rng_seed(&r, seed);
    fuzz_counts_t counts;
    fuzz_stats_t stats;
    memset(&counts, 0, sizeof counts);
    memset(&stats, 0, sizeof stats);
    check_limits(&counts);
    while (counts.ticks < min_ticks) {
        run_episode(&r, 2000u + fuzz_below(&r, 8000u), &counts, &stats);
    }
    printf("fuzz_core (seed %llu%s): %llu episodes, %llu ticks\n", (unsigned long long)seed,
           full ? ", full" : ", quick", (unsigned long long)counts.episodes,
           (unsigned long long)counts.ticks);
    printf("  faulted ticks %llu (held %llu, cut %llu); recoveries after a hold %llu, after a "
           "cut %llu (%llu ticks compared with a fresh start)\n",
           (unsigned long long)stats.input_faults, (unsigned long long)stats.holds,
           (unsigned long long)stats.cuts, (unsigned long long)stats.hold_recoveries,
           (unsigned long long)stats.cut_recoveries, (unsigned long long)stats.shadow_ticks);
    printf("  steady ticks that read only the mode or the attitude %llu, %llu of them with a "
           "bad field they do not read (each compared with a twin on clean fields)\n",
           (unsigned long long)stats.steady_ticks, (unsigned long long)stats.unread_bad_ticks);
    printf("  parameter writes: %llu valid moves (%llu accepted), %llu random-bit writes (%llu "
           "rejected)\n",
           (unsigned long long)stats.writes_valid, (unsigned long long)stats.writes_accepted,
           (unsigned long long)stats.writes_invalid, (unsigned long long)stats.writes_rejected);
    uint64_t flight_violations = counts.violations;
    const uint64_t n_sets = 1000000u;
    uint64_t accepted = 0;
    run_param_sets(&r, n_sets, &counts, &accepted);
    printf("  random parameter sets: %llu, accepted %llu, broke the controller %llu\n",
           (unsigned long long)n_sets, (unsigned long long)accepted,
           (unsigned long long)(counts.violations - flight_violations));
    printf("violations: %llu\n", (unsigned long long)counts.violations);
    return counts.violations == 0u ? 0 : 1;
}
