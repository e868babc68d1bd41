"""Independent float64 reference model of the hgdo controller (HGDO + SMC + mixer).

Written from the equations only: design/SPEC.md sections 1-7, the normative comments of
csrc/hgdo.h, and Izadi & Faieghi, "High-Gain Disturbance Observer for Robust Trajectory
Tracking of Quadrotors" (equation names are the paper's ``\\label``s: eq:gamma, eq:s, eq:u,
eq:H, ...). It never calls the C core, so lockstep tests compare two implementations, not one
implementation with itself.

    >>> from hgdo import Params, Measurement, Setpoint
    >>> ref = ReferenceController(Params.preset("paper"))
    >>> out = ref.step(Measurement(), Setpoint.hover((0, 0, 0.5)), tick=1)
    >>> out["motor"]                       # same fields as hgdo_output_t

The per-tick path uses plain Python floats and the ``math`` module: numpy's per-call overhead
on 3-vectors would make a 40 000-tick run take a minute instead of about a second.

Scheduling and the choices the SPEC leaves open follow the module contract (summarised where
each is used): the caller's tick counter decides which loop runs (outer iff
``tick % (tick_rate/outer_rate) == 0``, inner likewise), the position loop also runs on the
first position-mode tick after init/reset/OFF, the translational observer only updates on its
grid, and a rejected input changes nothing but the fault counter and the motor output.
"""
from __future__ import annotations

import math
from typing import Dict, List, Sequence, Tuple

import numpy as np

__all__ = [
    "ReferenceController", "OUTPUT_FIELDS", "REFERENCE_OUTPUT_DTYPE", "FLAG", "wrap_angle",
    "sat", "observer_coefficients", "Observer", "RefFilter", "ref_filter_coefficients",
    "euler_rates", "f2", "thrust_direction", "clamp_estimate", "position_smc",
    "attitude_smc", "mix_x", "mix_plus", "motor_model_coefficients",
]

# ---- constants of the contract (mirrors of the enums in csrc/hgdo.h, written out by hand) ----

STATUS_OK = 0
STATUS_ERR_INPUT = -3

MODE_OFF, MODE_POSITION, MODE_ATTITUDE = 0, 1, 2
_MODE_NAMES = {"off": MODE_OFF, "position": MODE_POSITION, "attitude": MODE_ATTITUDE}

FLAG = {
    "outer_ran": 1, "inner_ran": 2, "uz_floor": 4, "tilt_limit": 8, "thrust_limit": 16,
    "rp_desat": 32, "yaw_desat": 64, "thrust_desat": 128, "hold": 256, "cut": 512,
    "dhat_clamp": 1024, "dead_zone": 2048,
}
F_OUTER, F_INNER, F_UZ_FLOOR, F_TILT, F_THRUST_LIMIT = 1, 2, 4, 8, 16
F_RP_DESAT, F_YAW_DESAT, F_THRUST_DESAT, F_HOLD, F_CUT, F_DHAT_CLAMP = 32, 64, 128, 256, 512, 1024
F_DEAD_ZONE = 2048

# Input plausibility limits (contract decision 2a): larger magnitudes are rejected like NaN.
LIMIT_POSITION_M = 1e4
LIMIT_VELOCITY_MPS = 1e3
LIMIT_ANGLE_RAD = 100.0
LIMIT_GYRO_RADPS = 1e3
LIMIT_ACCEL_MPS2 = 1e4
LIMIT_THRUST_N = 1e3

COS_THETA_MIN = 1e-3  # |cos(theta)| floor in H(eta) (hgdo_euler_rates: "kept away from 0")

# hgdo_output_t: field name -> number of elements (1 = scalar); order of the C struct.
OUTPUT_FIELDS: Tuple[Tuple[str, int], ...] = (
    ("motor", 4), ("thrust_n", 1), ("torque_nm", 3), ("thrust_cmd_n", 1),
    ("torque_cmd_nm", 3), ("dhat1_mps2", 3), ("dhat2_radps2", 3), ("s1", 3), ("s2", 3),
    ("u1_mps2", 3), ("eta_cmd_rad", 3), ("eta_ref_rad", 3), ("eta_ref_dot_radps", 3),
    ("eta_ref_ddot_radps2", 3), ("eta_dot_radps", 3), ("status", 1), ("event_flags", 1),
)

REFERENCE_OUTPUT_DTYPE = np.dtype(
    [(name, np.float64, (n,)) if n > 1 else (name, np.float64)
     for name, n in OUTPUT_FIELDS if name not in ("status", "event_flags")]
    + [("status", np.int32), ("event_flags", np.uint32)])

TWO_PI = 2.0 * math.pi


# ---- small helpers (SPEC 4) ----------------------------------------------------------------

OBSERVER_CODES = {"off": 0, "hgdo": 1, "ude": 2, "ude_paper": 3, "eso": 4}


def wrap_angle(x: float) -> float:
    """Wrap to [-pi, pi]: x - 2 pi round(x / 2 pi), rounding half away from zero."""
    n = x / TWO_PI
    return x - TWO_PI * math.copysign(math.floor(abs(n) + 0.5), n)


def sat(z: float) -> float:
    """Boundary-layer saturation of eq:u: sat(z) = min(max(z, -1), 1)."""
    return min(max(z, -1.0), 1.0)


def _clamp(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


# ---- HGDO, SPEC 3 (eq:gamma, eq:gammaDot in incremental form) ------------------------------

def observer_coefficients(eps: float, dt: float,
                          method: str = "exact") -> Tuple[float, float, float]:
    """(a, b, c) of dhat+ = a dhat + b w + c (x+ - x).

    exact: a = exp(-dt/eps), b = 1 - a = -expm1(-dt/eps), c = b/dt (unit DC gain, exact pole of
    the continuous filter 1/(eps s + 1)); euler: a = 1 - dt/eps, b = dt/eps, c = 1/eps.
    """
    if not (eps > 0.0 and math.isfinite(eps)):
        raise ValueError(f"eps: must be finite and > 0, got {eps!r}")
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt: must be finite and > 0, got {dt!r}")
    if method == "exact":
        b = -math.expm1(-dt / eps)
        return 1.0 - b, b, b / dt
    if method == "euler":
        return 1.0 - dt / eps, dt / eps, 1.0 / eps
    raise ValueError(f"discretisation: unknown method {method!r}")


class Observer:
    """One three-axis HGDO: estimate dhat, last rate sample x_prev, initialised flag."""

    def __init__(self, coef: Tuple[float, float, float]):
        self.coef = coef
        self.reset()

    def reset(self) -> None:
        """Back to "no sample yet" with a zero estimate (consistent start)."""
        self.dhat = [0.0, 0.0, 0.0]
        self.x_prev = [0.0, 0.0, 0.0]
        self.initialised = False
        self.resync_pending = False

    def resync(self) -> None:
        """After a gap in the samples (hgdo_observer_resync): the next sample only re-anchors
        the observer at x, keeping the estimate."""
        if self.initialised:
            self.resync_pending = True

    def _reanchor(self, x: Sequence[float]) -> None:
        """The kind-specific internal state consistent with dhat at the sample x."""

    def _take_resync(self, x: Sequence[float]) -> bool:
        if not self.resync_pending:
            return False
        self._reanchor(x)
        self.x_prev = [float(x[0]), float(x[1]), float(x[2])]
        self.resync_pending = False
        return True

    def update(self, x: Sequence[float], w: Sequence[float]) -> None:
        """Feed the rate state x (now) and the known model part w held over the interval.

        SPEC 3: dhat[k+1] = a dhat[k] + (1 - a) w[k] + c (x[k+1] - x[k]); the first sample is
        only stored (dhat stays 0).
        """
        if self._take_resync(x):
            return
        if self.initialised:
            a, b, c = self.coef
            d, xp = self.dhat, self.x_prev
            self.dhat = [a * d[i] + b * w[i] + c * (x[i] - xp[i]) for i in range(3)]
        self.x_prev = [float(x[0]), float(x[1]), float(x[2])]
        self.initialised = True


class UdeObserver(Observer):
    """First-order UDE (SPEC 8) in its derivative-free state z = x - tau dhat, with
    z' = dhat - w, discretised with the HGDO's pole so that the consistent start (z(0) = x(0))
    is the same estimator; ``paper_start`` uses z(0) = 0, i.e. dhat(0) = x(0)/tau."""

    def __init__(self, coef: Tuple[float, float, float], tau: float, paper_start: bool):
        self.tau, self.paper_start = tau, paper_start
        super().__init__(coef)

    def reset(self) -> None:
        super().reset()
        self.z = [0.0, 0.0, 0.0]

    def _reanchor(self, x: Sequence[float]) -> None:
        self.z = [x[i] - self.tau * self.dhat[i] for i in range(3)]

    def update(self, x: Sequence[float], w: Sequence[float]) -> None:
        if self._take_resync(x):
            return
        a, b, c = self.coef
        tau = self.tau
        if self.initialised:
            # z = x - tau dhat substituted into the HGDO recursion of SPEC 3
            self.z = [(1.0 - tau * c) * x[i] + (tau * c - a) * self.x_prev[i] + a * self.z[i]
                      - tau * b * w[i] for i in range(3)]
        else:
            self.z = [0.0, 0.0, 0.0] if self.paper_start else [float(v) for v in x]
        self.dhat = [(x[i] - self.z[i]) / tau for i in range(3)]
        self.x_prev = [float(x[0]), float(x[1]), float(x[2])]
        self.initialised = True


class EsoObserver(Observer):
    """Extended-state observer of x' = d - w with d modelled as a ramp (states x, d, d'):
    predict over the step with w held, correct with the innovation; gains put the three
    error poles at p = exp(-dt/eps) (current-estimator form)."""

    def __init__(self, eps: float, dt: float):
        p = math.exp(-dt / eps)
        self.dt = dt
        self.gains = (1.0 - p ** 3, 1.5 * (1.0 - p) ** 2 * (1.0 + p) / dt, (1.0 - p) ** 3 / dt ** 2)
        super().__init__((0.0, 0.0, 0.0))

    def reset(self) -> None:
        super().reset()
        self.x_hat = [0.0, 0.0, 0.0]
        self.d_rate = [0.0, 0.0, 0.0]

    def _reanchor(self, x: Sequence[float]) -> None:
        self.x_hat = [float(v) for v in x]

    def update(self, x: Sequence[float], w: Sequence[float]) -> None:
        if self._take_resync(x):
            return
        dt = self.dt
        l1, l2, l3 = self.gains
        if self.initialised:
            for i in range(3):
                x_pred = self.x_hat[i] + dt * (self.dhat[i] - w[i]) + 0.5 * dt * dt * self.d_rate[i]
                d_pred = self.dhat[i] + dt * self.d_rate[i]
                innovation = x[i] - x_pred
                self.x_hat[i] = x_pred + l1 * innovation
                self.dhat[i] = d_pred + l2 * innovation
                self.d_rate[i] += l3 * innovation
        else:
            self.x_hat = [float(v) for v in x]
        self.x_prev = [float(x[0]), float(x[1]), float(x[2])]
        self.initialised = True


def make_observer(kind: str, eps: float, dt: float, method: str) -> Observer:
    """The estimator of params.observer (SPEC 3 and 8); "off" still runs the HGDO (its
    estimate is reported, the law ignores it)."""
    if kind == "ude" or kind == "ude_paper":
        return UdeObserver(observer_coefficients(eps, dt, method), eps, kind == "ude_paper")
    if kind == "eso":
        return EsoObserver(eps, dt)
    return Observer(observer_coefficients(eps, dt, method))


def clamp_estimate(dhat: Sequence[float], limit: float) -> Tuple[List[float], bool]:
    """SPEC 3: the estimate entering the law, clamped to +-limit (limit <= 0: no clamp).

    Returns (clamped estimate, whether any component was clamped). The observer state is
    never clamped.
    """
    if limit <= 0.0:
        return list(dhat), False
    out = [_clamp(d, -limit, limit) for d in dhat]
    return out, out != list(dhat)


# ---- model pieces, SPEC 2 (eq:statespaceform, eq:3, eq:H) ----------------------------------

def f2(f2_coef: Sequence[float], x4: Sequence[float]) -> List[float]:
    """Gyroscopic term of eq:statespaceform: [(Jy-Jz)/Jx th' psi', (Jz-Jx)/Jy phi' psi',
    (Jx-Jy)/Jz phi' th'] with f2_coef the three inertia ratios."""
    return [f2_coef[0] * x4[1] * x4[2], f2_coef[1] * x4[0] * x4[2],
            f2_coef[2] * x4[0] * x4[1]]


def f2_coefficients(inertia: Sequence[float]) -> Tuple[float, float, float]:
    jx, jy, jz = inertia
    return (jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz


def thrust_direction(eta: Sequence[float]) -> List[float]:
    """b(eta), the third column of R = Rz(psi) Ry(theta) Rx(phi) (eq:3, y-row typo fixed)."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    cp, sp = math.cos(eta[2]), math.sin(eta[2])
    return [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct]


def euler_rates(eta: Sequence[float], gyro: Sequence[float]) -> List[float]:
    """x4 = eta' = H(eta) omega (eq:H).

    H = [[1, s(phi) t(theta), c(phi) t(theta)], [0, c(phi), -s(phi)],
         [0, s(phi)/c(theta), c(phi)/c(theta)]], with c(theta) replaced by +-1e-3 (keeping its
    sign, 0 counting as +) when |c(theta)| < 1e-3, and t(theta) = s(theta)/c(theta) with that
    same guarded cosine.
    """
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    if abs(ct) < COS_THETA_MIN:
        ct = -COS_THETA_MIN if ct < 0.0 else COS_THETA_MIN
    p, q, r = gyro[0], gyro[1], gyro[2]
    yaw_part = sf * q + cf * r  # the (s(phi) q + c(phi) r) shared by rows 1 and 3
    return [p + yaw_part * st / ct, cf * q - sf * r, yaw_part / ct]


# ---- reference filter, SPEC 4 ----------------------------------------------------------------

def ref_filter_coefficients(wn: float, dt: float) -> Tuple[float, float, float, float]:
    """Exact transition of the critically damped filter on z = [r_f - r, r_f']:
    exp(-wn dt) [[1 + wn dt, dt], [-wn^2 dt, 1 - wn dt]]."""
    if not (wn > 0.0 and math.isfinite(wn)):
        raise ValueError(f"ref_wn_radps: must be finite and > 0, got {wn!r}")
    e = math.exp(-wn * dt)
    return e * (1.0 + wn * dt), e * dt, -e * wn * wn * dt, e * (1.0 - wn * dt)


class RefFilter:
    """Critically damped second-order reference filter per axis (SPEC 4); axis 2 (yaw) works
    on wrapped offsets and keeps its value wrapped."""

    def __init__(self, wn: float, dt: float):
        self.wn = wn
        self.phi = ref_filter_coefficients(wn, dt)
        self.reset()

    def reset(self) -> None:
        self.value = [0.0, 0.0, 0.0]
        self.rate = [0.0, 0.0, 0.0]
        self.initialised = False

    def step(self, cmd: Sequence[float]) -> Tuple[List[float], List[float], List[float]]:
        """One interval towards cmd; returns (r_f, r_f', r_f'').

        First call after reset: r_f = cmd, r_f' = 0, r_f'' = 0. Later: with offset = r_f - r,
        [offset, rate] <- Phi [offset, rate], r_f = r + offset, and
        r_f'' = -wn^2 (r_f - r) - 2 wn r_f' evaluated after the step.
        """
        if not self.initialised:
            self.value = [float(c) for c in cmd]
            self.rate = [0.0, 0.0, 0.0]
            self.initialised = True
            return list(self.value), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        p11, p12, p21, p22 = self.phi
        wn = self.wn
        accel = [0.0, 0.0, 0.0]
        for i in range(3):
            offset = self.value[i] - cmd[i]
            if i == 2:
                offset = wrap_angle(offset)
            rate = self.rate[i]
            new_offset = p11 * offset + p12 * rate
            new_rate = p21 * offset + p22 * rate
            value = cmd[i] + new_offset
            if i == 2:
                value = wrap_angle(value)
            offset_after = value - cmd[i]
            if i == 2:
                offset_after = wrap_angle(offset_after)
            self.value[i] = value
            self.rate[i] = new_rate
            accel[i] = -wn * wn * offset_after - 2.0 * wn * new_rate
        return list(self.value), list(self.rate), accel


# ---- sliding mode control, SPEC 4 (eq:s, eq:u, eq:u2, eq:u3) -------------------------------

def position_smc(cfg: "_Config", p: Sequence[float], v: Sequence[float],
                 pd: Sequence[float], vd: Sequence[float], ad: Sequence[float], yaw_d: float,
                 dhat_law: Sequence[float]
                 ) -> Tuple[List[float], List[float], List[float], float, int]:
    """Position loop: returns (s1, u1 after floor/cone, eta_cmd, thrust, flags).

    e = x1d - x1, s1 = e' + lam1 e (eq:s);
    u1 = x1d'' + g_vec - dhat1 + lam1 e' + k1 sat(s1/mu1) + L1 s1 (eq:u);
    then u_z floor, tilt cone, angle extraction and T = m |u| clamped (SPEC 4, in that order).
    """
    s = [0.0, 0.0, 0.0]
    u = [0.0, 0.0, 0.0]
    for i in range(3):
        e = pd[i] - p[i]
        ed = vd[i] - v[i]
        s[i] = ed + cfg.lambda1[i] * e
        u[i] = (ad[i] - dhat_law[i] + cfg.lambda1[i] * ed + cfg.k1[i] * sat(s[i] / cfg.mu1[i])
                + cfg.gain_l1[i] * s[i])
    u[2] += cfg.g
    flags = 0
    if u[2] < cfg.uz_min:
        u[2] = cfg.uz_min
        flags |= F_UZ_FLOOR
    h = math.hypot(u[0], u[1])
    h_max = u[2] * cfg.tan_tilt_max
    if h > h_max:
        scale = h_max / h
        u[0] *= scale
        u[1] *= scale
        flags |= F_TILT
    cp, sp = math.cos(yaw_d), math.sin(yaw_d)
    theta_d = math.atan2(u[0] * cp + u[1] * sp, u[2])
    phi_d = math.atan2(math.cos(theta_d) * (u[0] * sp - u[1] * cp), u[2])
    thrust = cfg.mass * math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    if thrust > cfg.thrust_max or thrust < cfg.thrust_min:
        thrust = _clamp(thrust, cfg.thrust_min, cfg.thrust_max)
        flags |= F_THRUST_LIMIT
    return s, u, [phi_d, theta_d, wrap_angle(yaw_d)], thrust, flags


def attitude_smc(cfg: "_Config", eta: Sequence[float], x4: Sequence[float],
                 ref: Sequence[float], ref_dot: Sequence[float], ref_ddot: Sequence[float],
                 dhat_law: Sequence[float]) -> Tuple[List[float], List[float]]:
    """Attitude loop: returns (s2, torque command tau = J u2).

    e2 = wrap(x3d - x3) (yaw wrapped), s2 = e2' + lam2 e2 (eq:s);
    u2 = x3d'' - f2(x4) - dhat2 + lam2 e2' + k2 sat(s2/mu2) + L2 s2 (eq:u).
    """
    gyro_term = f2(cfg.f2_coef, x4)
    s = [0.0, 0.0, 0.0]
    tau = [0.0, 0.0, 0.0]
    for i in range(3):
        e = ref[i] - eta[i]
        if i == 2:
            e = wrap_angle(e)
        ed = ref_dot[i] - x4[i]
        s[i] = ed + cfg.lambda2[i] * e
        u2 = (ref_ddot[i] - gyro_term[i] - dhat_law[i] + cfg.lambda2[i] * ed
              + cfg.k2[i] * sat(s[i] / cfg.mu2[i]) + cfg.gain_l2[i] * s[i])
        tau[i] = cfg.inertia[i] * u2
    return s, tau


# ---- mixers, SPEC 5 (eq:motorMixing) ---------------------------------------------------------

def _dead_zone(force: List[float], fmin: float) -> Tuple[List[float], int]:
    """A motor asked for a force below fmin produces nothing (the firmware sends PWM 0 below
    THRUST_MIN): its force becomes 0. Returns (forces produced, F_DEAD_ZONE if any motor was
    below fmin, 0 counting, else 0)."""
    return [0.0 if f < fmin else f for f in force], (F_DEAD_ZONE if min(force) < fmin else 0)


def mix_x(thrust: float, torque: Sequence[float], arm: float, kappa: float,
          fmax: float, fmin: float = 0.0) -> Tuple[List[float], float, List[float], int]:
    """Crazyflie X mixer with prioritised desaturation (roll/pitch, then yaw, then collective).

    Motor order M1 front-right, M2 rear-right, M3 rear-left, M4 front-left; arm = a =
    ARM_LENGTH/sqrt(2). F_i = T/4 + rp_i + yaw_i with rp = [-A-B, -A+B, A+B, A-B],
    yaw = [-Y, +Y, -Y, +Y], A = tx/(4a), B = ty/(4a), Y = tz/(4 kappa).
    Forces below fmin are then zeroed (dead zone) and the applied wrench is that of the
    forces produced. Returns (normalised motors F_i/fmax, applied T, applied torque, flags).
    """
    flags = 0
    a_ = torque[0] / (4.0 * arm)
    b_ = torque[1] / (4.0 * arm)
    y_ = torque[2] / (4.0 * kappa)
    spread = 2.0 * (abs(a_) + abs(b_))
    if spread > fmax:  # roll/pitch alone do not fit: scale them, keep their ratio
        scale = fmax / spread
        a_ *= scale
        b_ *= scale
        flags |= F_RP_DESAT
    rp = [-a_ - b_, -a_ + b_, a_ + b_, a_ - b_]
    if y_ != 0.0:
        up, down = ((1, 3), (0, 2)) if y_ > 0.0 else ((0, 2), (1, 3))
        up_max = max(rp[up[0]], rp[up[1]])
        down_min = min(rp[down[0]], rp[down[1]])
        room = fmax - (up_max - down_min)
        if 2.0 * abs(y_) > room:
            y_ *= _clamp(room / (2.0 * abs(y_)), 0.0, 1.0)
            flags |= F_YAW_DESAT
    mix = [rp[0] - y_, rp[1] + y_, rp[2] - y_, rp[3] + y_]
    per_motor = thrust / 4.0
    collective = _clamp(per_motor, -min(mix), fmax - max(mix))
    if collective != per_motor:
        flags |= F_THRUST_DESAT
    force, dead = _dead_zone([_clamp(collective + m, 0.0, fmax) for m in mix], fmin)
    flags |= dead
    f1, f2_, f3, f4 = force
    applied_thrust = f1 + f2_ + f3 + f4
    applied_torque = [arm * (-f1 - f2_ + f3 + f4), arm * (-f1 + f2_ + f3 - f4),
                      kappa * (-f1 + f2_ - f3 + f4)]
    return [f / fmax for f in force], applied_thrust, applied_torque, flags


def mix_plus(thrust: float, torque: Sequence[float], k_t: float, k_q: float, arm: float,
             fmax: float, fmin: float = 0.0) -> Tuple[List[float], float, List[float], int]:
    """The paper's "+" mixer on rotor speeds squared, signs corrected (SPEC 5), clip only,
    then the dead zone below fmin as in :func:`mix_x`.

    Rotor 1 on +x, 2 on -y, 3 on -x, 4 on +y; l = arm (the paper's 92 mm); F_i = kT W_i^2.
    """
    tx, ty, tz = torque
    base = thrust / (4.0 * k_t)
    w_sq = [base - ty / (2.0 * arm * k_t) + tz / (4.0 * k_q),
            base - tx / (2.0 * arm * k_t) - tz / (4.0 * k_q),
            base + ty / (2.0 * arm * k_t) + tz / (4.0 * k_q),
            base + tx / (2.0 * arm * k_t) - tz / (4.0 * k_q)]
    force = [k_t * w for w in w_sq]
    flags = F_THRUST_DESAT if any(f < 0.0 or f > fmax for f in force) else 0
    force, dead = _dead_zone([_clamp(f, 0.0, fmax) for f in force], fmin)
    flags |= dead
    f1, f2_, f3, f4 = force
    applied_torque = [arm * (f4 - f2_), arm * (f3 - f1), (k_q / k_t) * (f1 - f2_ + f3 - f4)]
    return [f / fmax for f in force], f1 + f2_ + f3 + f4, applied_torque, flags


def motor_model_coefficients(tau_s: float, dt: float) -> Tuple[float, float]:
    """First-order motor model seen by the observers (SPEC 3): (lag_end, lag_mean).

    With r = dt/tau: lag_end = exp(-r) (state after one interval), lag_mean = (1 - exp(-r))/r
    (interval mean weight of the initial offset). tau = 0: (0, 0), the model is off.
    """
    if tau_s <= 0.0:
        return 0.0, 0.0
    r = dt / tau_s
    return math.exp(-r), -math.expm1(-r) / r


# ---- the composite controller, SPEC 6 ---------------------------------------------------------

class _Config:
    """Parameters as plain floats plus the coefficients derived once.

    Every parameter is first rounded to float32, the value the C core actually holds: the
    reference then differs from the C only in its arithmetic. (Without this, g = 9.81 vs
    float32 9.8100004 alone is a 4e-7 m/s^2 bias that HGDO + SMC, an integrator on replayed
    inputs, sums to ~1e-3 m/s^2 over a 40 s flight.)
    """

    def __init__(self, params):
        def num(name):
            return float(np.float32(getattr(params, name)))

        def vec(name):
            v = tuple(float(np.float32(x)) for x in getattr(params, name))
            if len(v) != 3:
                raise ValueError(f"{name}: expected 3 numbers")
            return v

        self.mass = num("mass_kg")
        self.inertia = vec("inertia_kgm2")
        self.g = num("gravity_mps2")
        self.arm = num("arm_length_m") / math.sqrt(2.0)
        self.kappa = num("thrust_to_torque_m")
        self.fmax = num("motor_thrust_max_n")
        self.fmin = num("motor_thrust_min_n")
        self.thrust_min = num("thrust_min_n")
        self.thrust_max = num("thrust_max_n")
        self.k_t = num("plus_thrust_coeff")
        self.k_q = num("plus_torque_coeff")
        self.plus_arm = num("plus_arm_m")
        self.lambda1, self.k1 = vec("lambda1"), vec("k1")
        self.gain_l1, self.mu1 = vec("gain_l1"), vec("mu1")
        self.lambda2, self.k2 = vec("lambda2"), vec("k2")
        self.gain_l2, self.mu2 = vec("gain_l2"), vec("mu2")
        self.uz_min = num("uz_min_mps2")
        self.tan_tilt_max = math.tan(num("tilt_max_rad"))
        self.dhat1_limit = num("dhat1_limit_mps2")
        self.dhat2_limit = num("dhat2_limit_radps2")
        observer = _enum(params.observer, OBSERVER_CODES, "observer")
        self.observer_kind = {v: k for k, v in OBSERVER_CODES.items()}[observer]
        self.observer_on = self.observer_kind != "off"
        disc = _enum(params.discretisation, {"exact": 0, "euler": 1}, "discretisation")
        self.mixer_plus = _enum(params.mixer, {"x": 0, "plus_paper": 1}, "mixer") == 1
        self.fault_hold_ticks = int(params.fault_hold_ticks)

        tick, outer, inner = (int(params.tick_rate_hz), int(params.outer_rate_hz),
                              int(params.inner_rate_hz))
        if tick <= 0 or outer <= 0 or inner <= 0 or tick % outer or tick % inner:
            raise ValueError("rates: outer_rate_hz and inner_rate_hz must divide tick_rate_hz")
        self.ticks_per_outer = tick // outer
        self.ticks_per_inner = tick // inner
        self.dt_outer = 1.0 / outer
        self.dt_inner = 1.0 / inner
        for name, value in (("mass_kg", self.mass), ("motor_thrust_max_n", self.fmax)):
            if not value > 0.0:
                raise ValueError(f"{name}: must be > 0")
        for name in ("inertia_kgm2", "mu1", "mu2"):
            if not all(x > 0.0 for x in getattr(params, name)):
                raise ValueError(f"{name}: must be > 0")
        method = "exact" if disc == 0 else "euler"
        self.eps1, self.eps2, self.method = num("eps1"), num("eps2"), method
        observer_coefficients(self.eps1, self.dt_outer, method)  # validates eps, dt
        observer_coefficients(self.eps2, self.dt_inner, method)
        self.ref_wn = num("ref_wn_radps")
        self.f2_coef = f2_coefficients(self.inertia)
        self.lag_end, self.lag_mean = motor_model_coefficients(num("motor_tau_s"),
                                                               self.dt_inner)


def _enum(value, table: Dict[str, int], name: str) -> int:
    if isinstance(value, str):
        if value not in table:
            raise ValueError(f"{name}: unknown value {value!r}")
        return table[value]
    value = int(value)
    if value not in table.values():
        raise ValueError(f"{name}: unknown value {value!r}")
    return value


def _mode_code(mode) -> int:
    """Setpoint mode as its integer code; -1 for anything unknown (rejected as bad input)."""
    if isinstance(mode, str):
        return _MODE_NAMES.get(mode, -1)
    try:
        code = int(mode)
    except (TypeError, ValueError):
        return -1
    return code if code in (MODE_OFF, MODE_POSITION, MODE_ATTITUDE) else -1


def _vec3(value) -> List[float]:
    return [float(x) for x in np.asarray(value, dtype=np.float64).reshape(3)]


def _bad(values: Sequence[float], limit: float) -> bool:
    """Not finite, or above the plausibility limit (contract 2a)."""
    return any(not math.isfinite(x) or abs(x) > limit for x in values)


def _zero_output() -> Dict[str, object]:
    out: Dict[str, object] = {name: ([0.0] * n if n > 1 else 0.0)
                              for name, n in OUTPUT_FIELDS}
    out["status"] = 0
    out["event_flags"] = 0
    return out


class ReferenceController:
    """Float64 model of hgdo_controller_t + hgdo_step (csrc/hgdo.h, SPEC 6).

    ``step`` takes any objects with the attributes of hgdo.Measurement / hgdo.Setpoint and
    returns a dict with the hgdo_output_t fields; ``run`` takes the structured input arrays of
    the C batch (hgdo.measurement_array / hgdo.setpoint_array) and returns a structured array
    of REFERENCE_OUTPUT_DTYPE. Like the C output struct, the output persists between ticks:
    fields of a loop that did not run keep their previous values.
    """

    def __init__(self, params):
        self.params = params
        self.cfg = _Config(params)
        cfg = self.cfg
        self.obs1 = make_observer(cfg.observer_kind, cfg.eps1, cfg.dt_outer, cfg.method)
        self.obs2 = make_observer(cfg.observer_kind, cfg.eps2, cfg.dt_inner, cfg.method)
        self.ref = RefFilter(self.cfg.ref_wn, self.cfg.dt_inner)
        self.reset()

    # -- state -------------------------------------------------------------------------------

    def _reset_state(self) -> None:
        """Every integrating state to its start value (contract 12); the output is kept."""
        self.obs1.reset()
        self.obs2.reset()
        self.ref.reset()
        self.thrust_cmd = 0.0                 # held collective command [N]
        self.eta_cmd = [0.0, 0.0, 0.0]        # held angle command, yaw wrapped [rad]
        self.have_outer_cmd = False
        self.applied_thrust = 0.0             # observer-side applied thrust, last inner tick
        self.applied_torque = [0.0, 0.0, 0.0]
        self.model_thrust = 0.0               # motor-model states
        self.model_torque = [0.0, 0.0, 0.0]
        self.model_initialised = False        # starts at the first applied wrench
        self.accel_sum = [0.0, 0.0, 0.0]      # sum of b(eta) T_app/m since the last outer tick
        self.accel_count = 0

    def _clear_held(self) -> None:
        """The held output to zero: motors and wrench of the last valid inner tick."""
        self.last_motor = [0.0, 0.0, 0.0, 0.0]
        self.held_wrench = {"thrust_n": 0.0, "torque_nm": [0.0, 0.0, 0.0], "thrust_cmd_n": 0.0,
                            "torque_cmd_nm": [0.0, 0.0, 0.0]}

    def reset(self) -> None:
        """Start state, and a zeroed output (as hgdo.Controller.reset)."""
        self._reset_state()
        self._clear_held()
        self.fault_ticks = 0
        self.out = _zero_output()

    # -- one tick ----------------------------------------------------------------------------

    def step(self, measurement, setpoint, tick: int) -> Dict[str, object]:
        """One tick of the caller's clock; returns the output (numpy arrays, floats, ints)."""
        meas = (_vec3(measurement.position_m), _vec3(measurement.velocity_mps),
                _vec3(measurement.eta_rad), _vec3(measurement.gyro_radps))
        sp = (_mode_code(setpoint.mode), _vec3(setpoint.position_m),
              _vec3(setpoint.velocity_mps), _vec3(setpoint.acceleration_mps2),
              float(setpoint.yaw_rad), _vec3(setpoint.eta_rad), float(setpoint.thrust_n))
        self._tick(meas, sp, int(tick))
        result: Dict[str, object] = {}
        for name, n in OUTPUT_FIELDS:
            value = self.out[name]
            result[name] = np.array(value, dtype=np.float64) if n > 1 else value
        result["status"] = int(self.out["status"])
        result["event_flags"] = int(self.out["event_flags"])
        return result

    def run(self, meas_array: np.ndarray, sp_array: np.ndarray, first_tick: int = 1) -> np.ndarray:
        """Ticks first_tick, first_tick + 1, ... on structured input arrays; one output row per
        tick (REFERENCE_OUTPUT_DTYPE: float64 fields named and shaped like hgdo_output_t)."""
        n = len(meas_array)
        if len(sp_array) != n:
            raise ValueError(f"measurements and setpoints differ in length: {n} vs {len(sp_array)}")
        m_cols = [meas_array[name].astype(np.float64).tolist()
                  for name in ("position_m", "velocity_mps", "eta_rad", "gyro_radps")]
        s_mode = sp_array["mode"].tolist()
        s_cols = [sp_array[name].astype(np.float64).tolist()
                  for name in ("position_m", "velocity_mps", "acceleration_mps2", "yaw_rad",
                               "eta_rad", "thrust_n")]
        rows = []
        for k in range(n):
            meas = (m_cols[0][k], m_cols[1][k], m_cols[2][k], m_cols[3][k])
            sp = (_mode_code(s_mode[k]), s_cols[0][k], s_cols[1][k], s_cols[2][k],
                  s_cols[3][k], s_cols[4][k], s_cols[5][k])
            self._tick(meas, sp, first_tick + k)
            out = self.out
            rows.append(tuple(out[name] for name, _ in OUTPUT_FIELDS))
        return np.array(rows, dtype=REFERENCE_OUTPUT_DTYPE)

    def _tick(self, meas, sp, tick: int) -> None:
        cfg, out = self.cfg, self.out
        pos, vel, eta, gyro = meas
        mode, sp_pos, sp_vel, sp_acc, sp_yaw, sp_eta, sp_thrust = sp

        # (a) what this tick reads (hgdo_step_reads): on a steady position-mode tick only the
        # mode when no loop is due, the attitude measurement when only the inner loop is
        steady = (mode == MODE_POSITION and self.fault_ticks == 0 and self.have_outer_cmd
                  and tick % cfg.ticks_per_outer != 0)
        if steady and tick % cfg.ticks_per_inner != 0:
            out["status"] = STATUS_OK
            out["event_flags"] = 0
            out["motor"] = list(self.last_motor)
            return
        attitude_bad = _bad(eta, LIMIT_ANGLE_RAD) or _bad(gyro, LIMIT_GYRO_RADPS)
        # input check of what is read: hold the last valid motors and wrench (state
        # untouched), then cut both and restart every integrating state
        if attitude_bad or (not steady and (
                mode < 0 or _bad(pos, LIMIT_POSITION_M) or _bad(vel, LIMIT_VELOCITY_MPS)
                or _bad(sp_pos, LIMIT_POSITION_M) or _bad(sp_vel, LIMIT_VELOCITY_MPS)
                or _bad(sp_acc, LIMIT_ACCEL_MPS2) or _bad((sp_yaw,), LIMIT_ANGLE_RAD)
                or _bad(sp_eta, LIMIT_ANGLE_RAD) or _bad((sp_thrust,), LIMIT_THRUST_N))):
            self.fault_ticks += 1
            if self.fault_ticks <= cfg.fault_hold_ticks:
                out["event_flags"] = F_HOLD
            else:
                self._reset_state()
                self._clear_held()
                out["event_flags"] = F_CUT
            out["motor"] = list(self.last_motor)
            for name, value in self.held_wrench.items():
                out[name] = list(value) if isinstance(value, list) else value
            out["status"] = STATUS_ERR_INPUT
            return

        # (b) null setpoint: zero thrust, full reset
        if mode == MODE_OFF:
            self._reset_state()
            self._clear_held()
            self.fault_ticks = 0
            out["motor"] = [0.0, 0.0, 0.0, 0.0]
            out["thrust_n"] = 0.0
            out["thrust_cmd_n"] = 0.0
            out["torque_nm"] = [0.0, 0.0, 0.0]
            out["torque_cmd_nm"] = [0.0, 0.0, 0.0]
            out["status"] = STATUS_OK
            out["event_flags"] = F_CUT
            return

        if self.fault_ticks > 0:
            # valid input after a hold: the observers re-anchor at their next sample
            self.obs1.resync()
            self.obs2.resync()
        flags = 0
        outer_due = tick % cfg.ticks_per_outer == 0
        inner_due = tick % cfg.ticks_per_inner == 0

        if mode == MODE_ATTITUDE:
            # (c) inner loop only, on the given angles and thrust
            self.obs1.reset()
            self.accel_sum = [0.0, 0.0, 0.0]
            self.accel_count = 0
            self.eta_cmd = [sp_eta[0], sp_eta[1], wrap_angle(sp_eta[2])]
            self.thrust_cmd = _clamp(sp_thrust, 0.0, cfg.thrust_max)
            # The given angles and thrust count as the held command: a later switch to
            # POSITION off the outer grid keeps them until the next outer tick (only
            # init/reset/OFF leave "no outer command yet"; the C core does the same).
            self.have_outer_cmd = True
            out["eta_cmd_rad"] = list(sp_eta)
        elif outer_due or not self.have_outer_cmd:
            # (d) position loop
            flags |= self._outer(pos, vel, eta, sp_pos, sp_vel, sp_acc, sp_yaw, outer_due)

        if inner_due:
            flags |= self._inner(eta, gyro)
        else:
            out["motor"] = list(self.last_motor)

        self.fault_ticks = 0
        out["status"] = STATUS_OK
        out["event_flags"] = flags

    def _outer(self, pos, vel, eta, sp_pos, sp_vel, sp_acc, sp_yaw, on_grid: bool) -> int:
        """Outer tick (SPEC 6): HGDO1 update with the averaged applied acceleration, SMC1."""
        cfg, out = self.cfg, self.out
        flags = F_OUTER
        if on_grid:
            w1 = [0.0, 0.0, cfg.g]  # w1 = g_vec - mean of b(eta) T_app/m over the interval
            if self.accel_count > 0:
                inv = 1.0 / self.accel_count
                w1 = [w1[i] - self.accel_sum[i] * inv for i in range(3)]
            self.obs1.update(vel, w1)
            self.accel_sum = [0.0, 0.0, 0.0]
            self.accel_count = 0
        dhat = self.obs1.dhat
        dhat_law, law_flags = self._law_estimate(dhat, cfg.dhat1_limit)
        flags |= law_flags
        s1, u1, eta_cmd, thrust, smc_flags = position_smc(cfg, pos, vel, sp_pos, sp_vel, sp_acc,
                                                          sp_yaw, dhat_law)
        self.eta_cmd = eta_cmd
        self.thrust_cmd = thrust
        self.have_outer_cmd = True
        out["dhat1_mps2"] = list(dhat)
        out["s1"] = s1
        out["u1_mps2"] = u1
        out["eta_cmd_rad"] = list(eta_cmd)
        out["thrust_cmd_n"] = thrust
        return flags | smc_flags

    def _law_estimate(self, dhat, limit: float):
        """The estimate the control law uses: 0 with the observer off, else clamped."""
        if not self.cfg.observer_on:
            return [0.0, 0.0, 0.0], 0
        dhat_law, clamped = clamp_estimate(dhat, limit)
        return dhat_law, (F_DHAT_CLAMP if clamped else 0)

    def _inner(self, eta, gyro) -> int:
        """Inner tick (SPEC 6): x4, HGDO2, reference filter, SMC2, mixer, motor model."""
        cfg, out = self.cfg, self.out
        flags = F_INNER
        x4 = euler_rates(eta, gyro)
        # w2 = -f2(x4) - u2_app over the interval that ends now (x4 and torque of its start)
        f2_prev = f2(cfg.f2_coef, self.obs2.x_prev)
        w2 = [-f2_prev[i] - self.applied_torque[i] / cfg.inertia[i] for i in range(3)]
        self.obs2.update(x4, w2)
        ref, ref_dot, ref_ddot = self.ref.step(self.eta_cmd)
        dhat = self.obs2.dhat
        dhat_law, law_flags = self._law_estimate(dhat, cfg.dhat2_limit)
        flags |= law_flags
        s2, torque_cmd = attitude_smc(cfg, eta, x4, ref, ref_dot, ref_ddot, dhat_law)
        if cfg.mixer_plus:
            motor, thrust_app, torque_app, mix_flags = mix_plus(
                self.thrust_cmd, torque_cmd, cfg.k_t, cfg.k_q, cfg.plus_arm, cfg.fmax, cfg.fmin)
        else:
            motor, thrust_app, torque_app, mix_flags = mix_x(
                self.thrust_cmd, torque_cmd, cfg.arm, cfg.kappa, cfg.fmax, cfg.fmin)
        flags |= mix_flags

        # motor model seen by the observers (SPEC 3): interval mean, then the end state; it
        # starts at the first applied wrench (the motors produce it: no start-up dip)
        if not self.model_initialised:
            self.model_thrust = thrust_app
            self.model_torque = list(torque_app)
            self.model_initialised = True
        lag_end, lag_mean = cfg.lag_end, cfg.lag_mean
        self.applied_thrust = thrust_app + (self.model_thrust - thrust_app) * lag_mean
        self.model_thrust = thrust_app + (self.model_thrust - thrust_app) * lag_end
        for i in range(3):
            offset = self.model_torque[i] - torque_app[i]
            self.applied_torque[i] = torque_app[i] + offset * lag_mean
            self.model_torque[i] = torque_app[i] + offset * lag_end
        b = thrust_direction(eta)
        accel = self.applied_thrust / cfg.mass
        for i in range(3):
            self.accel_sum[i] += b[i] * accel
        self.accel_count += 1

        self.last_motor = list(motor)
        self.held_wrench = {"thrust_n": thrust_app, "torque_nm": list(torque_app),
                            "thrust_cmd_n": self.thrust_cmd, "torque_cmd_nm": list(torque_cmd)}
        out["motor"] = list(motor)
        out["thrust_n"] = thrust_app
        out["torque_nm"] = list(torque_app)
        out["thrust_cmd_n"] = self.thrust_cmd
        out["torque_cmd_nm"] = list(torque_cmd)
        out["dhat2_radps2"] = list(dhat)
        out["eta_ref_rad"] = ref
        out["eta_ref_dot_radps"] = ref_dot
        out["eta_ref_ddot_radps2"] = ref_ddot
        out["eta_dot_radps"] = x4
        out["s2"] = s2
        return flags
