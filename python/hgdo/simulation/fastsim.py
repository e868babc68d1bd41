"""Closed loop in C: the firmware adapter (controllerOutOfTree) at 1 kHz on the plant, fast.

``hgdo.sim.fly(..., driver=sim.FirmwareDriver(...))`` runs the same closed loop tick by tick
in Python (~4 s per 40 s flight); :func:`fly` runs it inside C (``sim/hgdo_sim.c``, linked into
``hgdo._hgdo_fw_cffi`` next to the adapter), ~50x faster. Per tick, in the same order as
``sim.fly``: sample the measurement (held at ``state_rate_hz``, noise added), convert to
firmware units as :func:`hgdo.firmware.fill_state` / :func:`~hgdo.firmware.fill_setpoint` do,
call ``controllerOutOfTree``, apply the firmware's power distribution, step the plant (the
equations of :mod:`hgdo.plant`, rewritten in C in double precision, RK4 and the exact motor
lag), record. The C plant is checked against ``plant.py`` and the fast flight against
``sim.fly`` in ``tests/test_fastsim.py``.

Inputs are precomputed per tick in numpy: setpoints (:class:`Track`), external force [N],
torque [N m] and ambient wind [m/s] as arrays of shape (n, 3) (or callables of t), and the
measurement noise, drawn exactly as ``sim.fly`` draws it for the same ``seed``. Two inputs
depend on the vehicle's position and are evaluated in C: a :class:`Fan` (a local wind region)
and :class:`GroundEffect` (a thrust multiplier per rotor from its height).

The adapter keeps its state in file-level statics (one instance per process): flights in one
process run one after the other; use processes to run them in parallel.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence, Union

import numpy as np

from ..crazyflie import firmware
from ..controller.core import Setpoint
from .plant import PlantParams, SensorModel, _wrench_coeffs, quat_from_eta
from .closed_loop import Flight, SensorNoise

ffi, lib = firmware.ffi, firmware.lib

DT = 1e-3                       # the firmware's 1 kHz stabilizer loop [s]
Vec3 = Sequence[float]
Signal = Union[None, np.ndarray, Callable[[float], Sequence[float]]]


# ---- position-dependent environment (evaluated in C) ---------------------------------------

@dataclass(frozen=True)
class GroundEffect:
    """Per-rotor ground effect, Cheeseman & Bennett (1955):
    ``T_IGE / T_OGE = 1 / (1 - (R / (4 z))^2)``, z the rotor's height above the ground plane
    (from the vehicle's height and attitude), clamped at ``z >= height_min_m`` (the model's
    singularity at z = R/4). R = 22.5 mm, the Crazyflie 2.1 propeller radius (45 mm props).
    The controller's disturbance d1 = p'' + g - b T/m is taken with the rotors' nominal
    thrust, so the extra thrust shows up in ``d1_true``."""

    rotor_radius_m: float = 0.0225
    height_min_m: float = 0.0225 / 2.0
    ground_z_m: float = 0.0

    def ratio(self, height_m) -> np.ndarray:
        """T_IGE/T_OGE at rotor height(s) above the ground [-]."""
        z = np.maximum(np.asarray(height_m, dtype=float) - self.ground_z_m, self.height_min_m)
        return 1.0 / (1.0 - (self.rotor_radius_m / (4.0 * z)) ** 2)


@dataclass(frozen=True)
class Fan:
    """A fan as a local wind region: on a jet along ``direction`` from ``origin_m``,
    ``wind = profile(p) * (speed_mps * direction + gust[k])`` with
    ``profile = exp(-r^2 / (2 radius_m^2)) / (1 + a / length_m)`` for a >= 0 (a the distance
    along the axis, r from the axis) and 0 behind the fan. The wind acts through the plant's
    drag (and its centre-of-pressure torque, if any)."""

    origin_m: Vec3 = (0.5, -0.5, 0.5)
    direction: Vec3 = (0.0, 1.0, 0.0)
    speed_mps: float = 4.0 / 3.6          # the paper's 4 km/h fan
    radius_m: float = 0.2
    length_m: float = 1.0

    def unit_direction(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=float).reshape(3)
        n = np.linalg.norm(d)
        if not n > 0:
            raise ValueError("fan.direction: must be a non-zero vector")
        return d / n

    def profile(self, position) -> np.ndarray:
        """Wind scale in [0, 1] at position(s) (..., 3) [m]; the same formula as the C."""
        r = np.asarray(position, dtype=float) - np.asarray(self.origin_m, dtype=float)
        u = self.unit_direction()
        a = r @ u
        r2 = np.maximum(np.sum(r * r, axis=-1) - a * a, 0.0)
        prof = np.exp(-0.5 * r2 / self.radius_m ** 2) / (1.0 + np.maximum(a, 0.0) / self.length_m)
        return np.where(a >= 0.0, prof, 0.0)


# ---- setpoints as arrays ------------------------------------------------------------------

@dataclass
class Track:
    """Setpoints per tick: ``mode`` 1 = position (as the high-level commander sends it:
    x/y/z/yaw modeAbs with velocity and acceleration feed-forward), 0 = the null setpoint."""

    position: np.ndarray                   # (n, 3) [m]
    velocity: np.ndarray                   # (n, 3) [m/s]
    acceleration: np.ndarray               # (n, 3) [m/s^2]
    yaw: np.ndarray                        # (n,) [rad]
    mode: Optional[np.ndarray] = None      # (n,) int32, default all 1

    def __post_init__(self):
        n = len(self.position)
        for name in ("position", "velocity", "acceleration"):
            arr = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if arr.shape != (n, 3):
                raise ValueError(f"track.{name}: expected shape ({n}, 3), got {arr.shape}")
            setattr(self, name, arr)
        self.yaw = np.ascontiguousarray(np.broadcast_to(self.yaw, (n,)), dtype=np.float64)
        mode = np.ones(n) if self.mode is None else self.mode
        self.mode = np.ascontiguousarray(np.broadcast_to(mode, (n,)), dtype=np.int32)

    def __len__(self) -> int:
        return len(self.position)

    @staticmethod
    def from_function(setpoint_fn: Callable[[float], Setpoint], n: int,
                      dt: float = DT) -> "Track":
        """Sample a ``t -> Setpoint`` function at t = k dt (as ``sim.fly`` does)."""
        pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        yaw, mode = np.zeros(n), np.ones(n, dtype=np.int32)
        for k in range(n):
            sp = setpoint_fn(k * dt)
            if sp.mode == "off":
                mode[k] = 0
                continue
            if sp.mode != "position":
                raise ValueError(f"fastsim flies position setpoints (or off), got {sp.mode!r}")
            pos[k], vel[k], acc[k], yaw[k] = (sp.position_m, sp.velocity_mps,
                                              sp.acceleration_mps2, sp.yaw_rad)
        return Track(pos, vel, acc, yaw, mode)


def _signal(value: Signal, n: int, name: str) -> Optional[np.ndarray]:
    """(n, 3) float64 array from None, an array or a function of t."""
    if value is None:
        return None
    if callable(value):
        arr = np.array([value(k * DT) for k in range(n)], dtype=np.float64)
    else:
        arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n, 3):
        raise ValueError(f"{name}: expected shape ({n}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite")
    return np.ascontiguousarray(arr)


def noise_arrays(n: int, hold_ticks: int, noise: Optional[SensorNoise], seed: int):
    """Per-tick noise (pos, vel, eta, gyro), each (n, 3), drawn in the order ``sim.fly``
    draws it from ``numpy.random.default_rng(seed)`` (position, velocity, angles on sample
    ticks, then the gyro every tick), so the same seed gives the same numbers. Rows of pos,
    vel, eta off the sample ticks are zero (unused)."""
    if noise is None:
        return None, None, None, None
    sample = (np.arange(n) % hold_ticks) == 0
    per_tick = np.where(sample, 12, 3)
    start = np.concatenate(([0], np.cumsum(per_tick)[:-1]))
    z = np.random.default_rng(seed).standard_normal(int(per_tick.sum()))
    out = []
    idx3 = np.arange(3)
    for offset, sigma in ((0, noise.position_m), (3, noise.velocity_mps),
                          (6, noise.angle_rad)):
        arr = np.zeros((n, 3))
        arr[sample] = sigma * z[start[sample, None] + offset + idx3]
        out.append(arr)
    gyro_start = start + np.where(sample, 9, 0)
    out.append(noise.gyro_radps * z[gyro_start[:, None] + idx3])
    return tuple(np.ascontiguousarray(a) for a in out)


# ---- configuration ------------------------------------------------------------------------

def plant_config(plant_params: PlantParams, ground_effect: Optional[GroundEffect] = None,
                 fan: Optional[Fan] = None, cp_height_m: float = 0.0,
                 state_hold_ticks: int = 1, substeps: int = 1,
                 sensing: Optional[SensorModel] = None):
    """A new ``hgdo_sim_config_t`` for the plant (the same fields as plant.Plant uses)."""
    pp = plant_params
    cfg = ffi.new("hgdo_sim_config_t *")
    lib.hgdo_sim_config_default(cfg)
    cfg.dt = DT
    cfg.substeps = int(substeps)
    cfg.mass = pp.mass
    cfg.inertia[0:3] = list(pp.inertia)
    cfg.gravity = pp.gravity
    cx, cy, cz = _wrench_coeffs(pp)
    cfg.lever_x[0:4] = list(cx)
    cfg.lever_y[0:4] = list(cy)
    cfg.lever_z[0:4] = list(cz)
    # rotor positions: the torque levers are tau_x = y_i F_i, tau_y = -x_i F_i
    cfg.rotor_x[0:4] = [-c for c in cy]
    cfg.rotor_y[0:4] = list(cx)
    cfg.thrust_max_per_motor = pp.thrust_max_per_motor
    cfg.motor_tau = pp.motor_tau
    cfg.k_xy = pp.k_xy
    cfg.k_z = pp.k_z
    cfg.cp_height = float(cp_height_m)
    cfg.thrust_min_per_motor = pp.thrust_min_per_motor
    cfg.battery_sag_per_s = pp.battery_sag_per_s
    cfg.battery_sag_load = pp.battery_sag_load
    cfg.motor_scale[0:4] = list(pp.motor_scale)
    if sensing is not None:
        cfg.estimate_tau = sensing.estimate_tau_s
        cfg.gyro_lpf_hz = sensing.gyro_lpf_hz
    if ground_effect is not None:
        cfg.ground_effect = 1
        cfg.rotor_radius = ground_effect.rotor_radius_m
        cfg.ge_height_min = ground_effect.height_min_m
        cfg.ground_z = ground_effect.ground_z_m
    if fan is not None:
        cfg.fan = 1
        cfg.fan_origin[0:3] = [float(v) for v in fan.origin_m]
        cfg.fan_dir[0:3] = fan.unit_direction().tolist()
        cfg.fan_speed = fan.speed_mps
        cfg.fan_radius = fan.radius_m
        cfg.fan_length = fan.length_m
    cfg.state_hold_ticks = int(state_hold_ticks)
    cfg.first_tick = 1
    return cfg


def _ptr(arr, ctype="double *"):
    return ffi.NULL if arr is None else ffi.cast(ctype, ffi.from_buffer(arr))


def initial_state(plant_params: PlantParams, p, v=(0.0, 0.0, 0.0), eta=(0.0, 0.0, 0.0),
                  omega=(0.0, 0.0, 0.0), rotor_forces=None):
    """A new ``hgdo_sim_state_t`` (plant.Plant.reset: hovering rotors unless given)."""
    st = ffi.new("hgdo_sim_state_t *")
    st.p[0:3] = [float(x) for x in p]
    st.v[0:3] = [float(x) for x in v]
    st.q[0:4] = [float(x) for x in quat_from_eta(eta)]
    st.w[0:3] = [float(x) for x in omega]
    f = plant_params.hover_force_per_motor
    st.F[0:4] = [f] * 4 if rotor_forces is None else [float(x) for x in rotor_forces]
    return st


def run_plant(plant_params: PlantParams, motor, force=None, torque=None, wind=None,
              p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), eta=(0.0, 0.0, 0.0),
              omega=(0.0, 0.0, 0.0), rotor_forces=None, ground_effect=None, fan=None,
              cp_height_m=0.0, substeps=1):
    """The C plant alone, open loop: motor commands (n, 4) in, states (n, 17: p, v, q, omega,
    F), d1_true, d2_true (n, 3) out. For checking the C against plant.py."""
    motor = np.ascontiguousarray(motor, dtype=np.float64)
    n = motor.shape[0]
    cfg = plant_config(plant_params, ground_effect, fan, cp_height_m, substeps=substeps)
    st = initial_state(plant_params, p, v, eta, omega, rotor_forces)
    arrays = {name: _signal(val, n, name) for name, val in
              (("force", force), ("torque", torque), ("wind", wind))}
    inputs = ffi.new("hgdo_sim_inputs_t *")
    for name, arr in arrays.items():
        setattr(inputs, name, _ptr(arr))
    states = np.zeros((n, 17))
    d1 = np.zeros((n, 3))
    d2 = np.zeros((n, 3))
    done = lib.hgdo_sim_plant_run(cfg, st, _ptr(motor), inputs, _ptr(states), _ptr(d1),
                                  _ptr(d2), n)
    if done != n:
        raise RuntimeError(f"hgdo_sim_plant_run returned {done}")
    return states, d1, d2


# ---- one flight ---------------------------------------------------------------------------

@dataclass
class FastFlight(Flight):
    """A :class:`hgdo.sim.Flight` plus what the C loop also knows."""

    wind: np.ndarray = field(repr=False, default=None)       # wind the plant saw (n, 3)
    ge_ratio: np.ndarray = field(repr=False, default=None)   # mean T_IGE/T_OGE (n,)
    ticks_flown: int = 0
    diverged: bool = False       # the plant left 1 km or became non-finite (rows after: NaN)
    wall_s: float = 0.0          # wall time of the C loop [s]


def configure_adapter(preset: str = "paper", param_writes: Optional[dict] = None):
    """Load a preset into the firmware adapter, write its params, run the init (what a
    controller switch does). Returns the FirmwareController."""
    fw = firmware.FirmwareController(preset)
    for key, value in (param_writes or {}).items():
        fw.set_param(key, value)
    fw.init()
    if fw.get_log("hgdo.nRejPar") != 0:
        raise ValueError(f"the adapter rejected the parameter writes {param_writes}")
    return fw


def fly(plant_params: PlantParams,
        duration_s: float,
        setpoints: Union[Track, Callable[[float], Setpoint]],
        *,
        preset: str = "paper",
        param_writes: Optional[dict] = None,
        force: Signal = None,
        torque: Signal = None,
        wind: Signal = None,
        fan: Optional[Fan] = None,
        fan_gust: Signal = None,
        ground_effect: Optional[GroundEffect] = None,
        cp_height_m: float = 0.0,
        start_position=None,
        start_velocity=(0.0, 0.0, 0.0),
        start_eta=(0.0, 0.0, 0.0),
        start_on_setpoint: bool = True,
        state_rate_hz: Optional[float] = None,
        noise: Optional[SensorNoise] = None,
        sensing: Optional[SensorModel] = None,
        seed: int = 0) -> FastFlight:
    """Fly the firmware adapter on the plant for ``duration_s`` at 1 kHz, inside C.

    Arguments mirror :func:`hgdo.sim.fly` with ``driver=FirmwareDriver(preset, param_writes)``
    (``force``/``torque``/``wind`` are arrays (n, 3) or functions of t; ``setpoints`` a
    :class:`Track` or a function of t), plus the position-dependent ``fan`` (with an optional
    per-tick ``fan_gust``), ``ground_effect`` and the drag's centre of pressure
    ``cp_height_m`` [m above the centre of mass], and ``sensing`` (a
    :class:`hgdo.plant.SensorModel`: lagged estimate, gyro low-pass).
    """
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
            and duration_s > 0):
        raise ValueError(f"duration_s: must be a finite number > 0, got {duration_s!r}")
    n = int(round(duration_s / DT))
    track = setpoints if isinstance(setpoints, Track) else Track.from_function(setpoints, n)
    if len(track) < n:
        raise ValueError(f"setpoints: {len(track)} ticks for a {n}-tick flight")
    hold = 1 if state_rate_hz is None else max(1, int(round(1.0 / (state_rate_hz * DT))))
    if start_position is None:
        start_position = track.position[0] if start_on_setpoint else (0.0, 0.0, 0.0)
        if start_on_setpoint:
            start_velocity = track.velocity[0]
    st = initial_state(plant_params, start_position, start_velocity, start_eta)
    cfg = plant_config(plant_params, ground_effect, fan, cp_height_m, hold, sensing=sensing)

    arrays = {"force": _signal(force, n, "force"), "torque": _signal(torque, n, "torque"),
              "wind": _signal(wind, n, "wind"), "fan_gust": _signal(fan_gust, n, "fan_gust")}
    arrays["noise_pos"], arrays["noise_vel"], arrays["noise_eta"], arrays["noise_gyro"] = \
        noise_arrays(n, hold, noise, seed)
    sp = {"sp_pos": track.position[:n], "sp_vel": track.velocity[:n],
          "sp_acc": track.acceleration[:n], "sp_yaw": track.yaw[:n]}
    sp = {k: np.ascontiguousarray(v) for k, v in sp.items()}
    sp_mode = np.ascontiguousarray(track.mode[:n])
    inputs = ffi.new("hgdo_sim_inputs_t *")
    for name, arr in list(arrays.items()) + list(sp.items()):
        setattr(inputs, name, _ptr(arr))
    inputs.sp_mode = _ptr(sp_mode, "int32_t *")

    rec3 = ("position", "velocity", "eta", "omega", "torque", "dhat1", "dhat2", "d1_true",
            "d2_true", "eta_cmd", "wind_total")
    out = {name: np.full((n, 3), np.nan) for name in rec3}
    out["motor"] = np.full((n, 4), np.nan)
    out["thrust"] = np.full(n, np.nan)
    out["ge_ratio"] = np.full(n, np.nan)
    out["status"] = np.zeros(n, dtype=np.int32)
    rec = ffi.new("hgdo_sim_record_t *")
    for name, arr in out.items():
        setattr(rec, name, _ptr(arr, "int32_t *" if name == "status" else "double *"))

    configure_adapter(preset, param_writes)
    t0 = time.perf_counter()
    done = lib.hgdo_sim_fly(cfg, st, inputs, rec, n)
    wall = time.perf_counter() - t0
    if done < 0:
        raise ValueError("hgdo_sim_fly rejected its configuration")
    wind_rec = out.pop("wind_total")
    return FastFlight(t=(np.arange(n) + 1) * DT, setpoint_position=sp["sp_pos"].copy(),
                      setpoint_yaw=sp["sp_yaw"].copy(), wind=wind_rec,
                      ticks_flown=int(done), diverged=bool(done < n), wall_s=wall, **out)


__all__ = ["fly", "run_plant", "Track", "Fan", "GroundEffect", "FastFlight", "noise_arrays",
           "configure_adapter", "plant_config"]
