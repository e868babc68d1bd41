#!/usr/bin/env python3
"""Reproducible tuning of the "crazyflie" preset (csrc/hgdo_controller.c, docs/tuning.md).

Three stages, all deterministic (fixed seeds, fixed grids); the script only prints, it writes
no file:

A. Linear screening. An approximate continuous-time model of each loop (motor lag, the
   sample-and-hold delays of the 100 Hz state estimate and the 500 Hz inner loop, the HGDO with
   its motor model, the reference filter and the feed-forward it produces) gives the peak
   sensitivity Ms = max |1/(1 + L)| of the attitude, x/y and z loops at motor lags 20, 30, 50
   and 70 ms, and a predicted lemniscate error for the paper's sinusoidal disturbance. Gain sets
   with Ms <= 2.0 in every loop at every lag (gain margin >= 2, phase margin >= 29 deg) are
   ranked by the predicted error.
B. Simulation. B1: an attitude-mode step (2.9 deg) at 30 and 70 ms for a grid of attitude
   gains and observer motor models; sets with overshoot <= 10 % at 30 ms and <= 25 % at 70 ms
   (and Ms <= 2.0) are kept. B2: each kept set is completed by the linear model with the x/y
   and z gains of best predicted error under Ms <= 2.0. The best of A and B2, the old preset and
   single-knob variations of the best B2 set are then flown at 30 and 70 ms (Crazyflie sensor
   noise, 100 Hz state estimate). Selection rule: 0.3 m x step overshoot < 20 %, attitude-step
   overshoot <= 10 % / 25 %, hover differential motor std <= 0.030 at 30 ms, no motor pinned at
   0 or 1 for more than 1 % of the time, Ms <= 2.0; among those the lowest mean of the
   lemniscate RMS (x, y, z) and the constant-push RMS at both lags wins.
C. Full metrics of the old and the selected preset at 20, 30, 50 and 70 ms, the selected
   preset with the observer's motor model off and with the observer off (SMC only), a few
   plants outside the design range, the bandwidths, and the C code of the selected numbers.

D/E. (--envelope) The robustness envelope of issue 13: the linear model over motor lag
   20-150 ms and the law's inertia/mass off by +-30 %/+-20 %, and a Monte Carlo of each
   candidate over the `envelope` scenario (hgdo-sim montecarlo, the same seeds for all).

Run:  python tools/tune_crazyflie.py [--jobs 2]     (about 3 min on 2 cores)
      python tools/tune_crazyflie.py --envelope [--flights 200] [--scheduler ADDRESS]
Every stage's flights go through hgdo.montecarlo's executor: local processes (--jobs) or a
Dask cluster (--scheduler, or DASK_SCHEDULER_ADDRESS).
"""
from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
import numpy as np

from hgdo import Params, montecarlo, scenarios, sim
from hgdo.controller.core import Setpoint
from hgdo.simulation.plant import PlantParams

LAGS = (0.02, 0.03, 0.05, 0.07)
NOISE = sim.SensorNoise.crazyflie()
PLANT = PlantParams.crazyflie()          # m 0.029 kg, Foerster J and drag, lag set per run
G = 9.81
MS_MAX = 2.0                             # robustness bound used in stages A and B

# The preset as it was before this tuning (kept here so the baseline row stays reproducible).
BASELINE = dict(
    lambda1=(1.5, 1.5, 1.5), k1=(0.5, 0.5, 0.5), gain_l1=(2.0, 2.0, 2.5), mu1=(0.5, 0.5, 0.5),
    lambda2=(6.0, 6.0, 4.0), k2=(10.0, 10.0, 5.0), gain_l2=(12.0, 12.0, 6.0),
    mu2=(1.0, 1.0, 1.0), eps1=0.05, eps2=0.05, motor_tau_s=0.03,
    dhat1_limit_mps2=0.5 * G, dhat2_limit_radps2=200.0)

# The preset tuned for 20-70 ms (docs/tuning.md), the "before" of the envelope (stage E).
BASELINE_ENV = dict(
    lambda1=(2.0, 2.0, 2.5), k1=(0.4, 0.4, 0.4), gain_l1=(1.2, 1.2, 2.2), mu1=(0.5, 0.5, 0.5),
    lambda2=(4.0, 4.0, 4.0), k2=(3.0, 3.0, 2.0), gain_l2=(5.0, 5.0, 3.0),
    mu2=(1.0, 1.0, 1.0), eps1=0.06, eps2=0.01, motor_tau_s=0.05,
    dhat1_limit_mps2=0.5 * G, dhat2_limit_radps2=200.0)


# ---- gain parameterisation ----------------------------------------------------------------
#
# In its linear region (|s| < mu) the SMC law is a PD on the error: e'' + (lam + K) e' +
# lam K e = (disturbance residual), with K = k/mu + L. The screening works with (lam, K); the
# preset splits K into a bounded switching part k sat(s/mu) (at most k_max) and a linear
# part L, so that large errors (|s| > mu) meet a gentler gain.

def gains(lam2, K2, eps2, tm, lam1, K1, eps1, lam1z, K1z, yaw=(4.0, 5.0)) -> dict:
    def split(K, mu, k_max):
        k = min(k_max, 0.4 * K * mu)
        return round(k, 4), round(K - k / mu, 4)
    k2, l2 = split(K2, 1.0, 3.0)
    k2y, l2y = split(yaw[1], 1.0, 2.0)
    k1, l1 = split(K1, 0.5, 0.4)
    k1z, l1z = split(K1z, 0.5, 0.4)
    return dict(
        lambda1=(lam1, lam1, lam1z), k1=(k1, k1, k1z), gain_l1=(l1, l1, l1z),
        mu1=(0.5, 0.5, 0.5), lambda2=(lam2, lam2, yaw[0]), k2=(k2, k2, k2y),
        gain_l2=(l2, l2, l2y), mu2=(1.0, 1.0, 1.0), eps1=eps1, eps2=eps2, motor_tau_s=tm,
        dhat1_limit_mps2=0.5 * G, dhat2_limit_radps2=200.0)


def to_params(d: dict) -> Params:
    return Params.preset("crazyflie").replace(**{k: (tuple(v) if isinstance(v, (list, tuple))
                                                     else v) for k, v in d.items()})


def lin_of(d: dict) -> dict:
    """(lam, K) per loop of a preset dict, for the linear model (x/y and roll/pitch: axis 0)."""
    K = lambda k, mu, l, i: k[i] / mu[i] + l[i]
    return dict(lam2=d["lambda2"][0], K2=K(d["k2"], d["mu2"], d["gain_l2"], 0),
                lam2y=d["lambda2"][2], K2y=K(d["k2"], d["mu2"], d["gain_l2"], 2),
                eps2=d["eps2"], tm=d["motor_tau_s"],
                lam1=d["lambda1"][0], K1=K(d["k1"], d["mu1"], d["gain_l1"], 0),
                lam1z=d["lambda1"][2], K1z=K(d["k1"], d["mu1"], d["gain_l1"], 2),
                eps1=d["eps1"])


# ---- A. linear model ----------------------------------------------------------------------
#
# Delays (from the simulation's timing, sim.fly + hgdo_step): inner loop zero-order hold 1 ms;
# attitude estimate held at 100 Hz (mean age 5 ms, the gyro is fresh); the outer loop runs
# 9 ms after the state sample and holds its output 10 ms (5 ms); the position HGDO compares a
# velocity increment centred 14 ms back with the model acceleration centred 11 ms (x/y, through
# the measured tilt) or 10 ms (z, through the thrust model) back. The reference filter's
# feed-forward x3d'' is sampled after the filter has already taken the command step, so each
# command step loses dt_in wn^2/2 of rate (kappa): with a weak attitude PD this shows as a slow
# tail after every command change.

W = np.logspace(-1, 2.7, 900)
S = 1j * W
PAPER_COMPONENTS = [(0.05, 8 * np.pi), (0.05, 2.5 * np.pi), (0.075, 2 * np.pi),
                    (0.1, 0.4 * np.pi), (0.05, 0.2 * np.pi), (0.025, 0.08 * np.pi),
                    (0.05, 0.07 * np.pi), (0.025, 0.05 * np.pi)]   # (m/s^2, rad/s)
SD = 1j * np.array([w for _, w in PAPER_COMPONENTS])
AD = np.array([a for a, _ in PAPER_COMPONENTS])


def _d(s, t):
    return np.exp(-s * t)


def lin_attitude(s, lam, K, eps, tm, tau, wn=40.0, dt_in=2e-3, gain=1.0):
    """Loop gain at the actuator and command -> angle response of one attitude axis."""
    Gm = 1.0 / (tm * s + 1.0) if tm > 0 else 1.0
    F = 1.0 / (eps * s + 1.0)
    Kd, Kp = lam + K, lam * K
    P = gain * _d(s, 1e-3) / ((tau * s + 1.0) * s ** 2)     # gain: J_law / J_plant
    Cy = Kd * s + Kp * _d(s, 5e-3) + F * s ** 2          # PD on the estimate + HGDO
    M = 1.0 - F * Gm * _d(s, 1e-3)                        # HGDO's own model loop
    R = wn ** 2 / (s + wn) ** 2
    kappa = dt_in * wn ** 2 / 2.0
    T = P * ((s ** 2 + Kd * s + Kp) * R - kappa * s) / (M + P * Cy)
    return P * Cy / M, T


def lin_xy(s, T_att, lam, K, eps, gain=1.0):
    """Loop gain, step response (setpoint only) and disturbance -> error of the x/y loop."""
    Kd, Kp = lam + K, lam * K
    F = 1.0 / (eps * s + 1.0)
    C = (Kd * s + Kp) * _d(s, 9e-3)
    A = gain * _d(s, 5e-3) * T_att                          # gain: m_law / m_plant
    L = A * (C / s ** 2 + F * (_d(s, 14e-3) - _d(s, 11e-3)))
    step = A * Kp * _d(s, 9e-3) / s ** 2 / (1.0 + L)
    y = -A * (C / s ** 2 + F * _d(s, 14e-3)) / (1.0 + L)
    return L, step, (1.0 + y) / s ** 2


def lin_z(s, lam, K, eps, tm, tau, gain=1.0):
    Kd, Kp = lam + K, lam * K
    Gm = 1.0 / (tm * s + 1.0) if tm > 0 else 1.0
    F = 1.0 / (eps * s + 1.0)
    C = (Kd * s + Kp) * _d(s, 9e-3)
    P = gain * _d(s, 6e-3) / (tau * s + 1.0)
    M = 1.0 - F * _d(s, 10e-3) * Gm
    N = C / s ** 2 + F * _d(s, 14e-3)
    L = P * N / M
    step = P * Kp * _d(s, 9e-3) / s ** 2 / (M + P * N)
    X = (P * (-N / (M + P * N)) + 1.0) / s ** 2            # disturbance -> z error
    return L, step, X


def ms(L):
    return float(np.abs(1.0 / (1.0 + L)).max())


def crossover(L):
    idx = np.nonzero(np.diff(np.sign(np.abs(L) - 1.0)))[0]
    return float(W[idx[-1]]) if len(idx) else float("nan")


def bandwidth(T):
    idx = np.nonzero(np.abs(T) < 1.0 / math.sqrt(2.0))[0]
    return float(W[idx[0]]) if len(idx) else float("nan")


def rms_pred(X):
    return float(np.sqrt(np.sum(AD ** 2 * np.abs(X) ** 2 / 2.0)) * 1e3)


def linear_report(p: dict) -> list:
    """Per lag: Ms (att, yaw, x, z), bandwidths, predicted lemniscate RMS (x, z)."""
    rows = []
    for tau in LAGS:
        La, Ta = lin_attitude(S, p["lam2"], p["K2"], p["eps2"], p["tm"], tau)
        Ly, _ = lin_attitude(S, p["lam2y"], p["K2y"], p["eps2"], p["tm"], tau)
        Lx, Tx, _ = lin_xy(S, Ta, p["lam1"], p["K1"], p["eps1"])
        Lz, Tz, _ = lin_z(S, p["lam1z"], p["K1z"], p["eps1"], p["tm"], tau)
        _, Tad = lin_attitude(SD, p["lam2"], p["K2"], p["eps2"], p["tm"], tau)
        _, _, Xd = lin_xy(SD, Tad, p["lam1"], p["K1"], p["eps1"])
        _, _, Zd = lin_z(SD, p["lam1z"], p["K1z"], p["eps1"], p["tm"], tau)
        rows.append(dict(tau=tau, ms_att=ms(La), ms_yaw=ms(Ly), ms_x=ms(Lx), ms_z=ms(Lz),
                         wc_att=crossover(La), bw_att=bandwidth(Ta), wc_x=crossover(Lx),
                         bw_x=bandwidth(Tx), wc_z=crossover(Lz), bw_z=bandwidth(Tz),
                         rms_x=rms_pred(Xd), rms_z=rms_pred(Zd)))
    return rows


def worst_ms(rows) -> float:
    return max(max(r["ms_att"], r["ms_yaw"], r["ms_x"], r["ms_z"]) for r in rows)


def stage_a(eps1=0.06, yaw=(4.0, 5.0), top=5):
    print("A. Linear screening (Ms <= %.1f in every loop at every lag, eps1 = %g s)" % (MS_MAX, eps1))
    inner = []
    for lam2, K2, eps2, tm in itertools.product((2, 3, 4, 5, 6, 8), (4, 6, 8, 10, 13, 16, 20, 25),
                                                (0.01, 0.02, 0.05),
                                                (0.0, 0.03, 0.04, 0.05, 0.06, 0.07)):
        if lam2 > K2:          # (lam, K) and (K, lam) are the same linear loop
            continue
        Ts, ok = [], True
        for tau in LAGS:
            La, Ta = lin_attitude(S, lam2, K2, eps2, tm, tau)
            Ly, _ = lin_attitude(S, yaw[0], yaw[1], eps2, tm, tau)
            if ms(La) > MS_MAX or ms(Ly) > MS_MAX:
                ok = False
                break
            Ts.append((Ta, lin_attitude(SD, lam2, K2, eps2, tm, tau)[1]))
        if ok:
            inner.append((lam2, K2, eps2, tm, Ts))
    # z: the stiffest z PD with Ms <= MS_MAX for each motor model (best predicted z RMS)
    zbest = {}
    for tm in sorted({c[3] for c in inner}):
        best = None
        for lz, Kz in itertools.product((1.5, 2.0, 2.5, 3.0), (1.5, 2.0, 2.5, 3.0)):
            if lz > Kz:
                continue
            rows = [lin_z(S, lz, Kz, eps1, tm, tau) for tau in LAGS]
            if max(ms(r[0]) for r in rows) > MS_MAX:
                continue
            pred = max(rms_pred(lin_z(SD, lz, Kz, eps1, tm, tau)[2]) for tau in LAGS)
            if best is None or pred < best[0]:
                best = (pred, lz, Kz)
        zbest[tm] = best
    found = []
    for lam2, K2, eps2, tm, Ts in inner:
        if zbest.get(tm) is None:
            continue
        for lam1, K1 in itertools.product((1.5, 2.0, 2.5, 3.0), (1.5, 2.0, 2.5, 3.0)):
            if lam1 > K1:
                continue
            ok, preds = True, []
            for (Ta, Tad) in Ts:
                if ms(lin_xy(S, Ta, lam1, K1, eps1)[0]) > MS_MAX:
                    ok = False
                    break
                preds.append(rms_pred(lin_xy(SD, Tad, lam1, K1, eps1)[2]))
            if ok:
                found.append((max(preds), lam2, K2, eps2, tm, lam1, K1) + zbest[tm][1:])
    found.sort()
    print(f"   {len(inner)} attitude sets pass, {len(found)} complete sets pass; simulated next: "
          f"the {top} best by predicted lemniscate x RMS (worst lag, no noise) and the best for "
          f"each motor model tm:")
    print("   rank  lam2   K2  eps2    tm | lam1   K1 | lam1z  K1z | pred x [mm]")
    chosen = found[:top]
    for tm in sorted({r[4] for r in found}):
        best_tm = next(r for r in found if r[4] == tm)
        if best_tm not in chosen:
            chosen.append(best_tm)
    picks = []
    for r in chosen:
        picks.append(gains(r[1], r[2], r[3], r[4], r[5], r[6], eps1, r[7], r[8], yaw))
        print(f"   {len(picks):4d} {r[1]:5g} {r[2]:4g} {r[3]:5g} {r[4]:5g} | {r[5]:4g} {r[6]:4g} |"
              f" {r[7]:5g} {r[8]:4g} | {r[0]:6.2f}")
    return picks


# ---- B/C. simulation metrics --------------------------------------------------------------

def _pinned(f):
    return float(np.mean(((f.motor <= 1e-3) | (f.motor >= 1.0 - 1e-3)).any(axis=1)))


def _rise(t, y, t0=0.0):
    """10-90 % rise time of a normalised step response starting at t0."""
    sel = t >= t0
    tt, yy = t[sel], y[sel]
    i10, i90 = np.argmax(yy >= 0.1), np.argmax(yy >= 0.9)
    return float(tt[i90] - tt[i10]) if yy.max() >= 0.9 else float("nan")


def t_lemniscate(par, tau):
    pp = PLANT.replace(motor_tau=tau)
    f = sim.fly(par, pp, 20.0, sim.lemniscate, force_fn=sim.sinusoidal_force(pp.mass),
                state_rate_hz=100, noise=NOISE, seed=1)
    sel = f.t >= 5.0
    m = f.motor[sel]
    return dict(lem=f.rms_position_error(5.0) * 1e3, lem_mstd=float(m.std(axis=0).mean()),
                lem_tilt=float(np.degrees(np.abs(f.eta[:, :2]).max())), lem_pin=_pinned(f))


def t_push(par, tau):
    pp = PLANT.replace(motor_tau=tau)
    f = sim.fly(par, pp, 10.0, sim.hover((0.0, 0.0, 0.5)),
                force_fn=sim.constant_force((0.3 * pp.mass, 0.0, 0.0)),
                state_rate_hz=100, noise=NOISE, seed=4)
    err = f.position_error()[:, 0]
    return dict(push=float(f.rms_position_error(0.0)[0] * 1e3),
                push_pk=float(np.abs(err).max() * 1e3), push_pin=_pinned(f))


def t_xstep(par, tau):
    """0.3 m lateral step from rest at hover; the last 3 s also give the hover motor noise."""
    pp = PLANT.replace(motor_tau=tau)
    f = sim.fly(par, pp, 8.0, sim.hover((0.3, 0.0, 0.5)), start_position=(0.0, 0.0, 0.5),
                state_rate_hz=100, noise=NOISE, seed=2)
    x = f.position[:, 0]
    out = np.nonzero(np.abs(x - 0.3) > 0.015)[0]
    m = f.motor[f.t >= 5.0]
    diff = m - m.mean(axis=1, keepdims=True)
    return dict(xs_os=float((x.max() - 0.3) / 0.3 * 100), xs_ts=float(f.t[out[-1]]) if len(out) else 0.0,
                xs_tilt=float(np.degrees(np.abs(f.eta[:, :2]).max())),
                hov_mstd=float(m.std(axis=0).mean()), hov_dstd=float(diff.std(axis=0).mean()),
                xs_pin=_pinned(f))


def t_zstep(par, tau):
    pp = PLANT.replace(motor_tau=tau)
    f = sim.fly(par, pp, 8.0, sim.hover((0.0, 0.0, 0.5)), start_position=(0.0, 0.0, 0.2),
                state_rate_hz=100, noise=NOISE, seed=3)
    z = f.position[:, 2]
    out = np.nonzero(np.abs(z - 0.5) > 0.015)[0]
    return dict(zs_os=float((z.max() - 0.5) / 0.3 * 100), zs_ts=float(f.t[out[-1]]) if len(out) else 0.0)


def t_attstep(par, tau, amp=0.05):
    """Attitude mode: 0.05 rad (2.9 deg) roll and pitch command step at 0.5 s, no noise."""
    pp = PLANT.replace(motor_tau=tau)
    sp0 = Setpoint("attitude", eta_rad=(0.0, 0.0, 0.0), thrust_n=pp.mass * G)
    sp1 = Setpoint("attitude", eta_rad=(amp, amp, 0.0), thrust_n=pp.mass * G)
    f = sim.fly(par, pp, 2.5, lambda t: sp0 if t < 0.5 else sp1, start_position=(0.0, 0.0, 0.5),
                state_rate_hz=100, seed=5)
    sel = f.t >= 0.5
    y = f.eta[sel, :2] / amp
    out = np.nonzero((np.abs(y - 1.0) > 0.05).any(axis=1))[0]
    return dict(att_os=float((y.max(axis=0) - 1.0).max() * 100),
                att_ts=float(f.t[sel][out[-1]] - 0.5) if len(out) else 0.0,
                att_tr=_rise(f.t, f.eta[:, 1] / amp, 0.5))


def t_smallstep(par, tau, amp=0.05):
    """5 cm step (linear region of the SMC, no noise): position rise time and late ringing."""
    pp = PLANT.replace(motor_tau=tau)
    f = sim.fly(par, pp, 5.0, sim.hover((amp, 0.0, 0.5)), start_position=(0.0, 0.0, 0.5),
                state_rate_hz=100, seed=6)
    th = f.eta[:, 1]
    late = th[f.t >= 2.5]
    return dict(ss_os=float((f.position[:, 0].max() / amp - 1.0) * 100),
                ss_tr=_rise(f.t, f.position[:, 0] / amp),
                ring=float(np.abs(late).max() / np.abs(th).max()))


def t_offdesign(par, case):
    """Lemniscate on a plant outside the design range (case: name -> PlantParams overrides)."""
    pp = PLANT.replace(**OFF_DESIGN[case])
    f = sim.fly(par, pp, 20.0, sim.lemniscate, force_fn=sim.sinusoidal_force(pp.mass),
                state_rate_hz=100, noise=NOISE, seed=1)
    m = f.motor[f.t >= 5.0]
    return dict(lem=f.rms_position_error(5.0) * 1e3, lem_mstd=float(m.std(axis=0).mean()),
                lem_tilt=float(np.degrees(np.abs(f.eta[:, :2]).max())), lem_pin=_pinned(f))


OFF_DESIGN = {
    "lag 10 ms": dict(motor_tau=0.01), "lag 100 ms": dict(motor_tau=0.10),
    "J x1.3, 50 ms": dict(motor_tau=0.05, inertia=tuple(1.3 * j for j in PLANT.inertia)),
    "J x0.8, 50 ms": dict(motor_tau=0.05, inertia=tuple(0.8 * j for j in PLANT.inertia)),
    "m x1.15, 50 ms": dict(motor_tau=0.05, mass=1.15 * PLANT.mass),
}


def _job_off(_, items):
    return [(key, case, t_offdesign(to_params(d), case)) for key, d, case in items]


TESTS_B = (t_lemniscate, t_push, t_xstep, t_attstep)
TESTS_C = (t_lemniscate, t_push, t_xstep, t_zstep, t_attstep, t_smallstep)


def _job(_, items):
    return [(key, tau, test.__name__, test(to_params(d), tau)) for key, d, tau, test in items]


def run(ex, cands: dict, lags, tests) -> dict:
    """Every (candidate, lag, test) on the executor (hgdo.montecarlo: local processes or
    Dask), one per task."""
    jobs = [(k, d, tau, t) for k, d in cands.items() for tau in lags for t in tests]
    res = {}
    for part in ex.map(_job, None, montecarlo.batches_of(jobs, ex.workers, 1)):
        for key, tau, _, r in part:
            res.setdefault((key, tau), {}).update(r)
    return res


# ---- B1/B2. attitude-step sweep and completion by the linear model -------------------------

INNER_GRID = [(l, K, tm) for l in (2, 3, 4, 5, 6) for K in (4, 5, 6, 8, 10, 12)
              for tm in (0.03, 0.04, 0.05, 0.06, 0.07) if l <= K]


def stage_b1(ex, eps2=0.01):
    """Attitude-mode step at 30 and 70 ms for every inner set: keep os <= 10 % / 25 %."""
    cands = {(l, K, tm): gains(l, K, eps2, tm, 2.0, 2.0, 0.06, 2.5, 2.5) for l, K, tm in INNER_GRID}
    res = run(ex, cands, (0.03, 0.07), (t_attstep,))
    print("B1. Attitude-mode 2.9 deg step, overshoot [%] at 30 ms / 70 ms motor lag "
          f"(eps2 = {eps2:g}; columns: observer motor model tm [s]); * = passes 10 % / 25 %")
    tms = sorted({c[2] for c in INNER_GRID})
    print("   lam2  K2  (Kd, Kp) | " + " | ".join(f"  tm={tm:<9g}" for tm in tms))
    kept = []
    for l, K in sorted({(c[0], c[1]) for c in INNER_GRID}, key=lambda c: (c[0] + c[1], c[0] * c[1])):
        cells = []
        for tm in tms:
            r03, r07 = res[((l, K, tm), 0.03)], res[((l, K, tm), 0.07)]
            ok = r03["att_os"] <= 10.0 and r07["att_os"] <= 25.0
            msa = max(ms(lin_attitude(S, l, K, eps2, tm, tau)[0]) for tau in LAGS)
            ok = ok and msa <= MS_MAX
            if ok:
                kept.append((l, K, tm))
            cells.append(f"{r03['att_os']:5.1f}/{r07['att_os']:5.1f}{'*' if ok else ' '}")
        print(f"   {l:4g} {K:3g}  ({l + K:3g},{l * K:3g}) | " + " | ".join(cells))
    return kept


def stage_b2(kept, eps1=0.06, eps2=0.01, top=6):
    """Complete each kept inner set with the x/y and z gains of best predicted RMS, Ms <= 2."""
    rows = []
    for l2, K2, tm in kept:
        Ts = [(lin_attitude(S, l2, K2, eps2, tm, tau)[1], lin_attitude(SD, l2, K2, eps2, tm, tau)[1])
              for tau in LAGS]
        bxy = None
        for l1, K1 in itertools.product((1.5, 2.0, 2.5, 3.0), (1.5, 2.0, 2.5, 3.0)):
            if l1 > K1 or any(ms(lin_xy(S, Ta, l1, K1, eps1)[0]) > MS_MAX for Ta, _ in Ts):
                continue
            pred = max(rms_pred(lin_xy(SD, Tad, l1, K1, eps1)[2]) for _, Tad in Ts)
            if bxy is None or pred < bxy[0]:
                bxy = (pred, l1, K1)
        bz = None
        for lz, Kz in itertools.product((1.5, 2.0, 2.5, 3.0), (1.5, 2.0, 2.5, 3.0)):
            if lz > Kz or any(ms(lin_z(S, lz, Kz, eps1, tm, tau)[0]) > MS_MAX for tau in LAGS):
                continue
            pred = max(rms_pred(lin_z(SD, lz, Kz, eps1, tm, tau)[2]) for tau in LAGS)
            if bz is None or pred < bz[0]:
                bz = (pred, lz, Kz)
        if bxy and bz:
            rows.append((bxy[0], bz[0], l2, K2, tm, bxy[1], bxy[2], bz[1], bz[2]))
    rows.sort()
    print(f"B2. {len(rows)} kept inner sets completed with the x/y and z gains of best predicted "
          f"RMS under Ms <= {MS_MAX:g}; the {top} best:")
    print("   rank  lam2  K2    tm | lam1  K1 | lam1z K1z | pred x / z [mm]")
    out = []
    for i, r in enumerate(rows[:top], 1):
        print(f"   {i:4d} {r[2]:5g} {r[3]:3g} {r[4]:5g} | {r[5]:4g} {r[6]:3g} | {r[7]:5g} {r[8]:3g} |"
              f" {r[0]:5.2f} / {r[1]:4.2f}")
        out.append(gains(r[2], r[3], eps2, r[4], r[5], r[6], eps1, r[7], r[8]))
    return out


# ---- tables -------------------------------------------------------------------------------

def fmt_gains(d: dict) -> str:
    p = lin_of(d)
    return (f"att({p['lam2']:g},{p['K2']:g}) eps2={p['eps2']:g} tm={p['tm']:g} "
            f"xy({p['lam1']:g},{p['K1']:g}) z({p['lam1z']:g},{p['K1z']:g}) eps1={p['eps1']:g}")


def passes(r03, r07, msw) -> bool:
    return (msw <= MS_MAX + 1e-9 and max(r03["xs_os"], r07["xs_os"]) < 20.0
            and r03["att_os"] <= 10.0 and r07["att_os"] <= 25.0 and r03["hov_dstd"] <= 0.030
            and max(r03["lem_pin"], r07["lem_pin"], r03["push_pin"], r07["push_pin"],
                    r03["xs_pin"], r07["xs_pin"]) <= 0.01)


def score(r03, r07) -> float:
    return float(np.mean([*r03["lem"], r03["push"], *r07["lem"], r07["push"]]))


def table_full(title, cands: dict, res: dict, lags):
    print(title)
    head = ("  case       lag | lemniscate x/y/z [mm] mot.std tilt | push rms/peak [mm] | "
            "0.3m x-step os  ts  tilt | hover mot.std (diff) | z-step os  ts | "
            "att-step os  ts   tr | 5cm step tr late | pinned")
    print(head)
    for k in cands:
        for tau in lags:
            r = res[(k, tau)]
            pin = max(r["lem_pin"], r["push_pin"], r["xs_pin"])
            print(f"  {k:9s} {tau*1e3:3.0f}ms | {r['lem'][0]:6.2f} {r['lem'][1]:6.2f} {r['lem'][2]:6.2f}"
                  f"  {r['lem_mstd']:.3f} {r['lem_tilt']:4.1f} | {r['push']:6.2f} {r['push_pk']:6.2f}   |"
                  f"   {r['xs_os']:5.1f}% {r['xs_ts']:4.2f} {r['xs_tilt']:4.1f} |"
                  f"   {r['hov_mstd']:.3f} ({r['hov_dstd']:.3f})    | {r['zs_os']:5.1f}% {r['zs_ts']:4.2f} |"
                  f"  {r['att_os']:5.1f}% {r['att_ts']:4.2f} {r['att_tr']:.3f} |"
                  f" {r['ss_tr']:.2f} {r['ring']:.3f} | {pin:.3f}")


def c_snippet(d: dict) -> str:
    f3 = lambda v: ", ".join(f"{x:g}f" if float(x) != int(x) else f"{x:.1f}f" for x in v)
    lines = [f"hgdo_fill3(p->{n}, {f3(d[n])});" for n in
             ("lambda1", "k1", "gain_l1", "mu1", "lambda2", "k2", "gain_l2", "mu2")]
    lines += [f"p->eps1 = {d['eps1']:g}f;", f"p->eps2 = {d['eps2']:g}f;",
              f"p->dhat1_limit_mps2 = 0.5f * 9.81f;", f"p->dhat2_limit_radps2 = 200.0f;",
              f"p->motor_tau_s = {d['motor_tau_s']:g}f;"]
    return "\n".join("        " + ln for ln in lines)


def same_as_compiled(d: dict) -> bool:
    p = Params.preset("crazyflie")
    for k, v in d.items():
        a = np.atleast_1d(np.asarray(getattr(p, k), dtype=float))
        b = np.atleast_1d(np.asarray(v, dtype=float))
        if not np.allclose(a, b, rtol=1e-6, atol=1e-6):
            return False
    return True


def print_linear(title, d):
    print(title)
    for row in linear_report(lin_of(d)):
        print(f"   {row['tau']*1e3:3.0f} ms  Ms att/yaw/x/z {row['ms_att']:.2f}/{row['ms_yaw']:.2f}/"
              f"{row['ms_x']:.2f}/{row['ms_z']:.2f} | attitude wc {row['wc_att']:5.1f} "
              f"bw {row['bw_att']:5.1f} | x/y wc {row['wc_x']:4.2f} bw {row['bw_x']:4.2f} | "
              f"z wc {row['wc_z']:5.1f} bw {row['bw_z']:4.2f}")


def table_b(cands, res, lin):
    print("B. Simulated candidates (motor lag 30 ms | 70 ms; Crazyflie noise, 100 Hz estimate)")
    print("   lemniscate RMS x/y/z [mm], push RMS [mm], 0.3 m x-step overshoot [%], attitude-step "
          "overshoot [%], hover differential motor std, worst linear Ms; ok = meets the rule")
    print("  case      | lem 30 ms          push | lem 70 ms          push | xs os 30/70 |"
          " att os 30/70 | dstd30 |  Ms   | ok | score | gains")
    best = None
    for k, d in cands.items():
        r03, r07 = res[(k, 0.03)], res[(k, 0.07)]
        msw = worst_ms(lin[k])
        ok = passes(r03, r07, msw)
        sc = score(r03, r07)
        if ok and (best is None or sc < best[0]):
            best = (sc, k)
        print(f"  {k:9s} | {r03['lem'][0]:5.2f} {r03['lem'][1]:5.2f} {r03['lem'][2]:6.2f} "
              f"{r03['push']:5.2f} | {r07['lem'][0]:5.2f} {r07['lem'][1]:5.2f} {r07['lem'][2]:6.2f} "
              f"{r07['push']:5.2f} | {r03['xs_os']:4.1f} {r07['xs_os']:5.1f} | {r03['att_os']:5.1f} "
              f"{r07['att_os']:5.1f} | {r03['hov_dstd']:.4f} | {msw:5.2f} | {'y' if ok else '-'}  |"
              f" {sc:5.2f} | {fmt_gains(d)}")
    return None if best is None else best[1]

# ---- E. the robustness envelope (issue 13) --------------------------------------------------
#
# The envelope: motor lag 20-150 ms, mass +-20 %, inertia +-30 %, kappa +-30 % (and drag
# +-30 %, motor thrust +-2 %), Dryden turbulence, lab sensing, the realistic vehicle (dead
# zone, battery sag, Kalman-like estimate lag, 80 Hz gyro filter): the `envelope` scenario of
# hgdo-sim montecarlo. E1 is the linear model of stage A over that envelope (the law's J and
# m over the plant's enter as loop-gain factors); E2 flies each candidate over the same
# Monte Carlo flights (same seeds) on the executor.

ENV_LAGS = (0.02, 0.05, 0.08, 0.11, 0.13, 0.15)
ENV_INERTIA = (1 / 1.3, 1.0, 1 / 0.7)     # J_Foerster / J_plant over inertia +-30 %
ENV_GAIN_M = (1 / 1.2, 1.0, 1 / 0.8)      # m_law / m_plant over mass +-20 %

WRITE_NAMES = {"lambda1": ("lam1x", "lam1y", "lam1z"), "k1": ("k1x", "k1y", "k1z"),
               "gain_l1": ("L1x", "L1y", "L1z"), "lambda2": ("lam2r", "lam2p", "lam2y"),
               "k2": ("k2r", "k2p", "k2y"), "gain_l2": ("L2r", "L2p", "L2y"),
               "eps1": "eps1", "eps2": "eps2", "motor_tau_s": "motorTau"}


def to_writes(d: dict) -> dict:
    """A gain dict as the adapter's parameter writes (hgdo.NAME), what a user would set."""
    out = {}
    for key, names in WRITE_NAMES.items():
        if isinstance(names, tuple):
            out.update({f"hgdo.{n}": float(v) for n, v in zip(names, d[key])})
        else:
            out[f"hgdo.{names}"] = float(d[key])
    return out


def envelope_linear(d: dict) -> dict:
    """Worst peak sensitivity per loop over the envelope's lags and gain factors, and the
    largest lag at which every loop keeps Ms <= MS_MAX (the linear boundary)."""
    p = lin_of(d)
    # J_law / J_plant: the compiled preset's roll inertia over Foerster's, over the range
    law = Params.preset("crazyflie").inertia_kgm2[0] / PLANT.inertia[0]
    worst = {"att": 0.0, "x": 0.0, "z": 0.0, "per_lag": []}
    boundary = None
    for tau in ENV_LAGS:
        at_lag = 0.0
        row = {"tau": tau, "att": 0.0, "x": 0.0, "z": 0.0}
        for gj in (law * g for g in ENV_INERTIA):
            La, Ta = lin_attitude(S, p["lam2"], p["K2"], p["eps2"], p["tm"], tau, gain=gj)
            row["att"] = max(row["att"], ms(La))
            for gm in ENV_GAIN_M:
                row["x"] = max(row["x"], ms(lin_xy(S, Ta, p["lam1"], p["K1"], p["eps1"],
                                                   gain=gm)[0]))
                row["z"] = max(row["z"], ms(lin_z(S, p["lam1z"], p["K1z"], p["eps1"], p["tm"],
                                                  tau, gain=gm)[0]))
        for key in ("att", "x", "z"):
            worst[key] = max(worst[key], row[key])
        worst["per_lag"].append(row)
        at_lag = max(row["att"], row["x"], row["z"])
        if at_lag <= MS_MAX and (boundary is None or boundary == ENV_LAGS[ENV_LAGS.index(tau) - 1]):
            boundary = tau
    worst["lag_ok"] = boundary
    return worst


def envelope_candidates() -> dict:
    """The 20-70 ms gains, and a grid around what the screening and a first sweep pointed
    at: a softer attitude PD (3, 4) with a slow motor model (the attitude loop at 150 ms),
    x/y (1.5, 2) or (2, 2) (the x/y loop is the binding one in the linear model), and z
    (2.5, 3) or (4, 5) with eps1 = 40 ms (the start-up dip of a heavier vehicle)."""
    cands = {"20-70 ms gains": dict(BASELINE_ENV)}
    for tm, (lam1, K1), (lz, Kz) in itertools.product((0.11, 0.13), ((1.5, 2), (2, 2)),
                                                       ((2.5, 3), (4, 5))):
        d = gains(3, 4, 0.01, tm, lam1, K1, 0.04, lz, Kz)
        cands[f"a3/4 tm{tm:g} xy{lam1:g}/{K1:g} z{lz:g}/{Kz:g}"] = d
    return cands


def stage_e(ex, flights: int, duration: float) -> int:
    scn = scenarios.scenario("envelope")
    cands = envelope_candidates()
    print(f"E. Robustness envelope: {flights} flights of {duration:g} s per candidate "
          f"(hgdo-sim montecarlo --scenario envelope, the same seeds for every candidate), "
          f"on {ex.name}")
    print("   linear: worst Ms over lag 20-150 ms x inertia +-30 % x mass +-20 % per loop, and "
          f"the largest lag with Ms <= {MS_MAX:g} in every loop")
    print("   candidate                   | Ms att    x    z | lin ok to | div | 3D RMS med  p95  "
          "max [mm] | dip p95 max [mm] | wall")
    rows = []
    t0 = time.perf_counter()
    for name, d in cands.items():
        lin = envelope_linear(d)
        t1 = time.perf_counter()
        res = montecarlo.run(scn, flights, duration_s=duration, ex=ex,
                             param_writes=to_writes(d))
        s = res.summary()
        g = lambda key, q: 1e3 * s[key][q] if s[key] else float("nan")
        rows.append((s["diverged"], g("rms_3d_m", "max"), g("rms_3d_m", "p95"), name, d))
        ok = "%.0f ms" % (1e3 * lin["lag_ok"]) if lin["lag_ok"] else "none"
        print(f"   {name:27s} | {lin['att']:6.2f} {lin['x']:6.2f} {lin['z']:5.2f} | {ok:>9s} |"
              f" {s['diverged']:3d} | {g('rms_3d_m', 'median'):7.2f} {g('rms_3d_m', 'p95'):6.2f} "
              f"{g('rms_3d_m', 'max'):6.1f} | {g('dip_m', 'p95'):6.2f} {g('dip_m', 'max'):6.1f} |"
              f" {time.perf_counter() - t1:4.1f} s", flush=True)
    # no divergence first; then the smallest worst flight (the distance to the edge of the
    # envelope: a set near it shows a few large-RMS flights before it loses one), then p95
    rows.sort(key=lambda r: (r[0], r[1], r[2]))
    name, chosen = rows[0][3], rows[0][4]
    print(f"\n   selected (no divergence, then the lowest max, then p95): {name} "
          f"({fmt_gains(chosen)}), {time.perf_counter() - t0:.0f} s in all")
    print(f"   Linear model of the selection over the envelope (worst Ms over inertia +-30 %, "
          f"mass +-20 %; the law's roll inertia "
          f"{Params.preset('crazyflie').inertia_kgm2[0] / PLANT.inertia[0]:.2f} x Foerster):")
    for row in envelope_linear(chosen)["per_lag"]:
        print(f"   {1e3 * row['tau']:4.0f} ms  Ms att {row['att']:6.2f}  x/y {row['x']:6.2f}  "
              f"z {row['z']:6.2f}")
    print("\n   Selected numbers (else branch of hgdo_params_preset):")
    print(c_snippet(chosen))
    print(f"   compiled 'crazyflie' preset {'matches' if same_as_compiled(chosen) else 'DIFFERS FROM'}"
          f" the selection")
    ex.close()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the flights on a Dask scheduler (or DASK_SCHEDULER_ADDRESS)")
    ap.add_argument("--envelope", action="store_true",
                    help="stage E only: the robustness envelope (linear analysis + Monte Carlo)")
    ap.add_argument("--flights", type=int, default=200,
                    help="stage E: Monte Carlo flights per candidate (default 200)")
    ap.add_argument("--duration", type=float, default=40.0,
                    help="stage E: flight length [s] (default 40)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    elapsed = lambda: f"({time.perf_counter() - t_start:.0f} s)"

    ex = montecarlo.executor(args.scheduler, args.jobs)
    if args.envelope:
        return stage_e(ex, args.flights, args.duration)
    picks = stage_a()
    print(f"   {elapsed()}\n")
    with ex:
        kept = stage_b1(ex)
        print(f"   {elapsed()}\n")
        completed = stage_b2(kept)
        print()
        cands = {"old": dict(BASELINE), "old+tm50": dict(BASELINE, motor_tau_s=0.05)}
        for prefix, group in (("A", picks), ("B", completed)):
            for i, d in enumerate(group, 1):
                if not any(d == c for c in cands.values()):
                    cands[f"{prefix}{i}"] = d
        ref = completed[0]                   # single-knob variations around the best of B2
        p = lin_of(ref)
        variants = {"B1.e1=5": dict(ref, eps1=0.05), "B1.e1=8": dict(ref, eps1=0.08),
                    "B1.e2=5": dict(ref, eps2=0.05), "B1.tm=0": dict(ref, motor_tau_s=0.0),
                    "B1.xy+": gains(p["lam2"], p["K2"], p["eps2"], p["tm"], p["lam1"] + 1.0,
                                    p["K1"] + 1.0, p["eps1"], p["lam1z"], p["K1z"]),
                    "B1.z-": gains(p["lam2"], p["K2"], p["eps2"], p["tm"], p["lam1"], p["K1"],
                                   p["eps1"], p["lam1z"] - 0.5, p["K1z"] - 0.5)}
        for k, d in variants.items():
            if not any(d == c for c in cands.values()):
                cands[k] = d
        lin = {k: linear_report(lin_of(d)) for k, d in cands.items()}
        res = run(ex, cands, (0.03, 0.07), TESTS_B)
        chosen = table_b(cands, res, lin)
        if chosen is None:
            print("no candidate meets the rule")
            return 1
        final = cands[chosen]
        print(f"   selected: {chosen}  ({fmt_gains(final)})  {elapsed()}\n")
        full = {"old": cands["old"], "final": final,
                "motor-off": dict(final, motor_tau_s=0.0), "SMC-only": dict(final, observer="off")}
        resc = run(ex, full, LAGS, TESTS_C)
        off_jobs = [(k, full[k], c) for k in ("old", "final") for c in OFF_DESIGN]
        off = {(k, c): r for part in ex.map(_job_off, None, [[j] for j in off_jobs])
               for k, c, r in part}
    table_full("C. Full metrics (20 s lemniscate + paper's sinusoidal disturbance, RMS over "
               "t >= 5 s; constant 0.3 m/s^2 push, RMS over 10 s;\n   0.3 m steps from rest; "
               "attitude-mode 2.9 deg step; 5 cm step without noise; motor std = std of the "
               "commands, mean over the 4 motors)", full, resc, LAGS)
    print("\n   Outside the design range (lemniscate as above; the law keeps m = 0.029 kg and "
          "the Foerster J):")
    print("   plant            | old: x/y/z [mm]  mot.std tilt pinned | final: x/y/z [mm]  "
          "mot.std tilt pinned")
    for c in OFF_DESIGN:
        o, f = off[("old", c)], off[("final", c)]
        print(f"   {c:16s} | {o['lem'][0]:6.2f} {o['lem'][1]:6.2f} {o['lem'][2]:6.2f} "
              f"{o['lem_mstd']:.3f} {o['lem_tilt']:4.1f} {o['lem_pin']:.3f} | "
              f"{f['lem'][0]:6.2f} {f['lem'][1]:6.2f} {f['lem'][2]:6.2f} {f['lem_mstd']:.3f} "
              f"{f['lem_tilt']:4.1f} {f['lem_pin']:.3f}")
    print()
    print_linear("   Linear model, final preset (Ms = peak sensitivity; wc = loop crossover, "
                 "bw = -3 dB closed-loop bandwidth, rad/s):", final)
    print_linear("   Linear model, old preset:", cands["old"])
    print("\n   Selected numbers (else branch of hgdo_params_preset):")
    print(c_snippet(final))
    print(f"   compiled 'crazyflie' preset {'matches' if same_as_compiled(final) else 'DIFFERS FROM'}"
          f" the selection")
    print(f"\ntotal {elapsed()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
