"""Reference quadrotor plant: the full nonlinear rigid body of SPEC.md section 2.

This is the "truth" for closed-loop simulation tests, not the controller's model. It keeps

* position ``p`` [m] and velocity ``v`` [m/s] in the world frame (z up, SPEC section 1),
* attitude as a unit quaternion ``(w, x, y, z)`` rotating body to world (no Euler singularity
  inside the integrator; renormalised after every step),
* body angular rate ``omega`` [rad/s] (what a gyro measures),
* the four actual rotor forces ``F`` [N] behind a first-order motor lag,

and integrates (SPEC section 2)::

    m p''   = -m [0,0,g] + R [0,0,T] + F_ext_world + F_drag
    J w'    = -w x (J w) + tau + tau_ext_body
    F_i'    = (F_cmd_i - F_i) / motor_tau          (F = F_cmd when motor_tau = 0)
    F_cmd_i = clip(u_i, 0, 1) * thrust_max_per_motor
    (optional, all off by default, the vehicle's own non-idealities:)
    F_cmd_i = 0 below thrust_min_per_motor         (motor dead zone: the rotor does not spin)
    F_cmd_i <= a(t) thrust_max_per_motor           (battery sag caps the motor)
    a(t)    = 1 - battery_sag_per_s t - battery_sag_load mean_i clip(u_i, 0, 1)
    F_cmd_i *= motor_scale_i                       (per-motor thrust spread)
    F_drag  = -diag(k_xy, k_xy, k_z) (v - v_wind)  (world frame)

with fixed-step RK4 and the inputs held constant over each step. The rotor geometry is the
Crazyflie 'x' of SPEC section 5 (default) or the paper's 'plus' layout.

It also reports the *true* disturbances ``d1``, ``d2`` of the controller's simplified model
(SPEC sections 2 and 3, the paper's ``eq:d``), so tests can compare an observer to the truth.

Pure Python + numpy, float64, independent of the C core and of every other hgdo module.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PlantParams", "Plant", "SensorModel", "Sensing", "rotor_wrench", "quat_from_eta",
           "eta_from_quat", "THRUST_MIN_N"]

THRUST_MIN_N = 0.0128   # the firmware's THRUST_MIN per motor [N]: below it a rotor stops

_GEOMETRIES = ("x", "plus")


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the reference plant (SI units throughout).

    ``PlantParams()`` is the paper's vehicle (``paper()``) with the Foerster drag switched on;
    prefer the two named constructors. Frozen so that a ``Plant``'s precomputed coefficients
    can never go stale: derive variants with ``dataclasses.replace`` (or ``.replace``).

    Attributes:
        mass: vehicle mass [kg].
        inertia: principal moments (Jx, Jy, Jz) of the diagonal inertia [kg m^2].
        gravity: g [m/s^2]; gravity vector is [0, 0, g] pointing down (SPEC section 1).
        geometry: 'x' (Crazyflie, SPEC section 5) or 'plus' (the paper's layout).
        arm_length: centre-to-motor distance for 'x' [m]; motors sit at (+-a, +-a),
            a = arm_length / sqrt(2).
        kappa: yaw reaction torque per newton of rotor thrust for 'x' [m] (THRUST2TORQUE).
        kT: thrust coefficient [N s^2], used for 'plus' (only kQ/kT matters here).
        kQ: torque coefficient [N m s^2], used for 'plus'.
        l: rotor distance from the centre for 'plus' [m] (the paper's 92 mm).
        thrust_max_per_motor: maximum force of one rotor [N] (THRUST_MAX).
        motor_tau: first-order motor time constant [s]; 0 means instantaneous.
        k_xy: horizontal linear drag coefficient [N/(m/s)] (applied along world x, y).
        k_z: vertical linear drag coefficient [N/(m/s)] (along world z). Drag is taken in the
            world frame, not the body frame: equal at level attitude, and the difference at
            moderate tilt is far below the uncertainty of the coefficients.
        thrust_min_per_motor: motor dead zone [N]: a commanded rotor force below it gives no
            thrust (THRUST_MIN_N = 0.0128 N on the Crazyflie); 0 = none.
        battery_sag_per_s: fraction of the maximum rotor force lost per second of flight
            (the cell discharging) [1/s]; 0 = none.
        battery_sag_load: fraction of the maximum rotor force lost at full load (mean motor
            command 1; the cell's internal resistance) [-]. The firmware compensates the
            supply voltage, so a command gets its force until the sagging battery caps it.
        motor_scale: per-motor thrust factor (rotor, motor and propeller spread) [-].
    """

    mass: float = 0.028
    inertia: tuple = (1.4e-5, 1.4e-5, 2.17e-5)
    gravity: float = 9.81
    geometry: str = "x"
    arm_length: float = 0.046
    kappa: float = 0.0069929
    kT: float = 2.88e-8
    kQ: float = 7.24e-10
    l: float = 0.092
    thrust_max_per_motor: float = 0.12
    motor_tau: float = 0.0
    k_xy: float = 5.7e-3
    k_z: float = 6.4e-3
    thrust_min_per_motor: float = 0.0
    battery_sag_per_s: float = 0.0
    battery_sag_load: float = 0.0
    motor_scale: tuple = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self):
        # Normalise the inertia to a tuple of floats (accepts lists / arrays) before checking.
        try:
            inertia = tuple(float(j) for j in np.asarray(self.inertia, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            raise ValueError("inertia: must be three numbers (Jx, Jy, Jz) [kg m^2]") from None
        if len(inertia) != 3:
            raise ValueError("inertia: must be three numbers (Jx, Jy, Jz) [kg m^2]")
        object.__setattr__(self, "inertia", inertia)
        try:
            scale = tuple(float(c) for c in np.asarray(self.motor_scale,
                                                       dtype=float).reshape(-1))
        except (TypeError, ValueError):
            raise ValueError("motor_scale: must be four numbers [-]") from None
        if len(scale) != 4 or any(not (math.isfinite(c) and c > 0.0) for c in scale):
            raise ValueError(f"motor_scale: must be four finite numbers > 0, got {scale}")
        object.__setattr__(self, "motor_scale", scale)
        if any(not (math.isfinite(j) and j > 0.0) for j in inertia):
            raise ValueError(f"inertia: every moment must be finite and > 0, got {inertia}")
        for name in ("mass", "gravity", "arm_length", "kappa", "kT", "kQ", "l",
                     "thrust_max_per_motor", "motor_tau", "k_xy", "k_z",
                     "thrust_min_per_motor", "battery_sag_per_s", "battery_sag_load"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                                 np.integer)):
                raise ValueError(f"{name}: must be a real number, got {value!r}")
            value = float(value)
            object.__setattr__(self, name, value)
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value}")
        for name in ("mass", "arm_length", "kappa", "kT", "kQ", "l", "thrust_max_per_motor"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("gravity", "motor_tau", "k_xy", "k_z", "thrust_min_per_motor",
                     "battery_sag_per_s", "battery_sag_load"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.battery_sag_load >= 1.0:
            raise ValueError(f"battery_sag_load: must be < 1, got {self.battery_sag_load}")
        if self.thrust_min_per_motor >= self.thrust_max_per_motor:
            raise ValueError("thrust_min_per_motor: must be below thrust_max_per_motor, got "
                             f"{self.thrust_min_per_motor}")
        if self.geometry not in _GEOMETRIES:
            raise ValueError(f"geometry: must be one of {_GEOMETRIES}, got {self.geometry!r}")

    @classmethod
    def paper(cls, **overrides) -> "PlantParams":
        """The paper's Table 1 vehicle (SPEC section 7 'paper'): m = 0.028 kg,
        J = diag(1.4, 1.4, 2.17)e-5, kT, kQ, l = 0.092 m (for geometry='plus'),
        THRUST_MAX 0.12 N, no motor lag, no drag. ``overrides`` replace any field."""
        base = dict(mass=0.028, inertia=(1.4e-5, 1.4e-5, 2.17e-5), geometry="x",
                    arm_length=0.046, kappa=0.0069929, kT=2.88e-8, kQ=7.24e-10, l=0.092,
                    thrust_max_per_motor=0.12, motor_tau=0.0, k_xy=0.0, k_z=0.0)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def crazyflie(cls, **overrides) -> "PlantParams":
        """Crazyflie 2.1 firmware constants (CRAZYFLIE.md 'Constants'): m = 0.029 kg,
        Foerster J, ARM_LENGTH 0.046 m, THRUST2TORQUE 0.0069929 m, THRUST_MAX 0.12 N,
        30 ms motor lag, Foerster linear drag. ``overrides`` replace any field."""
        base = dict(mass=0.029, inertia=(16.571710e-6, 16.655602e-6, 29.261652e-6),
                    geometry="x", arm_length=0.046, kappa=0.0069929,
                    thrust_max_per_motor=0.12, motor_tau=0.03, k_xy=5.7e-3, k_z=6.4e-3)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def crazyflie_realistic(cls, **overrides) -> "PlantParams":
        """``crazyflie()`` with the vehicle's non-idealities on: the motor dead zone below
        THRUST_MIN (0.0128 N), battery sag (2 %/min discharge, 25 % of the maximum force
        lost at full load, so about 15 % at hover: the cap sits ~40 % above hover instead
        of 70 %). ``overrides`` replace any field."""
        base = dict(thrust_min_per_motor=THRUST_MIN_N, battery_sag_per_s=0.02 / 60.0,
                    battery_sag_load=0.25)
        base.update(overrides)
        return cls.crazyflie(**base)

    def replace(self, **changes) -> "PlantParams":
        """Copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def hover_force_per_motor(self) -> float:
        """Rotor force that balances gravity with four equal rotors, m g / 4 [N]."""
        return self.mass * self.gravity / 4.0

    @property
    def hover_command(self) -> float:
        """Normalised motor command (0..1) for hover, m g / (4 THRUST_MAX) [-]."""
        return self.hover_force_per_motor / self.thrust_max_per_motor


def _wrench_coeffs(params: PlantParams):
    """Per-rotor lever arms (cx, cy, cz) so that tau_x = sum cx_i F_i etc. [m]."""
    if params.geometry == "x":
        # SPEC section 5: M1 (+a,-a), M2 (-a,-a), M3 (-a,+a), M4 (+a,+a); M1/M3 react -z.
        a = params.arm_length / math.sqrt(2.0)
        k = params.kappa
        return ((-a, -a, a, a), (-a, a, a, -a), (-k, k, -k, k))
    # 'plus' (the paper's torque model): 1 on +x, 2 on -y, 3 on -x, 4 on +y.
    # Yaw is kQ W^2 = (kQ/kT) F per rotor; the paper's printed "l kQ" has a stray l (SPEC 5).
    l = params.l
    r = params.kQ / params.kT
    return ((0.0, -l, 0.0, l), (-l, 0.0, l, 0.0), (r, -r, r, -r))


def rotor_wrench(params: PlantParams, forces) -> tuple:
    """Total thrust and body torque produced by four rotor forces (SPEC section 5).

    Args:
        params: plant parameters (geometry, arm, kappa / kQ, kT, l).
        forces: four rotor forces F1..F4 [N].

    Returns:
        (T [N], tau [N m] as a float64 array of 3, body frame).
    """
    f = np.asarray(forces, dtype=float).reshape(4)
    cx, cy, cz = _wrench_coeffs(params)
    return float(f.sum()), np.array([np.dot(cx, f), np.dot(cy, f), np.dot(cz, f)])


def quat_from_eta(eta) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of R = Rz(psi) Ry(theta) Rx(phi) (the paper's eq:3).

    Args:
        eta: (phi, theta, psi) [rad].
    """
    phi, theta, psi = (float(e) for e in np.asarray(eta, dtype=float).reshape(3))
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return np.array([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy])


def _eta_from_q(qw, qx, qy, qz):
    # ZYX angles from the rotation matrix entries R21, R22, R20, R10, R00 (atan2 everywhere,
    # so theta near +-pi/2 stays finite; phi and psi are then not unique).
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    r20 = 2.0 * (qx * qz - qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    return (math.atan2(r21, r22), math.atan2(-r20, math.hypot(r21, r22)),
            math.atan2(r10, r00))


def eta_from_quat(q) -> np.ndarray:
    """ZYX Euler angles (phi, theta, psi) [rad] of a unit quaternion (w, x, y, z);
    theta in [-pi/2, pi/2], phi and psi in [-pi, pi]."""
    qw, qx, qy, qz = (float(c) for c in np.asarray(q, dtype=float).reshape(4))
    return np.array(_eta_from_q(qw, qx, qy, qz))


def _vec(value, n, name):
    """Finite float tuple of length n from a sequence; ValueError naming the argument."""
    try:
        arr = np.asarray(value, dtype=float).reshape(n)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be {n} numbers, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr}")
    return tuple(float(x) for x in arr)


_ZERO3 = (0.0, 0.0, 0.0)


class Plant:
    """Full nonlinear quadrotor, fixed-step RK4 (SPEC section 2).

    Args:
        params: ``PlantParams`` (default ``PlantParams.crazyflie()``).
        dt: step length of ``step()`` [s].
        substeps: RK4 steps per ``dt`` (inputs held over the whole ``dt``).

    The motor lag is linear with the command held over a step, so the rotor forces are
    integrated exactly (an exponential evaluated at the RK4 stage times) rather than by RK4:
    no stability limit on motor_tau / dt, and the 63 % point falls exactly at motor_tau.
    """

    def __init__(self, params: PlantParams | None = None, dt: float = 1e-3, substeps: int = 1):
        if params is None:
            params = PlantParams.crazyflie()
        if not isinstance(params, PlantParams):
            raise ValueError(f"params: must be a PlantParams, got {type(params).__name__}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) \
                or not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: must be finite and > 0 [s], got {dt!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) \
                or substeps < 1:
            raise ValueError(f"substeps: must be an integer >= 1, got {substeps!r}")
        self.params = params
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._h = self.dt / self.substeps

        jx, jy, jz = params.inertia
        # Euler's equations: w' = (tau + (Jy-Jz) wy wz, ...)/J, i.e. -(w x Jw)/J, per axis.
        self._cj = ((jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz)
        self._invJ = (1.0 / jx, 1.0 / jy, 1.0 / jz)
        self._inv_m = 1.0 / params.mass
        self._g = params.gravity
        self._kxy_m = params.k_xy / params.mass
        self._kz_m = params.k_z / params.mass
        self._fmax = params.thrust_max_per_motor
        self._sag = params.battery_sag_per_s > 0.0 or params.battery_sag_load > 0.0
        self._cx, self._cy, self._cz = _wrench_coeffs(params)
        tau_m = params.motor_tau
        if tau_m > 0.0:
            self._e_half = math.exp(-0.5 * self._h / tau_m)  # decay over half an RK4 step
            self._e_dt = math.exp(-self.dt / tau_m)           # decay over the whole dt
        else:
            self._e_half = self._e_dt = 0.0
        self.reset()

    # ------------------------------------------------------------------ state setup
    def reset(self, p=None, v=None, eta=None, quaternion=None, omega=None, rotor_forces=None):
        """Set the state; time and the non-finite command counter go back to 0.

        Args:
            p: position [m], world (default 0).
            v: velocity [m/s], world (default 0).
            eta: (phi, theta, psi) [rad] ZYX Euler angles; or give ``quaternion``.
            quaternion: (w, x, y, z) body-to-world, normalised here (default level).
            omega: body angular rate [rad/s] (default 0).
            rotor_forces: four actual rotor forces [N], >= 0 (default m g / 4 each, which
                with level attitude and zero v, omega is an equilibrium).

        The held inputs become "command = current rotor forces, no external force, torque or
        wind", so the derivative read-outs are meaningful before the first ``step()``.
        """
        self._p = _vec(_ZERO3 if p is None else p, 3, "p")
        self._v = _vec(_ZERO3 if v is None else v, 3, "v")
        self._w = _vec(_ZERO3 if omega is None else omega, 3, "omega")
        if eta is not None and quaternion is not None:
            raise ValueError("eta, quaternion: give at most one of them")
        if quaternion is not None:
            q = _vec(quaternion, 4, "quaternion")
            n = math.sqrt(sum(c * c for c in q))
            if n < 1e-12:
                raise ValueError("quaternion: must have non-zero norm")
            self._q = tuple(c / n for c in q)
        elif eta is not None:
            self._q = tuple(float(c) for c in quat_from_eta(_vec(eta, 3, "eta")))
        else:
            self._q = (1.0, 0.0, 0.0, 0.0)
        if rotor_forces is None:
            f = self.params.hover_force_per_motor
            self._F = (f, f, f, f)
        else:
            self._F = _vec(rotor_forces, 4, "rotor_forces")
            if min(self._F) < 0.0:
                raise ValueError(f"rotor_forces: must be >= 0 [N], got {self._F}")
        self.t = 0.0
        self.nonfinite_cmd_count = 0
        self._Fc = self._F
        self._fext = _ZERO3
        self._text = _ZERO3
        self._wind = _ZERO3
        return self

    def set_inputs(self, motor_cmd, force_ext_world=None, torque_ext_body=None,
                   wind_world=None):
        """Hold new inputs without advancing time (``step()`` calls this first).

        Args:
            motor_cmd: four normalised motor commands (0..1) [-]; clipped to [0, 1]; a
                non-finite entry is treated as 0 and counted in ``nonfinite_cmd_count``.
            force_ext_world: external force [N], world frame (default 0).
            torque_ext_body: external torque [N m], body frame (default 0).
            wind_world: wind velocity [m/s], world frame, seen through the drag (default 0).
        """
        try:
            n = len(motor_cmd)
        except TypeError:
            n = -1
        if n != 4:
            raise ValueError(f"motor_cmd: must have 4 entries, got {motor_cmd!r}")
        fmax = self._fmax
        us = []
        for u in motor_cmd:
            u = float(u)
            if not math.isfinite(u):  # NaN/Inf: motor off, never propagated
                self.nonfinite_cmd_count += 1
                u = 0.0
            elif u < 0.0:
                u = 0.0
            elif u > 1.0:
                u = 1.0
            us.append(u)
        self._Fc = self._rotor_commands(us)
        # External inputs come from the test harness: non-finite there is a bug, so refuse it.
        self._fext = _ZERO3 if force_ext_world is None else _vec(force_ext_world, 3,
                                                                 "force_ext_world")
        self._text = _ZERO3 if torque_ext_body is None else _vec(torque_ext_body, 3,
                                                                 "torque_ext_body")
        self._wind = _ZERO3 if wind_world is None else _vec(wind_world, 3, "wind_world")
        return self

    def _rotor_commands(self, us):
        """Commanded rotor forces [N] of clipped commands us (dead zone, battery cap,
        per-motor scale; the same operations in sim/hgdo_sim.c plant_inputs)."""
        pp = self.params
        fmax = self._fmax
        cap = fmax
        if self._sag:
            avail = 1.0 - pp.battery_sag_per_s * self.t \
                - pp.battery_sag_load * ((us[0] + us[1] + us[2] + us[3]) * 0.25)
            cap = (avail if avail > 0.0 else 0.0) * fmax
        fc = []
        for u, scale in zip(us, pp.motor_scale):
            f = u * fmax
            if f < pp.thrust_min_per_motor:
                f = 0.0
            if f > cap:
                f = cap
            fc.append(f * scale)
        return tuple(fc)

    # ------------------------------------------------------------------ integration
    def _wrench(self, F):
        cx, cy, cz = self._cx, self._cy, self._cz
        f1, f2, f3, f4 = F
        return (f1 + f2 + f3 + f4,
                cx[0] * f1 + cx[1] * f2 + cx[2] * f3 + cx[3] * f4,
                cy[0] * f1 + cy[1] * f2 + cy[2] * f3 + cy[3] * f4,
                cz[0] * f1 + cz[1] * f2 + cz[2] * f3 + cz[3] * f4)

    def _consts(self):
        # Held-input parts of the RHS: acceleration without thrust and drag-on-v [m/s^2],
        # and the external torque [N m].
        fx, fy, fz = self._fext
        wx, wy, wz = self._wind
        im = self._inv_m
        ax = fx * im + self._kxy_m * wx
        ay = fy * im + self._kxy_m * wy
        az = fz * im + self._kz_m * wz - self._g
        tx, ty, tz = self._text
        return ax, ay, az, tx, ty, tz

    def _deriv(self, s, T, tx, ty, tz, c):
        """RK4 right-hand side for s = (p, v, q, w) with thrust T [N], torque tau [N m]."""
        _, _, _, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = s
        ax0, ay0, az0, tex, tey, tez = c
        # b = R e_z (third column of R), from the quaternion.
        tm = T * self._inv_m
        kxy = self._kxy_m
        ax = 2.0 * (qx * qz + qw * qy) * tm + ax0 - kxy * vx
        ay = 2.0 * (qy * qz - qw * qx) * tm + ay0 - kxy * vy
        az = (1.0 - 2.0 * (qx * qx + qy * qy)) * tm + az0 - self._kz_m * vz
        # q' = q (x) [0, w] / 2 (body rates).
        dqw = -0.5 * (qx * wx + qy * wy + qz * wz)
        dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
        dqy = 0.5 * (qw * wy + qz * wx - qx * wz)
        dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
        cj = self._cj
        ij = self._invJ
        dwx = (tx + tex) * ij[0] + cj[0] * wy * wz
        dwy = (ty + tey) * ij[1] + cj[1] * wz * wx
        dwz = (tz + tez) * ij[2] + cj[2] * wx * wy
        return (vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dwx, dwy, dwz)

    def step(self, motor_cmd, force_ext_world=None, torque_ext_body=None, wind_world=None):
        """Advance by ``dt`` with the inputs held (zero-order hold); see ``set_inputs``.

        Returns:
            self.
        """
        self.set_inputs(motor_cmd, force_ext_world, torque_ext_body, wind_world)
        c = self._consts()
        h = self._h
        hh = 0.5 * h
        h6 = h / 6.0
        deriv = self._deriv
        s = self._p + self._v + self._q + self._w
        Wc = self._wrench(self._Fc)
        lag = self.params.motor_tau > 0.0
        if lag:
            # Wrench is linear in F, so it relaxes like F: W(t) = Wc + (W0 - Wc) e^(-t/tau).
            W0 = self._wrench(self._F)
            d = [W0[i] - Wc[i] for i in range(4)]
            eh = self._e_half
        else:
            ws = we = Wc
        for _ in range(self.substeps):
            if lag:
                ws = (Wc[0] + d[0], Wc[1] + d[1], Wc[2] + d[2], Wc[3] + d[3])
                d = [x * eh for x in d]
                wm = (Wc[0] + d[0], Wc[1] + d[1], Wc[2] + d[2], Wc[3] + d[3])
                d = [x * eh for x in d]
                we = (Wc[0] + d[0], Wc[1] + d[1], Wc[2] + d[2], Wc[3] + d[3])
            else:
                wm = Wc
            k1 = deriv(s, ws[0], ws[1], ws[2], ws[3], c)
            s2 = tuple([a + hh * b for a, b in zip(s, k1)])
            k2 = deriv(s2, wm[0], wm[1], wm[2], wm[3], c)
            s3 = tuple([a + hh * b for a, b in zip(s, k2)])
            k3 = deriv(s3, wm[0], wm[1], wm[2], wm[3], c)
            s4 = tuple([a + h * b for a, b in zip(s, k3)])
            k4 = deriv(s4, we[0], we[1], we[2], we[3], c)
            s = tuple([a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                       for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)])
        self._p = s[0:3]
        self._v = s[3:6]
        qw, qx, qy, qz = s[6:10]
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self._q = (qw * n, qx * n, qy * n, qz * n)
        self._w = s[10:13]
        if lag:
            e = self._e_dt
            self._F = tuple([fc + (f - fc) * e for f, fc in zip(self._F, self._Fc)])
        else:
            self._F = self._Fc
        self.t += self.dt
        return self

    # ------------------------------------------------------------------ read-outs
    @property
    def p(self) -> np.ndarray:
        """Position [m], world frame."""
        return np.array(self._p)

    @property
    def v(self) -> np.ndarray:
        """Velocity [m/s], world frame."""
        return np.array(self._v)

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude quaternion (w, x, y, z), body to world [-]."""
        return np.array(self._q)

    @property
    def R(self) -> np.ndarray:
        """Rotation matrix body to world, R = Rz(psi) Ry(theta) Rx(phi) [-]."""
        w, x, y, z = self._q
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])

    @property
    def eta(self) -> np.ndarray:
        """ZYX Euler angles (phi, theta, psi) [rad] (SPEC section 1)."""
        return np.array(_eta_from_q(*self._q))

    @property
    def omega(self) -> np.ndarray:
        """Body angular rate [rad/s] (what a gyro measures)."""
        return np.array(self._w)

    @property
    def rotor_forces(self) -> np.ndarray:
        """Actual rotor forces F1..F4 [N] (after the motor lag)."""
        return np.array(self._F)

    @property
    def rotor_forces_cmd(self) -> np.ndarray:
        """Rotor forces commanded by the held motor command, clip(u,0,1) THRUST_MAX [N]."""
        return np.array(self._Fc)

    @property
    def thrust(self) -> float:
        """Total thrust actually produced, sum F_i [N]."""
        return float(sum(self._F))

    @property
    def torque(self) -> np.ndarray:
        """Body torque actually produced by the rotors [N m] (SPEC section 5 allocation)."""
        return np.array(self._wrench(self._F)[1:])

    @property
    def thrust_cmd(self) -> float:
        """Total thrust of the held command (equals ``thrust`` once the motors settle) [N]."""
        return float(sum(self._Fc))

    @property
    def torque_cmd(self) -> np.ndarray:
        """Body torque of the held command [N m]."""
        return np.array(self._wrench(self._Fc)[1:])

    def _state_deriv(self):
        W = self._wrench(self._F)
        return self._deriv(self._p + self._v + self._q + self._w, W[0], W[1], W[2], W[3],
                           self._consts())

    @property
    def acceleration(self) -> np.ndarray:
        """p'' at the current state and held inputs [m/s^2], world frame."""
        return np.array(self._state_deriv()[3:6])

    @property
    def angular_acceleration(self) -> np.ndarray:
        """omega' at the current state and held inputs [rad/s^2], body frame."""
        return np.array(self._state_deriv()[10:13])

    def _H_terms(self):
        phi, theta, _ = _eta_from_q(*self._q)
        sp, cp = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        return sp, cp, st, ct

    @property
    def eta_dot(self) -> np.ndarray:
        """eta' = H(eta) omega [rad/s] (the paper's eq:H); singular at theta = +-pi/2."""
        return np.array(self._eta_dot_tuple())

    def _eta_dot_tuple(self):
        sp, cp, st, ct = self._H_terms()
        wx, wy, wz = self._w
        tt = st / ct
        a = sp * wy + cp * wz
        return (wx + tt * a, cp * wy - sp * wz, a / ct)

    @property
    def eta_ddot(self) -> np.ndarray:
        """eta'' = dH/dt omega + H omega' [rad/s^2], analytic, at the held inputs."""
        return np.array(self._eta_ddot_tuple(self._state_deriv()[10:13]))

    def _eta_ddot_tuple(self, dw):
        sp, cp, st, ct = self._H_terms()
        wx, wy, wz = self._w
        dwx, dwy, dwz = dw
        tt = st / ct
        a = sp * wy + cp * wz           # H rows 1 and 3 share this combination
        b = cp * wy - sp * wz           # = theta'
        phid = wx + tt * a
        thd = b
        # dH/dt omega = dH/dphi omega phi' + dH/dtheta omega theta'; note d(a)/dphi = b,
        # d(b)/dphi = -a, d(tan)/dtheta = 1/c^2, d(1/c)/dtheta = s/c^2.
        ict2 = 1.0 / (ct * ct)
        hd0 = tt * b * phid + a * ict2 * thd
        hd1 = -a * phid
        hd2 = b / ct * phid + a * st * ict2 * thd
        da = sp * dwy + cp * dwz
        return (hd0 + dwx + tt * da, hd1 + cp * dwy - sp * dwz, hd2 + da / ct)

    def f2(self, eta_dot=None) -> np.ndarray:
        """Model term f2(x4) of SPEC section 2 with the plant's J [rad/s^2].

        Args:
            eta_dot: x4 = (phi', theta', psi') [rad/s]; default the current true eta'.
        """
        if eta_dot is None:
            pd, td, sd = self._eta_dot_tuple()
        else:
            pd, td, sd = _vec(eta_dot, 3, "eta_dot")
        cj = self._cj
        return np.array([cj[0] * td * sd, cj[1] * pd * sd, cj[2] * pd * td])

    @property
    def b(self) -> np.ndarray:
        """b(eta) = R e_z, the third column of R [-] (SPEC section 2)."""
        w, x, y, z = self._q
        return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])

    def d1_true(self, thrust_model=None) -> np.ndarray:
        """True translational disturbance of the controller's model [m/s^2] (SPEC 2/3):
        d1 = p'' + [0,0,g] - b(eta) T_model / m.

        Args:
            thrust_model: thrust the model assumes [N]; default the actual rotor thrust,
                which gives (F_ext + F_drag)/m. Pass e.g. the mixer's applied T_app (or
                ``thrust_cmd``) to get the lumped value including motor lag and clipping.
        """
        T = self.thrust if thrust_model is None else float(thrust_model)
        if not math.isfinite(T):
            raise ValueError(f"thrust_model: must be finite, got {thrust_model!r}")
        return self.acceleration + np.array([0.0, 0.0, self._g]) - self.b * (T * self._inv_m)

    def d2_true(self, torque_model=None) -> np.ndarray:
        """True rotational disturbance of the controller's model [rad/s^2] (SPEC 2/3):
        d2 = eta'' - f2(eta') - tau_model / J (elementwise).

        Args:
            torque_model: body torque the model assumes [N m]; default the torque actually
                produced by the rotors, so d2 holds tau_ext and the model simplifications
                (Euler-rate vs body-rate dynamics). Pass the mixer's tau_app (or
                ``torque_cmd``) to include motor lag and clipping too.
        """
        tau = (self._wrench(self._F)[1:] if torque_model is None
               else _vec(torque_model, 3, "torque_model"))
        edd = self._eta_ddot_tuple(self._state_deriv()[10:13])
        f2 = self.f2()
        ij = self._invJ
        return np.array([edd[i] - f2[i] - tau[i] * ij[i] for i in range(3)])


# ---- the vehicle's sensing chain -------------------------------------------------------------

@dataclass(frozen=True)
class SensorModel:
    """How the vehicle's state estimate and gyro differ from the truth (both off by default).

    Attributes:
        estimate_tau_s: first-order lag of the position and velocity estimate behind the
            truth [s], applied every 1 kHz tick before the estimate is sampled (at the
            scenario's state rate): the onboard Kalman filter fuses 100 Hz external position
            with the IMU and so trails the truth, where a sample of the truth would not. The
            attitude (propagated with the gyro) is not lagged. 0 = none.
        gyro_lpf_hz: cut-off of the firmware's two-pole Butterworth low-pass on the gyro at
            1 kHz [Hz] (80 Hz on the Crazyflie), applied to the noisy gyro; 0 = none.
    """

    estimate_tau_s: float = 0.0
    gyro_lpf_hz: float = 0.0

    def __post_init__(self):
        for name in ("estimate_tau_s", "gyro_lpf_hz"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name}: must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.gyro_lpf_hz >= 500.0:
            raise ValueError(f"gyro_lpf_hz: must be below the 500 Hz Nyquist rate, got "
                             f"{self.gyro_lpf_hz}")

    @staticmethod
    def crazyflie() -> "SensorModel":
        """Lab sensing on a Crazyflie: the estimate 20 ms behind the truth (an assumption
        of the size of the Kalman filter's lag with 100 Hz external position), the firmware's
        80 Hz gyro filter."""
        return SensorModel(estimate_tau_s=0.02, gyro_lpf_hz=80.0)

    def estimate_gain(self, dt: float) -> float:
        """Per-tick gain c of est += c (truth - est), exact for a first-order lag [-]."""
        return 1.0 - math.exp(-dt / self.estimate_tau_s) if self.estimate_tau_s > 0.0 else 1.0

    def gyro_biquad(self, dt: float):
        """(b0, b1, b2, a1, a2) of the two-pole Butterworth low-pass at gyro_lpf_hz, sample
        time dt, by the bilinear transform with pre-warping (unit gain at DC)."""
        ohm = math.tan(math.pi * self.gyro_lpf_hz * dt)
        c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
        b0 = ohm * ohm / c
        return (b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c,
                (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c)


class Sensing:
    """The filters of a SensorModel, stepped once per 1 kHz tick (the same operations as
    sim/hgdo_sim.c): ``estimate(p, v)`` returns the lagged position and velocity,
    ``gyro(w)`` the low-passed rate (direct form II, delay elements starting at 0 as the
    firmware's filter does)."""

    def __init__(self, model: SensorModel, dt: float, p0, v0):
        self.model = model
        self._c = model.estimate_gain(dt)
        self._p = np.array(p0, dtype=float)
        self._v = np.array(v0, dtype=float)
        self._coef = model.gyro_biquad(dt) if model.gyro_lpf_hz > 0.0 else None
        self._d1 = np.zeros(3)
        self._d2 = np.zeros(3)

    def estimate(self, p, v):
        if self.model.estimate_tau_s > 0.0:
            c = self._c
            self._p = self._p + c * (np.asarray(p, dtype=float) - self._p)
            self._v = self._v + c * (np.asarray(v, dtype=float) - self._v)
            return self._p.copy(), self._v.copy()
        return np.asarray(p, dtype=float), np.asarray(v, dtype=float)

    def gyro(self, w):
        if self._coef is None:
            return np.asarray(w, dtype=float)
        b0, b1, b2, a1, a2 = self._coef
        d0 = np.asarray(w, dtype=float) - self._d1 * a1 - self._d2 * a2
        y = d0 * b0 + self._d1 * b1 + self._d2 * b2
        self._d2 = self._d1
        self._d1 = d0
        return y
