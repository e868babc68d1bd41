"""Closed-loop simulation: the C controller (float32, through cffi) flying the float64 plant.

Every flight runs the controller at the firmware's 1 kHz tick with its own rate gating
(position 100 Hz, attitude/mixer 500 Hz by default) against ``hgdo.plant.Plant`` stepped with
RK4 at the same 1 kHz, the motor commands held between ticks as the firmware holds them.

The ``hgdo-sim`` command is ``hgdo.cli.sim``; the embedded default run is ``default_run``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Sequence

import numpy as np

from ..controller.core import Controller, Measurement, Setpoint
from ..controller.params import Params
from .plant import Plant, PlantParams, Sensing

TWO_PI = 2.0 * math.pi


# ---- trajectories and disturbances (SPEC 9) ------------------------------------------------

def lemniscate(t: float, omega: float = TWO_PI / 40.0, height: float = 0.5) -> Setpoint:
    """x_d = [0.5 sin(w t), sin(w t) cos(w t), h] with analytic velocity and acceleration."""
    s, c = math.sin(omega * t), math.cos(omega * t)
    s2, c2 = math.sin(2.0 * omega * t), math.cos(2.0 * omega * t)
    return Setpoint(
        "position",
        position_m=(0.5 * s, 0.5 * s2, height),
        velocity_mps=(0.5 * omega * c, omega * c2, 0.0),
        acceleration_mps2=(-0.5 * omega * omega * s, -2.0 * omega * omega * s2, 0.0),
        yaw_rad=0.0,
    )


def hover(position=(0.0, 0.0, 0.5)) -> Callable[[float], Setpoint]:
    sp = Setpoint.hover(tuple(position))
    return lambda t: sp


def paper_sinusoid(t: float) -> float:
    """The paper's sinusoidal disturbance (read as m/s^2, SPEC 9)."""
    return 0.05 * (math.sin(8 * math.pi * t) + math.sin(2.5 * math.pi * (t - 3))
                   + 1.5 * math.sin(2 * math.pi * (t + 7)) + 2 * math.sin(0.4 * math.pi * (t - 9))
                   + math.sin(0.2 * math.pi * t) + 0.5 * math.sin(0.08 * math.pi * (t + 1))
                   + math.sin(0.07 * math.pi * (t + 1.5)) + 0.5 * math.sin(0.05 * math.pi * (t + 2))
                   + 4.0)


def sinusoidal_force(mass_kg: float) -> Callable[[float], Sequence[float]]:
    """External force [N] giving the paper's disturbance acceleration on x, y and z."""
    def force(t: float):
        f = mass_kg * paper_sinusoid(t)
        return (f, f, f)
    return force


def constant_force(force_n: Sequence[float]) -> Callable[[float], Sequence[float]]:
    force = tuple(float(v) for v in force_n)
    return lambda t: force


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white Gaussian measurement noise per signal [SI]."""

    position_m: float = 0.0
    velocity_mps: float = 0.0
    angle_rad: float = 0.0
    gyro_radps: float = 0.0

    @staticmethod
    def crazyflie() -> "SensorNoise":
        """Realistic Crazyflie levels (SPEC 9): ~1 mm, ~7 mm/s, ~0.004 rad(/s)."""
        return SensorNoise(position_m=1e-3, velocity_mps=7e-3, angle_rad=4e-3, gyro_radps=4e-3)


# ---- one flight ----------------------------------------------------------------------------

@dataclass
class Flight:
    """Time histories of one closed-loop flight (row k = after tick k, t = k dt)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    eta: np.ndarray
    omega: np.ndarray
    setpoint_position: np.ndarray
    setpoint_yaw: np.ndarray
    motor: np.ndarray
    thrust: np.ndarray
    torque: np.ndarray
    dhat1: np.ndarray
    dhat2: np.ndarray
    d1_true: np.ndarray
    d2_true: np.ndarray
    eta_cmd: np.ndarray
    status: np.ndarray
    measurements: np.ndarray = field(repr=False, default=None)
    setpoints: np.ndarray = field(repr=False, default=None)

    def position_error(self) -> np.ndarray:
        return self.setpoint_position - self.position

    def rms_position_error(self, start_s: float = 0.0) -> np.ndarray:
        """RMS of x_d - x per axis over t >= start_s [m]."""
        sel = self.t >= start_s
        return np.sqrt(np.mean(self.position_error()[sel] ** 2, axis=0))

    def rms_attitude(self, start_s: float = 0.0, against: str = "command") -> np.ndarray:
        """RMS of the attitude error per axis [rad], against the raw command or zero."""
        sel = self.t >= start_s
        ref = self.eta_cmd[sel] if against == "command" else 0.0
        err = ref - self.eta[sel]
        err[:, 2] = (err[:, 2] + math.pi) % TWO_PI - math.pi
        return np.sqrt(np.mean(err ** 2, axis=0))


class CoreDriver:
    """Feeds the C core directly (hgdo.Controller): SI units, the core's own step."""

    name = "core"

    def __init__(self, params: Params, controller: Optional[Controller] = None):
        self.ctrl = controller if controller is not None else Controller(params)
        self.meas = Measurement()
        self.output = self.ctrl.output_view()

    def step(self, position, velocity, eta, gyro, acceleration, sp: Setpoint, tick: int):
        """One tick; returns the normalised motor commands the vehicle gets."""
        m = self.meas
        m.position_m, m.velocity_mps, m.eta_rad, m.gyro_radps = position, velocity, eta, gyro
        self.ctrl.step(m, sp, tick, check=False, copy=False)
        return self.output["motor"]

    def core_inputs(self):
        """The measurement and setpoint structs the core saw on the last tick (bytes)."""
        from ..controller.core import ffi
        return bytes(ffi.buffer(self.ctrl._meas)), bytes(ffi.buffer(self.ctrl._sp))


class FirmwareDriver:
    """Feeds the firmware adapter (controllerOutOfTree) in firmware units, as stabilizer.c
    does, and sends the vehicle what the firmware's power distribution would."""

    name = "firmware"

    def __init__(self, preset: str = "crazyflie", param_writes: Optional[dict] = None):
        from ..crazyflie import firmware  # the adapter extension is only loaded when used
        self.fw = firmware.FirmwareController(preset)
        for key, value in (param_writes or {}).items():
            self.fw.set_param(key, value)
        self.fw.init()  # applies the writes, restarts the state (a controller switch)
        self._firmware = firmware
        self.output = None

    def step(self, position, velocity, eta, gyro, acceleration, sp: Setpoint, tick: int):
        fwm = self._firmware
        fwm.fill_state(self.fw.state, self.fw.sensors, position, velocity, eta, gyro,
                       acceleration)
        fwm.fill_setpoint(self.fw.setpoint, sp)
        self.fw.step(tick)
        self.output = self.fw.core_output()
        return self.fw.motor_commands()

    def core_inputs(self):
        return (self.fw.core_measurement().tobytes(), self.fw.core_setpoint().tobytes())


def fly(params: Optional[Params],
        plant_params: PlantParams,
        duration_s: float,
        setpoint_fn: Callable[[float], Setpoint],
        force_fn: Optional[Callable[[float], Sequence[float]]] = None,
        torque_fn: Optional[Callable[[float], Sequence[float]]] = None,
        wind_fn: Optional[Callable[[float], Sequence[float]]] = None,
        start_position=None,
        start_velocity=(0.0, 0.0, 0.0),
        start_eta=(0.0, 0.0, 0.0),
        start_on_setpoint: bool = True,  # else at rest at start_position or the origin
        record_inputs: bool = False,
        controller: Optional[Controller] = None,
        state_rate_hz: Optional[float] = None,
        noise: Optional[SensorNoise] = None,
        seed: int = 0,
        driver=None,
        sensing=None) -> Flight:
    """Fly the controller on the plant for ``duration_s`` at 1 kHz.

    The controller is the C core (``params``, or an existing ``controller``) unless a
    ``driver`` is given (``FirmwareDriver()`` flies the firmware adapter in firmware units).
    The plant starts at ``start_position`` (default: the first setpoint when
    ``start_on_setpoint``, with its velocity, else the origin), hovering on its rotors. With
    ``record_inputs`` the exact measurement/setpoint structs the core saw are kept (for
    lockstep comparisons against the reference model).

    ``state_rate_hz`` samples position, velocity and attitude at that rate and holds them
    (the Crazyflie's Kalman filter updates them at 100 Hz; the gyro is fresh every tick).
    ``noise`` adds white Gaussian noise per signal from a generator seeded with ``seed``.
    ``sensing`` (a :class:`hgdo.plant.SensorModel`) lags the position/velocity estimate and
    low-passes the gyro as the vehicle does.
    """
    if not duration_s > 0:
        raise ValueError(f"duration_s: must be > 0, got {duration_s}")
    if driver is None:
        driver = CoreDriver(params, controller)
        if driver.ctrl.params.tick_rate_hz != 1000:
            raise ValueError("fly() runs the firmware's 1 kHz loop: tick_rate_hz must be 1000")
    dt = 1e-3  # the firmware's 1 kHz stabilizer loop
    n = int(round(duration_s / dt))
    plant = Plant(plant_params, dt=dt)
    sp0 = setpoint_fn(0.0)
    if start_position is None:
        start_position = sp0.position_m if start_on_setpoint else (0.0, 0.0, 0.0)
        if start_on_setpoint:
            start_velocity = sp0.velocity_mps  # on the trajectory: position and velocity
    plant.reset(p=start_position, v=start_velocity, eta=start_eta)

    zero3 = (0.0, 0.0, 0.0)
    cols3 = ("position", "velocity", "eta", "omega", "setpoint_position", "torque", "dhat1",
             "dhat2", "d1_true", "d2_true", "eta_cmd")
    rec: Dict[str, np.ndarray] = {name: np.zeros((n, 3)) for name in cols3}
    rec["motor"] = np.zeros((n, 4))
    rec["thrust"] = np.zeros(n)
    rec["setpoint_yaw"] = np.zeros(n)
    rec["status"] = np.zeros(n, dtype=np.int32)
    from ..controller.core import MEASUREMENT_DTYPE, SETPOINT_DTYPE  # local: keeps the module light
    meas_log = np.zeros(n, dtype=MEASUREMENT_DTYPE) if record_inputs else None
    sp_log = np.zeros(n, dtype=SETPOINT_DTYPE) if record_inputs else None

    rng = np.random.default_rng(seed)
    hold_ticks = 1 if state_rate_hz is None else max(1, int(round(1.0 / (state_rate_hz * dt))))
    position = velocity = eta = None
    sens = None if sensing is None else Sensing(sensing, dt, plant.p, plant.v)
    for k in range(n):
        t = k * dt
        tick = k + 1  # the firmware's stabilizerStep starts at 1
        est = None if sens is None else sens.estimate(plant.p, plant.v)
        if k % hold_ticks == 0:
            position, velocity, eta = plant.p, plant.v, plant.eta
            if est is not None:
                position, velocity = est
            if noise is not None:
                position = position + rng.normal(0.0, noise.position_m, 3)
                velocity = velocity + rng.normal(0.0, noise.velocity_mps, 3)
                eta = eta + rng.normal(0.0, noise.angle_rad, 3)
        gyro = plant.omega
        if noise is not None:
            gyro = gyro + rng.normal(0.0, noise.gyro_radps, 3)
        if sens is not None:
            gyro = sens.gyro(gyro)
        sp = setpoint_fn(t)
        motor = driver.step(position, velocity, eta, gyro, plant.acceleration, sp, tick)
        out = driver.output
        if record_inputs:
            meas_bytes, sp_bytes = driver.core_inputs()
            meas_log[k] = np.frombuffer(meas_bytes, dtype=MEASUREMENT_DTYPE)[0]
            sp_log[k] = np.frombuffer(sp_bytes, dtype=SETPOINT_DTYPE)[0]
        force = force_fn(t) if force_fn else zero3
        torque = torque_fn(t) if torque_fn else zero3
        wind = wind_fn(t) if wind_fn else zero3
        plant.step(motor, force_ext_world=force, torque_ext_body=torque, wind_world=wind)
        # truth at the end of the interval, with the inputs held over it
        rec["d1_true"][k] = plant.d1_true()
        rec["d2_true"][k] = plant.d2_true()
        rec["position"][k] = plant.p
        rec["velocity"][k] = plant.v
        rec["eta"][k] = plant.eta
        rec["omega"][k] = plant.omega
        rec["setpoint_position"][k] = sp.position_m
        rec["setpoint_yaw"][k] = sp.yaw_rad
        rec["motor"][k] = motor
        rec["thrust"][k] = out["thrust_n"]
        rec["torque"][k] = out["torque_nm"]
        rec["dhat1"][k] = out["dhat1_mps2"]
        rec["dhat2"][k] = out["dhat2_radps2"]
        rec["eta_cmd"][k] = out["eta_cmd_rad"]
        rec["status"][k] = out["status"]
    t_axis = (np.arange(n) + 1) * dt
    return Flight(t=t_axis, measurements=meas_log, setpoints=sp_log, **rec)
