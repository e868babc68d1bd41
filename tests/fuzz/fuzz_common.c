/* fuzz_common.c - episode generator of the fuzz harnesses (see fuzz_common.h). */
#include "fuzz_common.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>


static float hgdo_wrap_for_fuzz(float x)
{
    return x - 6.2831853f * roundf(x * 0.15915494f);
}

void fuzz_rng_seed(fuzz_rng_t *r, uint64_t seed)
{
    r->state = seed;
}

uint32_t fuzz_u32(fuzz_rng_t *r)
{
    uint64_t z = (r->state += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return (uint32_t)((z ^ (z >> 31)) >> 32);
}

uint32_t fuzz_below(fuzz_rng_t *r, uint32_t n)
{
    return (uint32_t)(((uint64_t)fuzz_u32(r) * n) >> 32);
}

float fuzz_unit(fuzz_rng_t *r)
{
    return (float)(fuzz_u32(r) >> 8) * (1.0f / 16777216.0f);
}

float fuzz_range(fuzz_rng_t *r, float lo, float hi)
{
    return lo + (hi - lo) * fuzz_unit(r);
}

float fuzz_bits_float(fuzz_rng_t *r)
{
    uint32_t bits = fuzz_u32(r);
    float x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

float fuzz_bad_value(fuzz_rng_t *r, float limit)
{
    float sign = (fuzz_u32(r) & 1u) ? -1.0f : 1.0f;
    switch (fuzz_below(r, 6)) {
    case 0:
        return NAN;
    case 1:
        return sign * INFINITY;
    case 2:
        return sign * nextafterf(limit, INFINITY); /* just above the limit */
    case 3:
        return sign * limit * fuzz_range(r, 1.001f, 1e6f);
    case 4:
        return sign * 1e30f;
    default: {
        /* random bits with the exponent forced high: beyond every limit, or NaN/Inf */
        uint32_t bits = fuzz_u32(r) | 0x7f000000u;
        float x;
        memcpy(&x, &bits, sizeof x);
        return x;
    }
    }
}

void fuzz_flight_start(fuzz_rng_t *r, fuzz_flight_t *f)
{
    for (int i = 0; i < 3; i++) {
        f->centre[i] = fuzz_range(r, -3.0f, 3.0f);
        f->amplitude[i] = fuzz_range(r, 0.0f, 1.0f);
        f->omega[i] = fuzz_range(r, 0.1f, 6.0f);
        f->phase[i] = fuzz_range(r, 0.0f, 6.2831853f);
    }
    f->centre[2] = fuzz_range(r, 0.0f, 2.0f);
    f->yaw_rate = fuzz_range(r, -2.0f, 2.0f);
    f->tilt[0] = fuzz_range(r, 0.0f, 0.6f);
    f->tilt[1] = fuzz_range(r, 0.0f, 0.6f);
    f->mode = (fuzz_below(r, 5) == 0) ? HGDO_MODE_ATTITUDE : HGDO_MODE_POSITION;
    f->thrust_n = fuzz_range(r, 0.0f, 0.6f);
    f->at_limits = fuzz_below(r, 20) == 0;
}

void fuzz_flight_sample(const fuzz_flight_t *f, uint32_t tick, hgdo_measurement_t *m,
                        hgdo_setpoint_t *sp)
{
    float t = (float)(tick % 1000000u) * 1e-3f;
    memset(m, 0, sizeof *m);
    memset(sp, 0, sizeof *sp);
    for (int i = 0; i < 3; i++) {
        float s = sinf(f->omega[i] * t + f->phase[i]), c = cosf(f->omega[i] * t + f->phase[i]);
        m->position_m[i] = f->centre[i] + f->amplitude[i] * s;
        m->velocity_mps[i] = f->amplitude[i] * f->omega[i] * c;
        sp->position_m[i] = f->centre[i] + 0.8f * f->amplitude[i] * s;
        sp->velocity_mps[i] = 0.8f * f->amplitude[i] * f->omega[i] * c;
        sp->acceleration_mps2[i] = -0.8f * f->amplitude[i] * f->omega[i] * f->omega[i] * s;
    }
    m->eta_rad[0] = f->tilt[0] * sinf(2.1f * t);
    m->eta_rad[1] = f->tilt[1] * cosf(1.7f * t);
    m->eta_rad[2] = hgdo_wrap_for_fuzz(f->yaw_rate * t);
    m->gyro_radps[0] = 2.1f * f->tilt[0] * cosf(2.1f * t);
    m->gyro_radps[1] = -1.7f * f->tilt[1] * sinf(1.7f * t);
    m->gyro_radps[2] = f->yaw_rate;
    sp->mode = f->mode;
    sp->yaw_rad = m->eta_rad[2] + 0.3f;
    sp->eta_rad[0] = 0.5f * f->tilt[0];
    sp->eta_rad[1] = -0.5f * f->tilt[1];
    sp->eta_rad[2] = sp->yaw_rad;
    sp->thrust_n = f->thrust_n;
    if (f->at_limits) {
        /* valid extremes: exactly at the limits (accepted by |x| <= limit) */
        m->position_m[0] = FUZZ_LIMIT_POSITION_M;
        m->velocity_mps[1] = -FUZZ_LIMIT_VELOCITY_MPS;
        m->gyro_radps[2] = FUZZ_LIMIT_RATE_RADPS;
        sp->acceleration_mps2[2] = -FUZZ_LIMIT_ACCEL_MPS2;
        sp->yaw_rad = FUZZ_LIMIT_ANGLE_RAD;
        m->eta_rad[1] = 1.5707964f; /* pitch at the gimbal lock */
    }
}

/* Limit of the float with index k of the measurement (0 .. 11) or setpoint (12 ..). */
static float fuzz_field_limit(uint32_t k)
{
    static const float measurement[4] = {FUZZ_LIMIT_POSITION_M, FUZZ_LIMIT_VELOCITY_MPS,
                                         FUZZ_LIMIT_ANGLE_RAD, FUZZ_LIMIT_RATE_RADPS};
    if (k < 12u) {
        return measurement[k / 3u];
    }
    k -= 12u; /* setpoint floats: position 3, velocity 3, acceleration 3, yaw, eta 3, thrust */
    if (k < 3u) {
        return FUZZ_LIMIT_POSITION_M;
    }
    if (k < 6u) {
        return FUZZ_LIMIT_VELOCITY_MPS;
    }
    if (k < 9u) {
        return FUZZ_LIMIT_ACCEL_MPS2;
    }
    return (k < 13u) ? FUZZ_LIMIT_ANGLE_RAD : FUZZ_LIMIT_THRUST_N;
}

enum { FUZZ_FIELDS = 12 + 14 };

static float *fuzz_field(hgdo_measurement_t *m, hgdo_setpoint_t *sp, uint32_t k)
{
    return (k < 12u) ? &((float *)(void *)m)[k] : &sp->position_m[0] + (k - 12u);
}

/* Segment lengths: the hold boundary (49, 50, 51 at fault_hold_ticks 50), 1 tick, 2 s. */
static uint32_t fuzz_burst_length(fuzz_rng_t *r)
{
    static const uint32_t lengths[] = {1u, 49u, 50u, 51u, 2000u, 3u, 120u};
    return lengths[fuzz_below(r, (uint32_t)(sizeof lengths / sizeof lengths[0]))];
}

void fuzz_episode_start(fuzz_rng_t *r, fuzz_episode_t *e)
{
    fuzz_flight_start(r, &e->flight);
    e->corruption = FUZZ_NONE;
    e->remaining = 50u + fuzz_below(r, 500u); /* valid flight first */
    e->field = 0u;
}

void fuzz_episode_next(fuzz_rng_t *r, fuzz_episode_t *e, uint32_t tick, hgdo_measurement_t *m,
                       hgdo_setpoint_t *sp, fuzz_event_t *ev)
{
    memset(ev, 0, sizeof *ev);
    if (e->remaining == 0u) {
        /* next segment: mostly valid flight between faults */
        uint32_t pick = fuzz_below(r, 16u);
        if (e->corruption != FUZZ_NONE || pick < 6u) {
            e->corruption = FUZZ_NONE;
            e->remaining = 20u + fuzz_below(r, 400u);
            if (fuzz_below(r, 4u) == 0u) {
                fuzz_flight_start(r, &e->flight);
                ev->new_flight = 1;
            }
        } else if (pick < 11u) {
            e->corruption = FUZZ_BAD_FIELD;
            e->remaining = fuzz_burst_length(r);
            e->field = fuzz_below(r, FUZZ_FIELDS);
        } else if (pick < 12u) {
            e->corruption = FUZZ_BAD_MODE;
            e->remaining = fuzz_burst_length(r);
        } else if (pick < 14u) {
            e->corruption = FUZZ_RANDOM_BITS;
            e->remaining = 1u + fuzz_below(r, 60u);
        } else {
            e->corruption = FUZZ_OFF;
            e->remaining = 1u + fuzz_below(r, 30u);
        }
    }
    e->remaining--;
    fuzz_flight_sample(&e->flight, tick, m, sp);
    ev->corruption = e->corruption;
    ev->field = e->field;
    switch (e->corruption) {
    case FUZZ_BAD_FIELD:
        *fuzz_field(m, sp, e->field) = fuzz_bad_value(r, fuzz_field_limit(e->field));
        break;
    case FUZZ_BAD_MODE: {
        int32_t mode = (int32_t)fuzz_u32(r);
        sp->mode = (mode >= 0 && mode <= 2) ? 3 : mode;
        break;
    }
    case FUZZ_RANDOM_BITS: {
        uint32_t k = fuzz_below(r, FUZZ_FIELDS + 1u);
        if (k == FUZZ_FIELDS) {
            sp->mode = (int32_t)fuzz_u32(r);
        } else {
            *fuzz_field(m, sp, k) = fuzz_bits_float(r);
        }
        ev->field = k;
        break;
    }
    case FUZZ_OFF:
        sp->mode = HGDO_MODE_OFF;
        break;
    default:
        break;
    }
    uint32_t p = fuzz_below(r, 1000u);
    ev->param_write = (p < 2u) ? FUZZ_PARAMS_VALID : ((p < 4u) ? FUZZ_PARAMS_INVALID : 0);
}

void fuzz_params_write(fuzz_rng_t *r, const hgdo_params_t *base, int32_t kind, hgdo_params_t *p)
{
    *p = *base;
    if (kind == FUZZ_PARAMS_INVALID) {
        uint32_t words = (uint32_t)(sizeof *p / sizeof(uint32_t));
        uint32_t bits = fuzz_u32(r);
        memcpy((uint32_t *)(void *)p + fuzz_below(r, words), &bits, sizeof bits);
        return;
    }
    uint32_t pick = fuzz_below(r, 10u);
    if (pick == 0u) {
        p->observer = (int32_t)fuzz_below(r, 5u);
    } else if (pick == 1u) {
        p->discretisation = (int32_t)fuzz_below(r, 2u);
    } else if (pick == 2u) {
        p->mixer = (int32_t)fuzz_below(r, 2u);
    } else {
        /* a float field scaled by 1/30 .. 30 (log-uniform), or set to 0: the core's check
           decides; most moves stay inside the documented ranges */
        uint32_t n_floats = (uint32_t)(offsetof(hgdo_params_t, observer) / sizeof(float));
        float *v = (float *)(void *)p + fuzz_below(r, n_floats);
        *v = (fuzz_below(r, 8u) == 0u) ? 0.0f : *v * powf(30.0f, fuzz_range(r, -1.0f, 1.0f));
    }
}

void fuzz_params_random(fuzz_rng_t *r, hgdo_params_t *p)
{
    hgdo_params_preset(p, (int32_t)fuzz_below(r, 2u));
    uint32_t changes = 1u + fuzz_below(r, 3u);
    for (uint32_t c = 0; c < changes; c++) {
        uint32_t words = (uint32_t)(sizeof *p / sizeof(uint32_t));
        uint32_t w = fuzz_below(r, words);
        int is_float = w * sizeof(uint32_t) < offsetof(hgdo_params_t, observer);
        uint32_t how = fuzz_below(r, 10u);
        if (how < 4u || !is_float) {
            if (!is_float && how >= 4u) {
                /* small integers: codes and rates near their valid values */
                int32_t v = (int32_t)fuzz_below(r, 2001u) - 500;
                memcpy((uint32_t *)(void *)p + w, &v, sizeof v);
            } else {
                uint32_t bits = fuzz_u32(r);
                memcpy((uint32_t *)(void *)p + w, &bits, sizeof bits);
            }
        } else if (how < 7u) {
            /* any magnitude from the denormals to 3e38, either sign */
            float x = powf(10.0f, fuzz_range(r, -45.0f, 38.5f));
            x = (fuzz_u32(r) & 7u) == 0u ? -x : x;
            memcpy((uint32_t *)(void *)p + w, &x, sizeof x);
        } else {
            hgdo_params_t moved;
            fuzz_params_write(r, p, FUZZ_PARAMS_VALID, &moved);
            *p = moved;
        }
    }
}

void fuzz_violation(fuzz_counts_t *counts, const char *where, const char *what, uint64_t tick)
{
    counts->violations++;
    if (counts->violations <= 20u) {
        printf("VIOLATION %s (tick %llu): %s\n", where, (unsigned long long)tick, what);
    }
}
