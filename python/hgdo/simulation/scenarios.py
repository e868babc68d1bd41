"""The paper's experiments as small declarative scenarios (SPEC 9), flown through the firmware
adapter (controllerOutOfTree at 1 kHz) on the C plant of :mod:`hgdo.fastsim`.

A scenario says what is flown (trajectory, start), in which world (disturbances, ground
effect, plant), with which measurement (state rate, noise, seed) and against which
controllers. Copy one and change it::

    from dataclasses import replace
    from hgdo import scenarios as sc
    windy = replace(sc.SCENARIOS["hover_fan"], name="hover_fan_fast",
                    disturbances=(sc.FanRegion(sc.Fan(speed_mps=3.0)),), seed=7)
    flight = sc.fly(windy, sc.controller("hgdo", eps=0.04))
    flight.rms_position_error()

Controllers are the core's observers selected by the adapter's parameters (``hgdo.observer``,
``hgdo.eps1``, ``hgdo.eps2``), exactly what a user would write on the vehicle.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple, Union

import numpy as np

from . import fastsim
from .dryden import Dryden
from .fastsim import DT, Fan, FastFlight, GroundEffect, Track
from ..controller.params import OBSERVERS
from .plant import PlantParams, SensorModel
from .closed_loop import SensorNoise

TWO_PI = 2.0 * math.pi

# Foerster (2015) linear drag of a Crazyflie, N/(m/s) (SPEC 2)
FOERSTER_DRAG = {"k_xy": 5.7e-3, "k_z": 6.4e-3}


# ---- trajectories ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Lemniscate:
    """x_d = [a sin(w t), a sin(2 w t), h] (= [0.5 sin, sin cos, h] for a = 0.5), w = 2 pi/T,
    yaw 0, analytic velocity and acceleration: the paper's trajectory (``sim.lemniscate``)."""

    height_m: float = 0.5
    period_s: float = 40.0
    amplitude_m: float = 0.5

    def track(self, n: int, dt: float = DT) -> Track:
        t = np.arange(n) * dt
        w = TWO_PI / self.period_s
        a = self.amplitude_m
        s, c = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2.0 * w * t), np.cos(2.0 * w * t)
        zero = np.zeros(n)
        pos = np.stack([a * s, a * s2, np.full(n, self.height_m)], axis=1)
        vel = np.stack([a * w * c, 2.0 * a * w * c2, zero], axis=1)
        acc = np.stack([-a * w * w * s, -4.0 * a * w * w * s2, zero], axis=1)
        return Track(pos, vel, acc, zero)


@dataclass(frozen=True)
class HoverAt:
    """Fly from ``start_m`` to ``target_m`` on a minimum-jerk (quintic) path of
    ``transfer_s`` seconds beginning at ``depart_s``, then hover there (yaw 0)."""

    target_m: Tuple[float, float, float] = (0.5, 0.5, 0.5)
    start_m: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    depart_s: float = 1.0
    transfer_s: float = 6.0

    def track(self, n: int, dt: float = DT) -> Track:
        t = np.arange(n) * dt
        tau = np.clip((t - self.depart_s) / self.transfer_s, 0.0, 1.0)[:, None]
        inside = ((t > self.depart_s) & (t < self.depart_s + self.transfer_s))[:, None]
        p0, p1 = np.asarray(self.start_m, float), np.asarray(self.target_m, float)
        d = p1 - p0
        s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
        ds = (30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4) / self.transfer_s
        dds = (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / self.transfer_s ** 2
        return Track(p0 + s * d, inside * ds * d, inside * dds * d, np.zeros(n))


# ---- disturbances ----------------------------------------------------------------------------

@dataclass(frozen=True)
class PaperSinusoid:
    """The paper's sinusoidal disturbance read as an acceleration [m/s^2] on the axes given
    (SPEC 9), applied as the external force m d(t)."""

    axes: Tuple[float, float, float] = (1.0, 1.0, 1.0)

    def force(self, n: int, mass_kg: float, dt: float = DT) -> np.ndarray:
        t = np.arange(n) * dt
        pi = math.pi
        d = 0.05 * (np.sin(8 * pi * t) + np.sin(2.5 * pi * (t - 3))
                    + 1.5 * np.sin(2 * pi * (t + 7)) + 2 * np.sin(0.4 * pi * (t - 9))
                    + np.sin(0.2 * pi * t) + 0.5 * np.sin(0.08 * pi * (t + 1))
                    + np.sin(0.07 * pi * (t + 1.5)) + 0.5 * np.sin(0.05 * pi * (t + 2)) + 4.0)
        return mass_kg * d[:, None] * np.asarray(self.axes, dtype=float)[None, :]


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence on its mean wind, everywhere (acts through the plant's drag)."""

    dryden: Dryden = Dryden()


@dataclass(frozen=True)
class FanRegion:
    """A fan: a local wind region (``fastsim.Fan``, evaluated in C from the vehicle's
    position) with optional Dryden gusts inside the jet (``turbulence``, its mean ignored)."""

    fan: Fan = Fan()
    turbulence: Optional[Dryden] = None


Disturbance = Union[PaperSinusoid, Turbulence, FanRegion]


# ---- controllers -----------------------------------------------------------------------------

@dataclass(frozen=True)
class ControllerSpec:
    """A controller as the firmware selects it: ``observer`` (hgdo.observer: off, hgdo, ude,
    ude_paper, eso) and its time constant ``eps`` [s] for both loops (None: the preset's)."""

    name: str
    observer: str
    eps: Optional[float] = None
    label: str = ""

    def __post_init__(self):
        if self.observer not in OBSERVERS:
            raise ValueError(f"observer: unknown {self.observer!r} (one of {sorted(OBSERVERS)})")
        if self.eps is not None and not (isinstance(self.eps, (int, float))
                                         and math.isfinite(self.eps) and self.eps > 0):
            raise ValueError(f"eps: must be a finite number > 0 [s], got {self.eps!r}")
        if not self.label:
            object.__setattr__(self, "label", self.default_label())

    def default_label(self) -> str:
        e = "" if self.eps is None else f"{self.eps:g}"
        return {"off": "SMC only",
                "hgdo": f"HGDO eps={e}" if e else "HGDO",
                "ude": f"UDE tau={e}" if e else "UDE",
                "ude_paper": f"UDE tau={e}, paper start" if e else "UDE, paper start",
                "eso": f"ESO eps={e}" if e else "ESO"}[self.observer]

    def param_writes(self) -> dict:
        writes = {"hgdo.observer": OBSERVERS[self.observer]}
        if self.eps is not None:
            writes["hgdo.eps1"] = self.eps
            writes["hgdo.eps2"] = self.eps
        return writes


# name -> (observer, default eps); the "Ref. [10]" stand-in is the ESO (SPEC 8: Kabiri et
# al.'s equations are not available, so no fidelity is claimed)
CONTROLLER_KINDS = {"hgdo": ("hgdo", 0.01), "smc": ("off", None), "ude": ("ude", 0.01),
                    "ude_paper": ("ude_paper", 0.01), "eso": ("eso", 0.08)}
REF10_STAND_IN = "ESO"


def controller(kind: str, eps: Optional[float] = None) -> ControllerSpec:
    """A controller by kind (``hgdo``, ``smc``, ``ude``, ``ude_paper``, ``eso``); ``eps``
    replaces its default time constant (0.01 s; 0.08 s for the ESO)."""
    if kind not in CONTROLLER_KINDS:
        raise ValueError(f"controller: unknown {kind!r} (one of {', '.join(CONTROLLER_KINDS)})")
    observer, default_eps = CONTROLLER_KINDS[kind]
    if kind == "smc":
        if eps is not None:
            raise ValueError("eps: SMC only has no observer, so no eps")
        return ControllerSpec("smc", "off")
    e = default_eps if eps is None else eps
    name = kind if eps is None else f"{kind}_{eps:g}"
    spec = ControllerSpec(name, observer, e)
    if kind == "eso":
        spec = dataclasses.replace(spec, label=f"{spec.label} (Ref. [10] stand-in)")
    return spec


# The paper's columns (eps 0.01 / 0.04 / 0.08 / Ref. [10] / SMC), then the UDE pair.
PAPER_LINEUP: Tuple[ControllerSpec, ...] = (
    ControllerSpec("hgdo_0.01", "hgdo", 0.01),
    ControllerSpec("hgdo_0.04", "hgdo", 0.04),
    ControllerSpec("hgdo_0.08", "hgdo", 0.08),
    controller("eso"),
    controller("smc"),
    ControllerSpec("ude", "ude", 0.01),
    ControllerSpec("ude_paper", "ude_paper", 0.01),
)


# ---- plant mismatch ----------------------------------------------------------------------

MISMATCH_STREAM = 0x6D69736D    # "mism": the plant's random stream, apart from noise/turbulence


def _check_range(name: str, lo: float, hi: float, lower: float = 0.0,
                 upper: float = math.inf) -> None:
    for v in (lo, hi):
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ValueError(f"{name}: must be finite numbers, got {lo!r}, {hi!r}")
    if not (lower <= lo <= hi <= upper):
        raise ValueError(f"{name}: need {lower:g} <= low <= high <= {upper:g}, got {lo:g}, {hi:g}")


@dataclass(frozen=True)
class Mismatch:
    """How a flight's plant differs from the scenario's nominal plant, sampled uniformly from
    the flight's seed (so ``hgdo-sim --scenario NAME --seed N`` flies the same plant again).

    Relative ranges are +- fractions of the nominal value: ``mass`` (one factor),
    ``inertia`` (each axis on its own), ``kappa`` (yaw torque per newton), ``drag`` (k_xy and
    k_z by one factor), ``motor_scale`` (each motor's thrust on its own). ``motor_tau_s`` is
    the absolute range of the first-order motor lag [s]. ``start_offset_m`` puts the vehicle
    up to that far from the trajectory's start on each axis [m]. The draws come in a fixed
    order from their own stream, so changing one range leaves the others' draws alone. The
    defaults are the envelope of issue 13 (lag 20-150 ms, mass +-20 %, inertia +-30 %,
    kappa +-30 %); drag, motor spread and start offset are off unless asked for."""

    mass: float = 0.2
    inertia: float = 0.3
    motor_tau_s: Tuple[float, float] = (0.02, 0.15)
    kappa: float = 0.3
    drag: float = 0.0
    motor_scale: float = 0.0
    start_offset_m: float = 0.0

    def __post_init__(self):
        for name in ("mass", "inertia", "kappa", "drag", "motor_scale"):
            v = getattr(self, name)
            _check_range(name, 0.0, v, 0.0, 0.9)
        lo, hi = self.motor_tau_s
        _check_range("motor_tau_s", lo, hi, 0.0, 1.0)
        object.__setattr__(self, "motor_tau_s", (float(lo), float(hi)))
        _check_range("start_offset_m", 0.0, self.start_offset_m, 0.0, 1.0)

    def draws(self, seed: int) -> np.ndarray:
        """The flight's 15 uniform numbers in [-1, 1) (mass, Jx, Jy, Jz, lag, kappa, drag,
        4 motor scales, 3 start offsets)."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), MISMATCH_STREAM]))
        return rng.uniform(-1.0, 1.0, 15)

    def sample(self, nominal: PlantParams, seed: int) -> Tuple[PlantParams, np.ndarray]:
        """(the flight's plant, its start offset [m])."""
        u = self.draws(seed)
        lo, hi = self.motor_tau_s
        pp = nominal.replace(
            mass=nominal.mass * (1.0 + self.mass * u[0]),
            inertia=tuple(j * (1.0 + self.inertia * u[1 + i])
                          for i, j in enumerate(nominal.inertia)),
            motor_tau=lo + (hi - lo) * 0.5 * (u[4] + 1.0),
            kappa=nominal.kappa * (1.0 + self.kappa * u[5]),
            k_xy=nominal.k_xy * (1.0 + self.drag * u[6]),
            k_z=nominal.k_z * (1.0 + self.drag * u[6]),
            motor_scale=tuple(c * (1.0 + self.motor_scale * u[7 + i])
                              for i, c in enumerate(nominal.motor_scale)))
        return pp, self.start_offset_m * u[12:15]


def describe_plant(pp: PlantParams, nominal: PlantParams) -> dict:
    """The sampled plant as the relative changes a reader compares (JSON-able)."""
    return {"mass": pp.mass / nominal.mass - 1.0,
            "inertia": [a / b - 1.0 for a, b in zip(pp.inertia, nominal.inertia)],
            "motor_tau_s": pp.motor_tau, "kappa": pp.kappa / nominal.kappa - 1.0,
            "drag": (pp.k_xy / nominal.k_xy - 1.0) if nominal.k_xy > 0 else 0.0,
            "motor_scale": [c - 1.0 for c in pp.motor_scale]}


def format_plant(d: dict) -> str:
    """One line: lag, mass, inertia, kappa, drag, motor scales (relative in %)."""
    pct = lambda v: f"{100.0 * v:+.0f}%"
    return (f"lag {1e3 * d['motor_tau_s']:.0f} ms, mass {pct(d['mass'])}, inertia "
            f"{'/'.join(pct(v) for v in d['inertia'])}, kappa {pct(d['kappa'])}, drag "
            f"{pct(d['drag'])}, motors {'/'.join(pct(v) for v in d['motor_scale'])}")


# ---- scenarios -------------------------------------------------------------------------------

PLANTS = {
    "paper": PlantParams.paper,                                   # Table 1, no drag, no lag
    "paper_drag": lambda: PlantParams.paper(**FOERSTER_DRAG),     # + Foerster drag (wind acts)
    "crazyflie": PlantParams.crazyflie,                           # firmware constants, lag, drag
    # + dead zone, battery sag (plant.py PlantParams.crazyflie_realistic)
    "crazyflie_realistic": PlantParams.crazyflie_realistic,
}


@dataclass(frozen=True)
class Scenario:
    """One experiment. ``start`` is "on" (on the trajectory, with its velocity) or "rest"
    (at rest at the origin). ``plant`` names an entry of PLANTS or is a PlantParams;
    ``preset`` is the adapter's parameter preset (hgdo.preset). Seeds: measurement noise from
    ``seed``, turbulence from ``seed + 1``."""

    name: str
    title: str
    trajectory: Union[Lemniscate, HoverAt] = Lemniscate()
    disturbances: Tuple[Disturbance, ...] = ()
    ground_effect: Optional[GroundEffect] = None
    start: str = "on"
    duration_s: float = 40.0
    plant: Union[str, PlantParams] = "paper"
    preset: str = "paper"
    cp_height_m: float = 0.0
    state_rate_hz: Optional[int] = None
    noise: Optional[SensorNoise] = None
    seed: int = 0
    controllers: Tuple[ControllerSpec, ...] = PAPER_LINEUP
    paper_table: Optional[int] = None      # the paper's hardware table it mirrors (2, 3, 4)
    group: str = ""                        # scenarios reported together (the noise sweep)
    note: str = ""
    sensing: Optional[SensorModel] = None  # lagged estimate, gyro low-pass (None: ideal)
    mismatch: Optional[Mismatch] = None    # plant sampled per seed (None: the nominal plant)

    def __post_init__(self):
        if self.start not in ("on", "rest"):
            raise ValueError(f"start: must be 'on' or 'rest', got {self.start!r}")
        if isinstance(self.plant, str) and self.plant not in PLANTS:
            raise ValueError(f"plant: unknown {self.plant!r} (one of {sorted(PLANTS)})")

    def nominal_plant(self) -> PlantParams:
        return PLANTS[self.plant]() if isinstance(self.plant, str) else self.plant

    def plant_params(self, seed: Optional[int] = None) -> PlantParams:
        """The plant of a flight: the nominal one, or sampled from ``seed`` (default the
        scenario's) when the scenario has a mismatch."""
        if self.mismatch is None:
            return self.nominal_plant()
        return self.mismatch.sample(self.nominal_plant(),
                                    self.seed if seed is None else int(seed))[0]

    def start_offset(self, seed: Optional[int] = None) -> np.ndarray:
        if self.mismatch is None:
            return np.zeros(3)
        return self.mismatch.sample(self.nominal_plant(),
                                    self.seed if seed is None else int(seed))[1]


def paper_noise(power_w: float) -> SensorNoise:
    """The paper's "noise power" P read as the variance of white noise on every measured
    state: sigma = sqrt(P) on position, velocity, angles and rates (SPEC 9: a stress test)."""
    s = math.sqrt(power_w)
    return SensorNoise(position_m=s, velocity_mps=s, angle_rad=s, gyro_radps=s)


# The fan of the lab scenarios: 4 km/h where the vehicle meets it (the jet axis 0.5 m from
# the fan, so 1.67 m/s at the fan with a 1 m decay length), 0.2 m jet radius, gusty.
FAN_GUSTS = Dryden(height_m=0.5, w20_mps=1.0, airspeed_mps=4.0 / 3.6, mean_wind_mps=(0, 0, 0))
PATH_FAN = FanRegion(Fan(origin_m=(0.5, -0.5, 0.5), direction=(0.0, 1.0, 0.0),
                         speed_mps=1.5 * 4.0 / 3.6, radius_m=0.2, length_m=1.0), FAN_GUSTS)
HOVER_FAN = FanRegion(Fan(origin_m=(0.5, 0.0, 0.5), direction=(0.0, 1.0, 0.0),
                          speed_mps=1.5 * 4.0 / 3.6, radius_m=0.2, length_m=1.0), FAN_GUSTS)
LAB = dict(state_rate_hz=100, noise=SensorNoise.crazyflie())   # Kalman state at 100 Hz, noise
# Wind acts through drag at the centre of mass unless a scenario sets cp_height_m; one variant
# puts the drag 2 mm above it, which turns the fan's push into a roll moment (an assumption:
# the paper's fan disturbed the angles too, its cause and size are not known).
DRAG_MOMENT_ARM_M = 0.002

_sin = (PaperSinusoid(),)


def _lab_variants(scn: "Scenario"):
    """A lab scenario with lab sensing (state at 100 Hz with Crazyflie noise, the name as
    given) and with ideal sensing (1 kHz, no noise: name + '_ideal')."""
    return (dataclasses.replace(scn, title=scn.title + ", lab sensing (100 Hz state, noise)",
                                **LAB),
            dataclasses.replace(scn, name=scn.name + "_ideal",
                                title=scn.title + ", ideal sensing (1 kHz, no noise)"))
_noise_levels = (("crazyflie", SensorNoise.crazyflie(), "realistic Crazyflie levels"),
                 ("paper_0.001", paper_noise(0.001), "paper 0.001 W as variance"),
                 ("paper_0.01", paper_noise(0.01), "paper 0.01 W as variance"),
                 ("paper_0.1", paper_noise(0.1), "paper 0.1 W as variance"))

SCENARIO_LIST = [
    Scenario("sinusoid", "Lemniscate, paper's sinusoidal disturbance, start on the trajectory",
             disturbances=_sin),
    Scenario("sinusoid_rest", "Lemniscate, paper's sinusoidal disturbance, start at rest at "
             "the origin", disturbances=_sin, start="rest"),
    Scenario("dryden", "Lemniscate in Dryden turbulence, start on the trajectory",
             disturbances=(Turbulence(),), plant="paper_drag", seed=1),
    Scenario("dryden_rest", "Lemniscate in Dryden turbulence, start at rest at the origin",
             disturbances=(Turbulence(),), plant="paper_drag", start="rest", seed=1),
    *[Scenario(f"noise_{key}", f"Lemniscate, sinusoidal disturbance, measurement noise: {text}",
               disturbances=_sin, noise=level, seed=2, group="noise")
      for key, level, text in _noise_levels],
    *[v for lab in (
        Scenario("lemniscate_fan", "Lemniscate past a fan (lab scenario 1)",
                 disturbances=(PATH_FAN,), plant="paper_drag", seed=3, paper_table=2),
        Scenario("ground_effect", "Lemniscate at 0.1 m in ground effect (lab scenario 2)",
                 trajectory=Lemniscate(height_m=0.1), ground_effect=GroundEffect(),
                 plant="paper_drag", seed=4, paper_table=3),
        Scenario("hover_fan", "Take-off, hover at [0.5, 0.5, 0.5] next to a fan (lab "
                 "scenario 3)", trajectory=HoverAt(), disturbances=(HOVER_FAN,), start="rest",
                 plant="paper_drag", seed=5, paper_table=4),
        Scenario("hover_fan_moment", "Hover next to the fan, drag 2 mm above the centre of "
                 "mass (a roll moment)", trajectory=HoverAt(), disturbances=(HOVER_FAN,),
                 start="rest", plant="paper_drag", cp_height_m=DRAG_MOMENT_ARM_M, seed=5,
                 paper_table=4))
      for v in _lab_variants(lab)],
    Scenario("mismatch", "Plant mismatch: paper's controller on the Crazyflie's constants, "
             "Foerster inertia and drag, 30 ms motor lag; sinusoidal disturbance",
             disturbances=_sin, plant="crazyflie"),
    Scenario("realistic", "Realistic Crazyflie: crazyflie preset and plant, 100 Hz state, "
             "sensor noise; sinusoidal disturbance", disturbances=_sin, plant="crazyflie",
             preset="crazyflie", seed=6, **LAB),
]

# The robustness envelope (issue 13, hgdo-sim montecarlo): the lemniscate in Dryden turbulence
# with lab sensing, the plant sampled per seed. `envelope` is the realistic vehicle (dead zone,
# battery sag, Kalman-like estimate lag, 80 Hz gyro filter); `envelope_plain` leaves those out
# (the setting of the before table); `envelope_hover` starts airborne at hover
# (the start-up dip); `envelope_paper` is the paper preset on the
# paper's vehicle (with drag, so the wind acts) over the same mismatch.
LAB_REALISTIC = dict(LAB, sensing=SensorModel.crazyflie())
_envelope = Scenario("envelope", "Robustness envelope: crazyflie preset, lemniscate in Dryden "
                     "turbulence, realistic vehicle and lab sensing, plant sampled per seed",
                     disturbances=(Turbulence(),), plant="crazyflie_realistic",
                     preset="crazyflie", seed=100, mismatch=Mismatch(),
                     controllers=(ControllerSpec("preset", "hgdo", label="HGDO (preset)"),),
                     **LAB_REALISTIC)
ENVELOPE_LIST = [
    _envelope,
    dataclasses.replace(_envelope, name="envelope_plain", plant="crazyflie", sensing=None,
                        title="Robustness envelope without the vehicle's non-idealities "
                        "(rigid body, truth sampled at 100 Hz)"),
    dataclasses.replace(_envelope, name="envelope_hover", duration_s=5.0,
                        trajectory=HoverAt(target_m=(0.0, 0.0, 0.5), start_m=(0.0, 0.0, 0.5)),
                        title="Robustness envelope, started airborne at hover at 0.5 m (the "
                        "start-up dip)"),
    dataclasses.replace(_envelope, name="envelope_paper", plant="paper_drag", preset="paper",
                        sensing=None, title="Robustness envelope of the paper preset: its "
                        "vehicle (with drag) with lab sensing, plant sampled per seed"),
]
SCENARIOS: Dict[str, Scenario] = {s.name: s for s in SCENARIO_LIST + ENVELOPE_LIST}


def scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ValueError(f"scenario: unknown {name!r} (one of {', '.join(SCENARIOS)})")
    return SCENARIOS[name]


# ---- flying one ------------------------------------------------------------------------------

def inputs(scn: Scenario, n: int, seed: Optional[int] = None) -> dict:
    """The per-tick inputs and environment of a scenario as fastsim.fly keyword arguments."""
    seed = scn.seed if seed is None else int(seed)
    pp = scn.plant_params(seed)
    force = np.zeros((n, 3))
    wind = np.zeros((n, 3))
    fan = fan_gust = None
    for k, dist in enumerate(scn.disturbances):
        if isinstance(dist, PaperSinusoid):
            force += dist.force(n, pp.mass)
        elif isinstance(dist, Turbulence):
            wind += dist.dryden.wind(n, DT, seed + 1 + 10 * k)
        elif isinstance(dist, FanRegion):
            if fan is not None:
                raise ValueError(f"{scn.name}: at most one fan")
            fan = dist.fan
            if dist.turbulence is not None:
                fan_gust = dist.turbulence.gusts(n, DT, seed + 1 + 10 * k) \
                    @ dist.turbulence.axes()
        else:
            raise ValueError(f"{scn.name}: unknown disturbance {dist!r}")
    out = dict(preset=scn.preset, force=force, wind=wind, fan=fan, fan_gust=fan_gust,
               ground_effect=scn.ground_effect, cp_height_m=scn.cp_height_m,
               start_on_setpoint=(scn.start == "on"), state_rate_hz=scn.state_rate_hz,
               noise=scn.noise, sensing=scn.sensing, seed=seed)
    offset = scn.start_offset(seed)
    if np.any(offset != 0.0):
        track = scn.trajectory.track(1)
        start = track.position[0] if scn.start == "on" else np.zeros(3)
        out["start_position"] = start + offset
        if scn.start == "on":
            out["start_velocity"] = track.velocity[0]
    return out


def fly(scn: Scenario, ctrl: ControllerSpec, duration_s: Optional[float] = None,
        seed: Optional[int] = None, env: Optional[dict] = None) -> FastFlight:
    """Fly one controller through one scenario (``env``: precomputed ``inputs()``)."""
    duration = scn.duration_s if duration_s is None else duration_s
    n = int(round(duration / DT))
    kwargs = dict(env) if env is not None else inputs(scn, n, seed)
    return fastsim.fly(scn.plant_params(kwargs["seed"]), duration, scn.trajectory.track(n),
                       param_writes=ctrl.param_writes(), **kwargs)


def rms(flight: FastFlight, start_s: float = 0.0) -> dict:
    """RMS of x, y, z [m] and psi, phi, theta [rad], against the command and against zero
    (NaN if the flight diverged)."""
    if flight.diverged:
        nan = float("nan")
        return {f"{k}": nan for k in ("x", "y", "z", "psi_cmd", "phi_cmd", "theta_cmd",
                                       "psi_zero", "phi_zero", "theta_zero")}
    pos = flight.rms_position_error(start_s)
    cmd = flight.rms_attitude(start_s, "command")
    zero = flight.rms_attitude(start_s, "zero")
    out = {"x": pos[0], "y": pos[1], "z": pos[2]}
    for i, ang in enumerate(("phi", "theta", "psi")):
        out[f"{ang}_cmd"] = cmd[i]
        out[f"{ang}_zero"] = zero[i]
    return {k: float(v) for k, v in out.items()}


def describe(scn: Scenario) -> dict:
    """A JSON-able record of the scenario definition (recorded next to its results)."""
    def plain(x):
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            d = {"type": type(x).__name__}
            d.update({f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)})
            return d
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        if isinstance(x, np.ndarray):
            return x.tolist()
        return x
    return plain(scn)


__all__ = ["Scenario", "Lemniscate", "HoverAt", "PaperSinusoid", "Turbulence", "FanRegion",
           "Fan", "GroundEffect", "Dryden", "ControllerSpec", "controller", "PAPER_LINEUP",
           "SCENARIOS", "SCENARIO_LIST", "scenario", "fly", "inputs", "rms", "describe",
           "paper_noise", "PLANTS", "Mismatch", "ENVELOPE_LIST", "describe_plant",
           "format_plant"]
