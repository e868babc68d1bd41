"""Closed-loop simulation: the C controller (float32, through cffi) flying the float64 plant.

Every flight runs the controller at the firmware's 1 kHz tick with its own rate gating
(position 100 Hz, attitude/mixer 500 Hz by default) against ``hgdo.plant.Plant`` stepped with
RK4 at the same 1 kHz, the motor commands held between ticks as the firmware holds them.

``hgdo-sim`` (``main``) runs the embedded default: the paper's lemniscate with its sinusoidal
disturbance, HGDO (eps = 0.01) against SMC only, prints an RMS table and writes a figure; its
flights go through the firmware adapter in C (``hgdo.fastsim``), bit for bit the closed loop
``fly(..., driver=FirmwareDriver("paper"))`` runs here in Python. ``hgdo-sim paper`` is the
full reproduction (``hgdo.paper``), ``hgdo-sim --help`` lists the rest.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Sequence

import numpy as np

from .controller.core import Controller, Measurement, Setpoint
from .controller.params import ParamError, Params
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
        from .controller.core import ffi
        return bytes(ffi.buffer(self.ctrl._meas)), bytes(ffi.buffer(self.ctrl._sp))


class FirmwareDriver:
    """Feeds the firmware adapter (controllerOutOfTree) in firmware units, as stabilizer.c
    does, and sends the vehicle what the firmware's power distribution would."""

    name = "firmware"

    def __init__(self, preset: str = "crazyflie", param_writes: Optional[dict] = None):
        from . import firmware  # the adapter extension is only loaded when used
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
    from .controller.core import MEASUREMENT_DTYPE, SETPOINT_DTYPE  # local: keeps the module light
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


# ---- the embedded default run (hgdo-sim) ---------------------------------------------------

DEFAULT_DURATION_S = 40.0


def default_cases(eps: float = 0.01) -> Dict[str, Params]:
    base = Params.preset("paper")
    return {f"HGDO eps={eps:g}": base.replace(eps1=eps, eps2=eps),
            "SMC only": base.replace(observer="off")}


def run_default(duration_s: float = DEFAULT_DURATION_S, eps: float = 0.01,
                out_dir: pathlib.Path = pathlib.Path("results"), plot: bool = True,
                stream=None) -> Dict[str, Flight]:
    """The embedded default: the paper's lemniscate with its sinusoidal disturbance on the
    paper's vehicle, HGDO (eps for both loops) and SMC only, flown through the firmware
    adapter (controllerOutOfTree at 1 kHz, ``hgdo.fastsim``) with the paper preset."""
    stream = sys.stdout if stream is None else stream
    from . import scenarios  # the firmware-adapter extension loads here

    scn = scenarios.scenario("sinusoid")
    cases = {f"HGDO eps={eps:g}": scenarios.controller("hgdo", eps),
             "SMC only": scenarios.controller("smc")}
    flights = {}
    for name, ctrl in cases.items():
        t0 = time.perf_counter()
        flights[name] = scenarios.fly(scn, ctrl, duration_s)
        wall = time.perf_counter() - t0
        print(f"  flew {name:<16s} {duration_s:g} s at 1 kHz through controllerOutOfTree in "
              f"{wall:.2f} s wall", file=stream)
    print(file=stream)
    print(rms_table(flights), file=stream)
    if plot:
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / "default_lemniscate.png"
        plot_flights(flights, path)
        print(f"\nfigure: {path}", file=stream)
    return flights


def rms_table(flights: Dict[str, Flight]) -> str:
    """RMS position error [mm] and attitude error against the command [deg] per flight."""
    head = (f"{'controller':<18s} {'x [mm]':>8s} {'y [mm]':>8s} {'z [mm]':>8s} "
            f"{'phi [deg]':>10s} {'theta [deg]':>12s} {'psi [deg]':>10s}")
    lines = ["RMS tracking error (lemniscate, paper's sinusoidal disturbance, "
             "vs command for angles)", head, "-" * len(head)]
    for name, f in flights.items():
        pos = f.rms_position_error() * 1e3
        att = np.degrees(f.rms_attitude(against="command"))
        lines.append(f"{name:<18s} {pos[0]:8.2f} {pos[1]:8.2f} {pos[2]:8.2f} "
                     f"{att[0]:10.3f} {att[1]:12.3f} {att[2]:10.3f}")
    return "\n".join(lines)


def plot_flights(flights: Dict[str, Flight], path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    first = next(iter(flights.values()))
    colour = {name: f"C{i % 10}" for i, name in enumerate(flights)}
    ax = axes[0, 0]
    ax.plot(first.setpoint_position[:, 0], first.setpoint_position[:, 1], "k--", lw=1,
            label="desired")
    for name, f in flights.items():
        ax.plot(f.position[:, 0], f.position[:, 1], lw=1, color=colour[name], label=name)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="trajectory, top view")
    ax.axis("equal")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for name, f in flights.items():
        ax.plot(f.t, np.linalg.norm(f.position_error(), axis=1) * 1e3, lw=1,
                color=colour[name])
    ax.set(xlabel="t [s]", ylabel="|x_d - x| [mm]", title="position error (colours as left)")
    ax = axes[1, 0]
    # the axis the disturbance acts on most (a fan along y shows y), by the true disturbance
    # where the simulation knows it, else by the estimates (a flight log has no truth)
    has_truth = bool(np.any(np.isfinite(first.d1_true)))
    observed = [f.dhat1 for name, f in flights.items() if "SMC" not in name]
    basis = first.d1_true if has_truth else (observed[0] if observed else first.dhat1)
    axis = int(np.nanargmax(np.sqrt(np.nanmean(np.nan_to_num(basis) ** 2, axis=0))))
    label = "xyz"[axis]
    for name, f in flights.items():
        if "SMC" not in name:
            ax.plot(f.t, f.dhat1[:, axis], lw=0.8, alpha=0.8, color=colour[name],
                    label=f"estimate, {name}")
    if has_truth:                                   # on top of the (noisy) estimates
        ax.plot(first.t, first.d1_true[:, axis], "k", lw=1.5, label=f"true d1_{label}",
                zorder=5)
    ax.set(xlabel="t [s]", ylabel="[m/s^2]",
           title=f"translational disturbance, {label} (its largest axis)")
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for name, f in flights.items():
        ax.plot(f.t, np.degrees(f.eta[:, 0]), lw=0.8, color=colour[name])
        ax.plot(f.t, np.degrees(f.eta[:, 1]), lw=0.8, ls="--", color=colour[name])
    ax.set(xlabel="t [s]", ylabel="[deg]",
           title="attitude: phi solid, theta dashed (colours as above)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


COMMANDS = ("paper", "list", "bench")


MAX_DURATION_S = 600.0  # records are ~0.4 kB per tick: 10 min is 240 MB per flight


def _positive_float(upper: Optional[float] = None):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
        if upper is not None and value > upper:
            raise argparse.ArgumentTypeError(f"must be at most {upper:g}, got {text}")
        return value
    return parse


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hgdo-sim",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fly the hgdo controller in simulation: every flight goes through the "
                    "firmware adapter (controllerOutOfTree at 1 kHz) on the rigid-body plant.",
        epilog="""commands:
  (none)      the paper's lemniscate with its sinusoidal disturbance, HGDO vs SMC only:
              RMS table, figure results/default_lemniscate.png
  paper       the full reproduction: every scenario and controller, tables beside the
              paper's Tables 2-4, CSV/JSON, figures (results/paper/)
  list        the scenarios and controllers
  bench       wall time of one 40 s flight at 1 kHz
  montecarlo  N flights over plant mismatch and weather (hgdo-sim montecarlo --help)

single runs:  hgdo-sim --scenario dryden --controller hgdo --eps 0.04 --seed 3 --plot
              (--controller may repeat; without it, the scenario's own lineup)""")
    ap.add_argument("command", nargs="?", choices=COMMANDS, metavar="command",
                    help="paper | list | bench (default: the embedded default run)")
    ap.add_argument("--scenario", help="fly one scenario (see `hgdo-sim list`)")
    ap.add_argument("--controller", action="append", metavar="KIND",
                    help="hgdo | smc | ude | ude_paper | eso (repeatable)")
    ap.add_argument("--eps", type=_positive_float(), default=None,
                    help="observer time constant for both loops [s] (default 0.01; ESO 0.08)")
    ap.add_argument("--seed", type=_nonnegative_int, default=None,
                    help="seed of the noise and turbulence (default: the scenario's)")
    ap.add_argument("--duration", type=_positive_float(MAX_DURATION_S), default=None,
                    help="flight length [s], at most 600 (default: 40, or the scenario's)")
    ap.add_argument("--plot", action="store_true", help="single runs: write a figure")
    ap.add_argument("--no-plot", action="store_true", help="no figures")
    ap.add_argument("--out", type=pathlib.Path, default=None,
                    help="output folder (default ./results, ./results/paper for paper)")
    ap.add_argument("--jobs", type=_nonnegative_int, default=None,
                    help="paper: worker processes (default: the CPUs available)")
    ap.add_argument("--repeat", type=_nonnegative_int, default=5,
                    help="bench: flights to time (default 5)")
    return ap


def _list(stream=None) -> None:
    stream = sys.stdout if stream is None else stream
    from . import scenarios
    print("scenarios (--scenario):", file=stream)
    for s in scenarios.SCENARIO_LIST + scenarios.ENVELOPE_LIST:
        table = f" [paper Table {s.paper_table}]" if s.paper_table else ""
        print(f"  {s.name:<24s} {s.title}{table}", file=stream)
    print("\ncontrollers (--controller, with --eps for the observers):", file=stream)
    for kind, (observer, eps) in scenarios.CONTROLLER_KINDS.items():
        spec = scenarios.controller(kind)
        print(f"  {kind:<10s} {spec.label} (hgdo.observer = {observer}"
              + (f", default eps {eps:g} s)" if eps else ")"), file=stream)


def _single(args, ap, stream=None) -> None:
    stream = sys.stdout if stream is None else stream
    from . import paper, scenarios
    try:
        scn = scenarios.scenario(args.scenario or "sinusoid")
    except ValueError as exc:
        ap.error(str(exc))
    if args.controller:
        try:
            if args.eps is not None and all(k == "smc" for k in args.controller):
                raise ValueError("--eps: SMC only has no observer, so no eps")
            ctrls = [scenarios.controller(k, None if k == "smc" else args.eps)
                     for k in args.controller]
        except ValueError as exc:
            ap.error(str(exc))
        names = [c.name for c in ctrls]
        if len(set(names)) != len(names):
            ap.error(f"--controller: {', '.join(names)} names one controller twice")
        scn = dataclasses.replace(scn, controllers=tuple(ctrls))
    elif args.eps is not None:
        ap.error("--eps needs --controller (the scenario's lineup has its own eps values)")
    duration = scn.duration_s if args.duration is None else args.duration
    seed = scn.seed if args.seed is None else args.seed
    n = int(round(duration * 1000))
    env = scenarios.inputs(scn, n, seed)
    if scn.mismatch is not None:
        print(f"  plant of seed {seed}: " + scenarios.format_plant(scenarios.describe_plant(
            scn.plant_params(seed), scn.nominal_plant())), file=stream)
    flights, summaries = {}, {}
    for ctrl in scn.controllers:
        f = scenarios.fly(scn, ctrl, duration, seed, env=env)
        flights[ctrl.label] = f
        summaries[(scn.name, ctrl.name)] = paper.summarise(scn, ctrl, f, seed, duration)
        print(f"  flew {ctrl.label:<40s} {duration:g} s in {f.wall_s:.3f} s (C loop)"
              + ("  CRASHED" if f.diverged else ""), file=stream)
    run_ = paper.PaperRun([scn], summaries, 0.0, 1, duration)
    print(file=stream)
    print(paper.format_table(run_, scn), file=stream)
    if args.plot and not args.no_plot:
        out = args.out or pathlib.Path("results")
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{scn.name}.png"
        plot_flights({k: v for k, v in flights.items() if not v.diverged} or flights, path)
        print(f"\nfigure: {path}", file=stream)


def _bench(repeat: int, stream=None) -> None:
    stream = sys.stdout if stream is None else stream
    from . import scenarios
    scn = scenarios.scenario("sinusoid")
    ctrl = scenarios.controller("hgdo")
    scenarios.fly(scn, ctrl, 1.0)  # load the extension, warm the caches
    walls, loops = [], []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        f = scenarios.fly(scn, ctrl, 40.0)
        walls.append(time.perf_counter() - t0)
        loops.append(f.wall_s)
    print(f"40 s flight at 1 kHz (40000 ticks of controllerOutOfTree + RK4 plant), "
          f"{len(walls)} runs: wall min {min(walls):.3f} s, median {np.median(walls):.3f} s "
          f"(inputs, setup and records included); C loop alone median "
          f"{np.median(loops):.3f} s = {1e9 * np.median(loops) / 40000:.0f} ns per tick",
          file=stream)


def check_out_folder(ap, out: Optional[pathlib.Path]) -> None:
    """--out must be a folder we can create or write: checked before anything runs (a real
    write: os.access says yes to root anywhere). Also hgdo-fly's check."""
    if out is None:
        return
    import tempfile
    probe = out
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        ap.error(f"--out {out}: {probe} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        ap.error(f"--out {out}: cannot write in {probe} ({exc.strerror or exc})")


def _command_list(args, ap) -> int:
    _list()
    return 0


def _command_bench(args, ap) -> int:
    _bench(args.repeat)
    return 0


def _command_paper(args, ap) -> int:
    if args.scenario or args.controller or args.eps is not None:
        ap.error("paper flies every scenario with its own controllers: --scenario, "
                 "--controller and --eps are for single runs (hgdo-sim --scenario ...)")
    if args.jobs == 0:
        ap.error("--jobs must be >= 1")
    from . import paper
    paper.reproduce(args.out or pathlib.Path("results/paper"), args.jobs, args.duration,
                    args.seed, plot=not args.no_plot)
    return 0


def _command_default(args, ap) -> int:
    try:
        if args.scenario or args.controller:
            _single(args, ap)
        else:
            if args.seed is not None:
                ap.error("--seed: the default run has no random input; use --scenario")
            run_default(DEFAULT_DURATION_S if args.duration is None else args.duration,
                        0.01 if args.eps is None else args.eps,
                        args.out or pathlib.Path("results"), plot=not args.no_plot)
    except ParamError as exc:
        ap.error(f"invalid parameter {exc}")
    return 0


# command name -> handler(args, parser) -> exit code; a new command adds its name to
# COMMANDS and its handler here
COMMAND_HANDLERS = {"list": _command_list, "bench": _command_bench, "paper": _command_paper,
                    None: _command_default}


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["montecarlo"]:        # its own options: hgdo-sim montecarlo --help
        from . import montecarlo
        return montecarlo.main(argv[1:])
    ap = _parser()
    args = ap.parse_args(argv)
    if args.plot and args.no_plot:
        ap.error("--plot and --no-plot contradict each other")
    check_out_folder(ap, args.out)
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C must work even when started from a shell that ignores SIGINT for
        # background jobs (Python then keeps it ignored)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return COMMAND_HANDLERS[args.command](args, ap)
    except KeyboardInterrupt:
        print("\nhgdo-sim: interrupted (Ctrl-C); nothing more written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
