/*
 * hgdo_sim.c - host closed-loop simulation: controllerOutOfTree at 1 kHz on the plant of
 * python/hgdo/plant.py, rewritten in C (double precision; host only, see hgdo_sim.h).
 *
 * The plant follows plant.py expression by expression (same parenthesisation, so with
 * -ffp-contract=off the same rounding), which the tests use to check it against plant.py.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "controller.h"
#include "stabilizer_types.h"

#include "hgdo.h"
#include "hgdo_adapter.h"
#include "hgdo_sim.h"

#define SIM_PI 3.14159265358979323846
#define RAD_TO_DEG (180.0 / SIM_PI)       /* math.degrees: x * (180 / pi) */
#define FW_GRAVITY 9.81                   /* hgdo.firmware.GRAVITY */
#define FW_THRUST_MAX_N 0.12              /* hgdo.firmware.THRUST_MAX_N */
#define FW_ARM_LENGTH_M 0.046
#define FW_THRUST2TORQUE_M 0.0069929

/* ---- plant ---------------------------------------------------------------------------- */

typedef struct {
    const hgdo_sim_config_t *cfg;
    double h, inv_m, g, kxy_m, kz_m, fmax;
    double cj[3], ij[3];
    double e_half, e_dt;
    double t;             /* time since the start [s] (plant.py Plant.t) */
    int lag, ge, cp, sag;
    /* held inputs */
    double Fc[4];
    double c[6];          /* ax0, ay0, az0, tex, tey, tez */
    double wind[3];
} plant_t;

/* s = (px py pz vx vy vz qw qx qy qz wx wy wz) */
enum { NS = 13 };

static int plant_setup(plant_t *pl, const hgdo_sim_config_t *cfg)
{
    if (!(cfg->dt > 0.0) || cfg->substeps < 1 || !(cfg->mass > 0.0) ||
        !(cfg->inertia[0] > 0.0) || !(cfg->inertia[1] > 0.0) || !(cfg->inertia[2] > 0.0) ||
        !(cfg->motor_tau >= 0.0) || cfg->state_hold_ticks < 1 ||
        !(cfg->thrust_min_per_motor >= 0.0) || !(cfg->battery_sag_per_s >= 0.0) ||
        !(cfg->battery_sag_load >= 0.0) || !(cfg->battery_sag_load < 1.0) ||
        !(cfg->estimate_tau >= 0.0) || !(cfg->gyro_lpf_hz >= 0.0) ||
        !(cfg->gyro_lpf_hz * cfg->dt < 0.5)) {
        return -1;
    }
    for (int i = 0; i < 4; i++) {
        if (!(cfg->motor_scale[i] > 0.0) || !isfinite(cfg->motor_scale[i])) {
            return -1;
        }
    }
    memset(pl, 0, sizeof *pl);
    pl->cfg = cfg;
    pl->h = cfg->dt / (double)cfg->substeps;
    double jx = cfg->inertia[0], jy = cfg->inertia[1], jz = cfg->inertia[2];
    pl->cj[0] = (jy - jz) / jx;
    pl->cj[1] = (jz - jx) / jy;
    pl->cj[2] = (jx - jy) / jz;
    pl->ij[0] = 1.0 / jx;
    pl->ij[1] = 1.0 / jy;
    pl->ij[2] = 1.0 / jz;
    pl->inv_m = 1.0 / cfg->mass;
    pl->g = cfg->gravity;
    pl->kxy_m = cfg->k_xy / cfg->mass;
    pl->kz_m = cfg->k_z / cfg->mass;
    pl->fmax = cfg->thrust_max_per_motor;
    pl->lag = cfg->motor_tau > 0.0;
    if (pl->lag) {
        pl->e_half = exp(-0.5 * pl->h / cfg->motor_tau);
        pl->e_dt = exp(-cfg->dt / cfg->motor_tau);
    }
    pl->ge = cfg->ground_effect != 0;
    pl->cp = cfg->cp_height != 0.0;
    pl->sag = cfg->battery_sag_per_s > 0.0 || cfg->battery_sag_load > 0.0;
    return 0;
}

/* Held inputs (plant.py set_inputs / _consts). */
static void plant_inputs(plant_t *pl, const double u[4], const double f[3], const double t[3],
                         const double wind[3])
{
    const hgdo_sim_config_t *cfg = pl->cfg;
    double us[4];
    for (int i = 0; i < 4; i++) {
        double x = u[i];
        if (!isfinite(x) || x < 0.0) {
            x = 0.0;
        } else if (x > 1.0) {
            x = 1.0;
        }
        us[i] = x;
    }
    /* dead zone, battery cap, per-motor factor (plant.py Plant._rotor_commands) */
    double cap = pl->fmax;
    if (pl->sag) {
        double avail = 1.0 - cfg->battery_sag_per_s * pl->t -
                       cfg->battery_sag_load * ((us[0] + us[1] + us[2] + us[3]) * 0.25);
        cap = ((avail > 0.0) ? avail : 0.0) * pl->fmax;
    }
    for (int i = 0; i < 4; i++) {
        double force = us[i] * pl->fmax;
        if (force < cfg->thrust_min_per_motor) {
            force = 0.0;
        }
        if (force > cap) {
            force = cap;
        }
        pl->Fc[i] = force * cfg->motor_scale[i];
    }
    double im = pl->inv_m;
    pl->c[0] = f[0] * im + pl->kxy_m * wind[0];
    pl->c[1] = f[1] * im + pl->kxy_m * wind[1];
    pl->c[2] = f[2] * im + pl->kz_m * wind[2] - pl->g;
    pl->c[3] = t[0];
    pl->c[4] = t[1];
    pl->c[5] = t[2];
    pl->wind[0] = wind[0];
    pl->wind[1] = wind[1];
    pl->wind[2] = wind[2];
}

/* Total thrust and body torque of four rotor forces (plant.py _wrench). */
static void wrench(const hgdo_sim_config_t *cfg, const double F[4], double W[4])
{
    const double *cx = cfg->lever_x, *cy = cfg->lever_y, *cz = cfg->lever_z;
    double f1 = F[0], f2 = F[1], f3 = F[2], f4 = F[3];
    W[0] = f1 + f2 + f3 + f4;
    W[1] = cx[0] * f1 + cx[1] * f2 + cx[2] * f3 + cx[3] * f4;
    W[2] = cy[0] * f1 + cy[1] * f2 + cy[2] * f3 + cy[3] * f4;
    W[3] = cz[0] * f1 + cz[1] * f2 + cz[2] * f3 + cz[3] * f4;
}

/* Cheeseman-Bennett thrust ratio of each rotor at the attitude/height of state s. */
static double ground_effect_ratios(const hgdo_sim_config_t *cfg, const double *s, double k[4])
{
    double qw = s[6], qx = s[7], qy = s[8], qz = s[9];
    double r20 = 2.0 * (qx * qz - qw * qy);
    double r21 = 2.0 * (qy * qz + qw * qx);
    double sum = 0.0;
    for (int i = 0; i < 4; i++) {
        double z = s[2] - cfg->ground_z + r20 * cfg->rotor_x[i] + r21 * cfg->rotor_y[i];
        if (z < cfg->ge_height_min) {
            z = cfg->ge_height_min;
        }
        double r = cfg->rotor_radius / (4.0 * z);
        k[i] = 1.0 / (1.0 - r * r);
        sum += k[i];
    }
    return 0.25 * sum;
}

/* Wrench of the rotor forces F at state s, in ground effect. */
static void wrench_ge(const hgdo_sim_config_t *cfg, const double *s, const double F[4],
                      double W[4])
{
    double k[4], Fk[4];
    ground_effect_ratios(cfg, s, k);
    for (int i = 0; i < 4; i++) {
        Fk[i] = k[i] * F[i];
    }
    wrench(cfg, Fk, W);
}

/* RK4 right-hand side (plant.py _deriv) with thrust W[0] and rotor torque W[1..3]. */
static void deriv(const plant_t *pl, const double *s, const double W[4], double *d)
{
    double vx = s[3], vy = s[4], vz = s[5];
    double qw = s[6], qx = s[7], qy = s[8], qz = s[9];
    double wx = s[10], wy = s[11], wz = s[12];
    double T = W[0], tx = W[1], ty = W[2], tz = W[3];
    double ax0 = pl->c[0], ay0 = pl->c[1], az0 = pl->c[2];
    double tex = pl->c[3], tey = pl->c[4], tez = pl->c[5];
    double tm = T * pl->inv_m;
    double kxy = pl->kxy_m;
    d[0] = vx;
    d[1] = vy;
    d[2] = vz;
    d[3] = 2.0 * (qx * qz + qw * qy) * tm + ax0 - kxy * vx;
    d[4] = 2.0 * (qy * qz - qw * qx) * tm + ay0 - kxy * vy;
    d[5] = (1.0 - 2.0 * (qx * qx + qy * qy)) * tm + az0 - pl->kz_m * vz;
    d[6] = -0.5 * (qx * wx + qy * wy + qz * wz);
    d[7] = 0.5 * (qw * wx + qy * wz - qz * wy);
    d[8] = 0.5 * (qw * wy + qz * wx - qx * wz);
    d[9] = 0.5 * (qw * wz + qx * wy - qy * wx);
    if (pl->cp) {
        /* drag at the centre of pressure [0, 0, h] (body): tau = r x (R^T F_drag) */
        const hgdo_sim_config_t *cfg = pl->cfg;
        double fdx = -cfg->k_xy * (vx - pl->wind[0]);
        double fdy = -cfg->k_xy * (vy - pl->wind[1]);
        double fdz = -cfg->k_z * (vz - pl->wind[2]);
        double r00 = 1.0 - 2.0 * (qy * qy + qz * qz), r01 = 2.0 * (qx * qy - qw * qz);
        double r10 = 2.0 * (qx * qy + qw * qz), r11 = 1.0 - 2.0 * (qx * qx + qz * qz);
        double r20 = 2.0 * (qx * qz - qw * qy), r21 = 2.0 * (qy * qz + qw * qx);
        double fbx = r00 * fdx + r10 * fdy + r20 * fdz;
        double fby = r01 * fdx + r11 * fdy + r21 * fdz;
        tex += -cfg->cp_height * fby;
        tey += cfg->cp_height * fbx;
    }
    d[10] = (tx + tex) * pl->ij[0] + pl->cj[0] * wy * wz;
    d[11] = (ty + tey) * pl->ij[1] + pl->cj[1] * wz * wx;
    d[12] = (tz + tez) * pl->ij[2] + pl->cj[2] * wx * wy;
}

static void pack(const hgdo_sim_state_t *st, double *s)
{
    memcpy(s, st->p, 3 * sizeof(double));
    memcpy(s + 3, st->v, 3 * sizeof(double));
    memcpy(s + 6, st->q, 4 * sizeof(double));
    memcpy(s + 10, st->w, 3 * sizeof(double));
}

/* Stage wrench: rotor forces Fc + dF (ground effect at state s), or the relaxed wrench. */
static void stage_wrench(const plant_t *pl, const double *s, const double dF[4],
                         const double Wc[4], const double dW[4], double W[4])
{
    if (pl->ge) {
        double F[4];
        for (int i = 0; i < 4; i++) {
            F[i] = pl->Fc[i] + dF[i];
        }
        wrench_ge(pl->cfg, s, F, W);
    } else {
        for (int i = 0; i < 4; i++) {
            W[i] = Wc[i] + dW[i];
        }
    }
}

/* One step of dt with the held inputs (plant.py Plant.step). */
static void plant_step(plant_t *pl, hgdo_sim_state_t *st)
{
    double s[NS], s2[NS], k1[NS], k2[NS], k3[NS], k4[NS];
    double h = pl->h, hh = 0.5 * h, h6 = h / 6.0;
    pack(st, s);
    double Wc[4], dW[4] = {0.0, 0.0, 0.0, 0.0}, dF[4] = {0.0, 0.0, 0.0, 0.0};
    wrench(pl->cfg, pl->Fc, Wc);
    if (pl->lag) {
        double W0[4];
        wrench(pl->cfg, st->F, W0);
        for (int i = 0; i < 4; i++) {
            dW[i] = W0[i] - Wc[i];
            dF[i] = st->F[i] - pl->Fc[i];
        }
    }
    double eh = pl->e_half;
    for (int sub = 0; sub < pl->cfg->substeps; sub++) {
        double ws[4], wm[4], we[4];
        double dFs[4], dFm[4], dFe[4], dWs[4], dWm[4], dWe[4];
        for (int i = 0; i < 4; i++) {
            dFs[i] = dF[i];
            dWs[i] = dW[i];
            if (pl->lag) {
                dF[i] *= eh;
                dW[i] *= eh;
            }
            dFm[i] = dF[i];
            dWm[i] = dW[i];
            if (pl->lag) {
                dF[i] *= eh;
                dW[i] *= eh;
            }
            dFe[i] = dF[i];
            dWe[i] = dW[i];
        }
        if (!pl->lag) {
            /* no lag: every stage sees the command */
            for (int i = 0; i < 4; i++) {
                dFs[i] = dFm[i] = dFe[i] = 0.0;
                dWs[i] = dWm[i] = dWe[i] = 0.0;
            }
        }
        stage_wrench(pl, s, dFs, Wc, dWs, ws);
        deriv(pl, s, ws, k1);
        for (int i = 0; i < NS; i++) {
            s2[i] = s[i] + hh * k1[i];
        }
        stage_wrench(pl, s2, dFm, Wc, dWm, wm);
        deriv(pl, s2, wm, k2);
        for (int i = 0; i < NS; i++) {
            s2[i] = s[i] + hh * k2[i];
        }
        stage_wrench(pl, s2, dFm, Wc, dWm, wm);
        deriv(pl, s2, wm, k3);
        for (int i = 0; i < NS; i++) {
            s2[i] = s[i] + h * k3[i];
        }
        stage_wrench(pl, s2, dFe, Wc, dWe, we);
        deriv(pl, s2, we, k4);
        for (int i = 0; i < NS; i++) {
            s[i] = s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
    memcpy(st->p, s, 3 * sizeof(double));
    memcpy(st->v, s + 3, 3 * sizeof(double));
    double qw = s[6], qx = s[7], qy = s[8], qz = s[9];
    double n = 1.0 / sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    st->q[0] = qw * n;
    st->q[1] = qx * n;
    st->q[2] = qy * n;
    st->q[3] = qz * n;
    memcpy(st->w, s + 10, 3 * sizeof(double));
    if (pl->lag) {
        double e = pl->e_dt;
        for (int i = 0; i < 4; i++) {
            st->F[i] = pl->Fc[i] + (st->F[i] - pl->Fc[i]) * e;
        }
    } else {
        memcpy(st->F, pl->Fc, 4 * sizeof(double));
    }
    pl->t += pl->cfg->dt;
}

/* ---- read-outs (plant.py properties) -------------------------------------------------- */

static void eta_from_q(const double q[4], double eta[3])
{
    double qw = q[0], qx = q[1], qy = q[2], qz = q[3];
    double r21 = 2.0 * (qy * qz + qw * qx);
    double r22 = 1.0 - 2.0 * (qx * qx + qy * qy);
    double r20 = 2.0 * (qx * qz - qw * qy);
    double r10 = 2.0 * (qx * qy + qw * qz);
    double r00 = 1.0 - 2.0 * (qy * qy + qz * qz);
    eta[0] = atan2(r21, r22);
    eta[1] = atan2(-r20, hypot(r21, r22));
    eta[2] = atan2(r10, r00);
}

/* Actual wrench (ground effect included) and the state derivative at the held inputs. */
static void state_deriv(const plant_t *pl, const hgdo_sim_state_t *st, double *s, double *d)
{
    double W[4];
    pack(st, s);
    if (pl->ge) {
        wrench_ge(pl->cfg, s, st->F, W);
    } else {
        wrench(pl->cfg, st->F, W);
    }
    deriv(pl, s, W, d);
}

/* True disturbances of the controller's model (plant.py d1_true/d2_true with the rotors'
   nominal thrust and torque): d1 = p'' + g e3 - b T/m, d2 = eta'' - f2(eta') - tau/J. */
static void true_disturbances(const plant_t *pl, const hgdo_sim_state_t *st, double d1[3],
                              double d2[3])
{
    double s[NS], d[NS], Wn[4], eta[3];
    state_deriv(pl, st, s, d);
    wrench(pl->cfg, st->F, Wn);
    double w = st->q[0], x = st->q[1], y = st->q[2], z = st->q[3];
    double tm = Wn[0] * pl->inv_m;
    double b[3] = {2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)};
    double gv[3] = {0.0, 0.0, pl->g};
    for (int i = 0; i < 3; i++) {
        d1[i] = d[3 + i] + gv[i] - b[i] * tm;
    }
    eta_from_q(st->q, eta);
    double sp = sin(eta[0]), cp = cos(eta[0]), stt = sin(eta[1]), ct = cos(eta[1]);
    double wx = st->w[0], wy = st->w[1], wz = st->w[2];
    double dwx = d[10], dwy = d[11], dwz = d[12];
    double tt = stt / ct;
    double a = sp * wy + cp * wz;
    double bb = cp * wy - sp * wz;
    double phid = wx + tt * a;
    double thd = bb;
    double ict2 = 1.0 / (ct * ct);
    double hd0 = tt * bb * phid + a * ict2 * thd;
    double hd1 = -a * phid;
    double hd2 = bb / ct * phid + a * stt * ict2 * thd;
    double da = sp * dwy + cp * dwz;
    double edd[3] = {hd0 + dwx + tt * da, hd1 + cp * dwy - sp * dwz, hd2 + da / ct};
    /* f2 at the true eta' (plant.py _eta_dot_tuple) */
    double pd = wx + tt * a, td = cp * wy - sp * wz, sd = a / ct;
    double f2[3] = {pl->cj[0] * td * sd, pl->cj[1] * pd * sd, pl->cj[2] * pd * td};
    for (int i = 0; i < 3; i++) {
        d2[i] = edd[i] - f2[i] - Wn[1 + i] * pl->ij[i];
    }
}

/* ---- environment ---------------------------------------------------------------------- */

static const double ZERO3[3] = {0.0, 0.0, 0.0};

static const double *row3(const double *a, int64_t k)
{
    return a ? a + 3 * k : ZERO3;
}

static void total_wind(const hgdo_sim_config_t *cfg, const hgdo_sim_inputs_t *in, int64_t k,
                       const double p[3], double wind[3])
{
    const double *amb = row3(in->wind, k);
    wind[0] = amb[0];
    wind[1] = amb[1];
    wind[2] = amb[2];
    if (!cfg->fan) {
        return;
    }
    double r[3] = {p[0] - cfg->fan_origin[0], p[1] - cfg->fan_origin[1],
                   p[2] - cfg->fan_origin[2]};
    double a = r[0] * cfg->fan_dir[0] + r[1] * cfg->fan_dir[1] + r[2] * cfg->fan_dir[2];
    if (!(a >= 0.0)) {
        return; /* behind the fan */
    }
    double r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2] - a * a;
    if (r2 < 0.0) {
        r2 = 0.0;
    }
    double profile = exp(-0.5 * r2 / (cfg->fan_radius * cfg->fan_radius)) /
                     (1.0 + a / cfg->fan_length);
    const double *gust = row3(in->fan_gust, k);
    for (int i = 0; i < 3; i++) {
        wind[i] += profile * (cfg->fan_speed * cfg->fan_dir[i] + gust[i]);
    }
}

static int state_ok(const hgdo_sim_config_t *cfg, const hgdo_sim_state_t *st)
{
    for (int i = 0; i < 3; i++) {
        if (!isfinite(st->p[i]) || fabs(st->p[i]) > cfg->diverge_m || !isfinite(st->v[i]) ||
            !isfinite(st->w[i])) {
            return 0;
        }
    }
    for (int i = 0; i < 4; i++) {
        if (!isfinite(st->q[i])) {
            return 0;
        }
    }
    return 1;
}

/* ---- firmware units (hgdo.firmware.fill_state / fill_setpoint / power_distribution) ----- */

static void fill_state(state_t *state, sensorData_t *sensors, const double pos[3],
                       const double vel[3], const double eta[3], const double gyro[3],
                       const double acc[3])
{
    double phi = eta[0], theta = eta[1], psi = eta[2];
    state->attitude.roll = (float)(phi * RAD_TO_DEG);
    state->attitude.pitch = (float)(-(theta * RAD_TO_DEG));
    state->attitude.yaw = (float)(psi * RAD_TO_DEG);
    double cr = cos(phi / 2), sr = sin(phi / 2);
    double cp = cos(theta / 2), sp = sin(theta / 2);
    double cy = cos(psi / 2), sy = sin(psi / 2);
    double qw = cr * cp * cy + sr * sp * sy, qx = sr * cp * cy - cr * sp * sy;
    double qy = cr * sp * cy + sr * cp * sy, qz = cr * cp * sy - sr * sp * cy;
    state->attitudeQuaternion.x = (float)qx;
    state->attitudeQuaternion.y = (float)qy;
    state->attitudeQuaternion.z = (float)qz;
    state->attitudeQuaternion.w = (float)qw;
    state->position.x = (float)pos[0];
    state->position.y = (float)pos[1];
    state->position.z = (float)pos[2];
    state->velocity.x = (float)vel[0];
    state->velocity.y = (float)vel[1];
    state->velocity.z = (float)vel[2];
    state->acc.x = (float)(acc[0] / FW_GRAVITY);
    state->acc.y = (float)(acc[1] / FW_GRAVITY);
    state->acc.z = (float)(acc[2] / FW_GRAVITY);
    sensors->gyro.x = (float)(gyro[0] * RAD_TO_DEG);
    sensors->gyro.y = (float)(gyro[1] * RAD_TO_DEG);
    sensors->gyro.z = (float)(gyro[2] * RAD_TO_DEG);
    /* specific force in the body frame, R^T (a + g e3), R of the measured attitude */
    double fx = acc[0], fy = acc[1], fz = acc[2] + FW_GRAVITY;
    double r00 = 1.0 - 2.0 * (qy * qy + qz * qz), r01 = 2.0 * (qx * qy - qw * qz);
    double r02 = 2.0 * (qx * qz + qw * qy), r10 = 2.0 * (qx * qy + qw * qz);
    double r11 = 1.0 - 2.0 * (qx * qx + qz * qz), r12 = 2.0 * (qy * qz - qw * qx);
    double r20 = 2.0 * (qx * qz - qw * qy), r21 = 2.0 * (qy * qz + qw * qx);
    double r22 = 1.0 - 2.0 * (qx * qx + qy * qy);
    sensors->acc.x = (float)((r00 * fx + r10 * fy + r20 * fz) / FW_GRAVITY);
    sensors->acc.y = (float)((r01 * fx + r11 * fy + r21 * fz) / FW_GRAVITY);
    sensors->acc.z = (float)((r02 * fx + r12 * fy + r22 * fz) / FW_GRAVITY);
}

static void fill_setpoint(setpoint_t *sp, const hgdo_sim_inputs_t *in, int64_t k)
{
    memset(sp, 0, sizeof *sp);
    setpoint_mode_t *m = &sp->mode;
    m->x = m->y = m->z = m->roll = m->pitch = m->yaw = m->quat = modeDisable;
    int32_t mode = in->sp_mode ? in->sp_mode[k] : 1;
    if (mode != 1) {
        return; /* the null setpoint */
    }
    m->x = m->y = m->z = modeAbs;
    m->yaw = modeAbs;
    const double *p = row3(in->sp_pos, k), *v = row3(in->sp_vel, k), *a = row3(in->sp_acc, k);
    sp->position.x = (float)p[0];
    sp->position.y = (float)p[1];
    sp->position.z = (float)p[2];
    sp->velocity.x = (float)v[0];
    sp->velocity.y = (float)v[1];
    sp->velocity.z = (float)v[2];
    sp->acceleration.x = (float)a[0];
    sp->acceleration.y = (float)a[1];
    sp->acceleration.z = (float)a[2];
    sp->attitude.yaw = (float)((in->sp_yaw ? in->sp_yaw[k] : 0.0) * RAD_TO_DEG);
}

static double clip01(double x)
{
    /* np.clip keeps NaN; the plant then treats it as 0 */
    return (x < 0.0) ? 0.0 : ((x > 1.0) ? 1.0 : x);
}

static void power_distribution(const control_t *control, double motor[4])
{
    if (control->controlMode == controlModeForceTorque) {
        double arm = 0.707106781 * FW_ARM_LENGTH_M;
        double r = 0.25 / arm * (double)control->torqueX;
        double p = 0.25 / arm * (double)control->torqueY;
        double t = 0.25 * (double)control->thrustSi;
        double y = 0.25 * (double)control->torqueZ / FW_THRUST2TORQUE_M;
        double f[4] = {t - r - p - y, t - r + p + y, t + r + p - y, t + r - p + y};
        for (int i = 0; i < 4; i++) {
            motor[i] = clip01(((f[i] > 0.0) ? f[i] : 0.0) / FW_THRUST_MAX_N);
        }
    } else if (control->controlMode == controlModeForce) {
        for (int i = 0; i < 4; i++) {
            motor[i] = clip01((double)control->normalizedForces[i]);
        }
    } else {
        for (int i = 0; i < 4; i++) {
            motor[i] = 0.0; /* not a mode the adapter writes */
        }
    }
}

static void put3(double *dst, int64_t k, const double v[3])
{
    if (dst) {
        dst[3 * k] = v[0];
        dst[3 * k + 1] = v[1];
        dst[3 * k + 2] = v[2];
    }
}

static void put3f(double *dst, int64_t k, const float v[3])
{
    if (dst) {
        dst[3 * k] = (double)v[0];
        dst[3 * k + 1] = (double)v[1];
        dst[3 * k + 2] = (double)v[2];
    }
}

/* ---- public entry points -------------------------------------------------------------- */

void hgdo_sim_config_default(hgdo_sim_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->dt = 1e-3;
    cfg->substeps = 1;
    cfg->mass = 0.028;
    cfg->inertia[0] = 1.4e-5;
    cfg->inertia[1] = 1.4e-5;
    cfg->inertia[2] = 2.17e-5;
    cfg->gravity = 9.81;
    double a = 0.046 / sqrt(2.0), k = 0.0069929;
    const double lx[4] = {-a, -a, a, a}, ly[4] = {-a, a, a, -a}, lz[4] = {-k, k, -k, k};
    const double rx[4] = {a, -a, -a, a}, ry[4] = {-a, -a, a, a};
    memcpy(cfg->lever_x, lx, sizeof lx);
    memcpy(cfg->lever_y, ly, sizeof ly);
    memcpy(cfg->lever_z, lz, sizeof lz);
    memcpy(cfg->rotor_x, rx, sizeof rx);
    memcpy(cfg->rotor_y, ry, sizeof ry);
    cfg->thrust_max_per_motor = 0.12;
    cfg->rotor_radius = 0.0225;
    cfg->ge_height_min = 0.5 * 0.0225;
    cfg->fan_dir[0] = 1.0;
    cfg->fan_radius = 0.2;
    cfg->fan_length = 1.0;
    cfg->state_hold_ticks = 1;
    cfg->first_tick = 1u;
    cfg->diverge_m = 1.0e3;
    for (int i = 0; i < 4; i++) {
        cfg->motor_scale[i] = 1.0;
    }
}

int64_t hgdo_sim_fly(const hgdo_sim_config_t *cfg, hgdo_sim_state_t *state,
                     const hgdo_sim_inputs_t *in, hgdo_sim_record_t *rec, int64_t n)
{
    plant_t pl;
    if (cfg == NULL || state == NULL || in == NULL || rec == NULL || n < 0 ||
        plant_setup(&pl, cfg) != 0) {
        return -1;
    }
    /* plant.py reset(): command = current rotor forces, no external input */
    double u0[4];
    for (int i = 0; i < 4; i++) {
        u0[i] = state->F[i] / pl.fmax;
    }
    plant_inputs(&pl, u0, ZERO3, ZERO3, ZERO3);
    memcpy(pl.Fc, state->F, sizeof pl.Fc);

    control_t control;
    setpoint_t setpoint;
    sensorData_t sensors;
    state_t fw_state;
    memset(&control, 0, sizeof control);
    memset(&sensors, 0, sizeof sensors);
    memset(&fw_state, 0, sizeof fw_state);
    double pos[3] = {0.0, 0.0, 0.0}, vel[3] = {0.0, 0.0, 0.0}, eta[3] = {0.0, 0.0, 0.0};
    /* sensing chain (plant.py Sensing): lagged estimate, gyro biquad in direct form II */
    int lag_est = cfg->estimate_tau > 0.0, lpf = cfg->gyro_lpf_hz > 0.0;
    double c_est = lag_est ? 1.0 - exp(-cfg->dt / cfg->estimate_tau) : 1.0;
    double est_p[3], est_v[3], gd1[3] = {0.0, 0.0, 0.0}, gd2[3] = {0.0, 0.0, 0.0};
    double b0 = 0.0, b1 = 0.0, b2 = 0.0, a1 = 0.0, a2 = 0.0;
    memcpy(est_p, state->p, sizeof est_p);
    memcpy(est_v, state->v, sizeof est_v);
    if (lpf) {
        double ohm = tan(SIM_PI * cfg->gyro_lpf_hz * cfg->dt);
        double c = 1.0 + 2.0 * cos(SIM_PI / 4.0) * ohm + ohm * ohm;
        b0 = ohm * ohm / c;
        b1 = 2.0 * b0;
        b2 = b0;
        a1 = 2.0 * (ohm * ohm - 1.0) / c;
        a2 = (1.0 - 2.0 * cos(SIM_PI / 4.0) * ohm + ohm * ohm) / c;
    }
    for (int64_t k = 0; k < n; k++) {
        double s[NS], d[NS];
        if (lag_est) {
            for (int i = 0; i < 3; i++) {
                est_p[i] = est_p[i] + c_est * (state->p[i] - est_p[i]);
                est_v[i] = est_v[i] + c_est * (state->v[i] - est_v[i]);
            }
        }
        if (k % cfg->state_hold_ticks == 0) {
            eta_from_q(state->q, eta);
            const double *np_ = row3(in->noise_pos, k), *nv = row3(in->noise_vel, k);
            const double *ne = row3(in->noise_eta, k);
            const double *sp_ = lag_est ? est_p : state->p, *sv = lag_est ? est_v : state->v;
            for (int i = 0; i < 3; i++) {
                pos[i] = sp_[i] + np_[i];
                vel[i] = sv[i] + nv[i];
                eta[i] = eta[i] + ne[i];
            }
        }
        const double *ng = row3(in->noise_gyro, k);
        double gyro[3] = {state->w[0] + ng[0], state->w[1] + ng[1], state->w[2] + ng[2]};
        if (lpf) {
            for (int i = 0; i < 3; i++) {
                double d0 = gyro[i] - gd1[i] * a1 - gd2[i] * a2;
                gyro[i] = d0 * b0 + gd1[i] * b1 + gd2[i] * b2;
                gd2[i] = gd1[i];
                gd1[i] = d0;
            }
        }
        state_deriv(&pl, state, s, d); /* plant.acceleration at the held inputs */
        fill_state(&fw_state, &sensors, pos, vel, eta, gyro, d + 3);
        fill_setpoint(&setpoint, in, k);
        controllerOutOfTree(&control, &setpoint, &sensors, &fw_state,
                            (stabilizerStep_t)(cfg->first_tick + (uint32_t)k));
        const hgdo_output_t *out = hgdo_adapter_output();
        double motor[4], wind[3];
        power_distribution(&control, motor);
        total_wind(cfg, in, k, state->p, wind);
        plant_inputs(&pl, motor, row3(in->force, k), row3(in->torque, k), wind);
        plant_step(&pl, state);

        double d1[3], d2[3], e[3];
        true_disturbances(&pl, state, d1, d2);
        eta_from_q(state->q, e);
        put3(rec->position, k, state->p);
        put3(rec->velocity, k, state->v);
        put3(rec->eta, k, e);
        put3(rec->omega, k, state->w);
        if (rec->motor) {
            memcpy(rec->motor + 4 * k, motor, sizeof motor);
        }
        if (rec->thrust) {
            rec->thrust[k] = (double)out->thrust_n;
        }
        put3f(rec->torque, k, out->torque_nm);
        put3f(rec->dhat1, k, out->dhat1_mps2);
        put3f(rec->dhat2, k, out->dhat2_radps2);
        put3(rec->d1_true, k, d1);
        put3(rec->d2_true, k, d2);
        put3f(rec->eta_cmd, k, out->eta_cmd_rad);
        put3(rec->wind_total, k, wind);
        if (rec->ge_ratio) {
            double kge[4];
            pack(state, s);
            rec->ge_ratio[k] = pl.ge ? ground_effect_ratios(cfg, s, kge) : 1.0;
        }
        if (rec->status) {
            rec->status[k] = out->status;
        }
        if (!state_ok(cfg, state)) {
            return k + 1;
        }
    }
    return n;
}

int64_t hgdo_sim_plant_run(const hgdo_sim_config_t *cfg, hgdo_sim_state_t *state,
                           const double *motor, const hgdo_sim_inputs_t *in, double *states,
                           double *d1_true, double *d2_true, int64_t n)
{
    plant_t pl;
    if (cfg == NULL || state == NULL || motor == NULL || in == NULL || n < 0 ||
        plant_setup(&pl, cfg) != 0) {
        return -1;
    }
    for (int64_t k = 0; k < n; k++) {
        double wind[3];
        total_wind(cfg, in, k, state->p, wind);
        plant_inputs(&pl, motor + 4 * k, row3(in->force, k), row3(in->torque, k), wind);
        plant_step(&pl, state);
        if (states) {
            double *row = states + 17 * k;
            memcpy(row, state->p, 3 * sizeof(double));
            memcpy(row + 3, state->v, 3 * sizeof(double));
            memcpy(row + 6, state->q, 4 * sizeof(double));
            memcpy(row + 10, state->w, 3 * sizeof(double));
            memcpy(row + 13, state->F, 4 * sizeof(double));
        }
        if (d1_true || d2_true) {
            double d1[3], d2[3];
            true_disturbances(&pl, state, d1, d2);
            put3(d1_true, k, d1);
            put3(d2_true, k, d2);
        }
    }
    return n;
}
