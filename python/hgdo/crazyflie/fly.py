"""``hgdo-fly``: fly the hgdo controller on a Crazyflie (or on ``hgdo-sitl``) and log it.

``hgdo-fly [options]`` connects (with a timeout), checks that the firmware carries the hgdo
controller, writes the parameters asked for (a preset, a YAML/JSON file, ``--set``) and reads
each back, selects the controller (``stabilizer.controller = 6``), starts logging at 100 Hz,
arms, takes off, flies a scenario, lands, and then prints the same RMS table and writes the
same figure as ``hgdo-sim``, from the logs:

* ``lemniscate`` (default): the paper's figure of eight ``x = A sin(phi)``,
  ``y = A sin(2 phi)`` (``--size`` A, 0.5 m) around the take-off point; the phase rate ramps
  smoothly from rest to 2 pi / ``--period`` and back (``--ramp`` seconds each way), so the
  vehicle starts and ends at rest;
* ``hover``: take off and hold the take-off point for ``--duration`` seconds.

``--commander stream`` (default) streams every phase from the PC at 100 Hz as full-state
setpoints (position, velocity, acceleration, yaw-only quaternion); ``--commander onboard``
uploads the eight to the high-level commander as piecewise 7th-degree polynomials
(C3-continuous Hermite pieces) and lets the Crazyflie fly it.

``hgdo-fly params {list,get,set,store,clear,state}`` reads and writes the ``hgdo`` parameters,
and stores them persistently in the Crazyflie's EEPROM (they are ``PARAM_PERSISTENT``).

Safety: every wait has a timeout; height, size and speed are bounded by room limits unless
raised explicitly. Parameter writes are checked as a whole (table, types, the adapter's check
on the host) before the first. Ctrl-C (or SIGTERM) lands; a second Ctrl-C stops the motors. An
abort or any exception lands; the motors are cut only when the landing itself fails (it stops
descending), and the reason is said. A lost link (the logs go silent for ``--link-timeout``)
lands blind, then stops streaming without a stop setpoint or cflib's zero RPYT. On the
vehicle, a link lost in flight is stopped by the commander watchdog (streamed flights) or the
emergency-stop watchdog, fed only on onboard flights (the firmware never disarms it, so the
vehicle locks afterwards). Exit codes: 0 flown, 1 flight error (landed or stopped), 2 not
flown (connection, firmware, parameters, pre-flight), 3 link lost, 130 interrupted.

Everything cflib-specific is in ``hgdo.crazyflie_link``.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import pathlib
import signal
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .crtp_planner import PP_SIZE, hermite7, poly_eval
from ..controller.params import OBSERVERS, PRESETS

PROG = "hgdo-fly"
EXIT_OK, EXIT_FLIGHT_ERROR, EXIT_NOT_FLOWN, EXIT_LINK_LOST, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

# Log blocks (at most 26 bytes each): position + setpoint, velocity + attitude, estimates,
# applied thrust and torque with status, cycle counts. Block 0 paces the CSV rows.
LOG_BLOCKS: Tuple[Tuple[str, Tuple[str, ...]], ...] = (
    # position and setpoint in one block: the error is taken from one instant
    ("position", ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z",
                  "ctrltarget.x", "ctrltarget.y", "ctrltarget.z")),
    ("velocity", ("stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz",
                  "stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw")),
    ("estimates", ("hgdo.d1x", "hgdo.d1y", "hgdo.d1z", "hgdo.d2x", "hgdo.d2y", "hgdo.d2z")),
    ("applied", ("hgdo.thrust", "hgdo.tqx", "hgdo.tqy", "hgdo.tqz", "hgdo.status",
                 "hgdo.spKind", "hgdo.flags", "supervisor.info", "pm.vbat")),
    ("cycles", ("hgdo.cyc", "hgdo.cycMax", "hgdo.cycMean", "hgdo.nBadIn", "hgdo.nRejPar",
                "hgdo.nUnsup")),
)
LOG_PERIOD_MS = 10
# defaults that suit a room; --max-height/--max-speed/--max-size raise them explicitly
ROOM_LIMITS = {"height": 1.5, "speed": 1.5, "size": 1.0}


def say(message: str) -> None:
    print(f"{PROG}: {message}", flush=True)


# ---- the lemniscate as high-level-commander pieces ---------------------------------------

def _smoothstep(u: float) -> Tuple[float, float, float, float]:
    """S(u) = integral of s, s, s', s'' for the septic smoothstep s (s(0)=0, s(1)=1, the first
    three derivatives zero at both ends)."""
    u = min(max(u, 0.0), 1.0)
    s = 35 * u**4 - 84 * u**5 + 70 * u**6 - 20 * u**7
    ds = 140 * u**3 - 420 * u**4 + 420 * u**5 - 140 * u**6
    dds = 420 * u**2 - 1680 * u**3 + 2100 * u**4 - 840 * u**5
    integral = 7 * u**5 - 14 * u**6 + 10 * u**7 - 2.5 * u**8
    return integral, s, ds, dds


class Lemniscate:
    """x = A sin(phi), y = A sin(2 phi), z = 0 (relative), yaw 0, with the phase rate ramped
    smoothly from 0 to omega = 2 pi / period over ``ramp`` seconds, held for ``loops``
    periods' worth of phase, and ramped back to 0: ``duration = loops * period + ramp``."""

    def __init__(self, period_s: float, loops: int = 1, ramp_s: Optional[float] = None,
                 amplitude_m: float = 0.5):
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period: must be > 0 [s], got {period_s}")
        if loops < 1:
            raise ValueError(f"loops: must be >= 1, got {loops}")
        self.period = float(period_s)
        self.loops = int(loops)
        self.ramp = min(2.0, period_s / 4.0) if ramp_s is None else float(ramp_s)
        if not 0.0 <= self.ramp <= loops * period_s:
            raise ValueError(f"ramp: must be in 0..loops*period, got {self.ramp}")
        self.amplitude = float(amplitude_m)
        self.omega = 2.0 * math.pi / self.period
        self.duration = self.loops * self.period + self.ramp

    def phase(self, t: float) -> Tuple[float, float, float, float]:
        """phi and its first three derivatives at t."""
        w, tr, d = self.omega, self.ramp, self.duration
        t = min(max(t, 0.0), d)
        if tr > 0 and t < tr:
            integral, s, ds, dds = _smoothstep(t / tr)
            return w * tr * integral, w * s, w * ds / tr, w * dds / tr ** 2
        if tr > 0 and t > d - tr:
            integral, s, ds, dds = _smoothstep((d - t) / tr)
            total = 2.0 * math.pi * self.loops
            return total - w * tr * integral, w * s, -w * ds / tr, w * dds / tr ** 2
        return w * (tr / 2.0 + (t - tr)), w, 0.0, 0.0

    def derivatives(self, t: float) -> np.ndarray:
        """[axis][order]: x, y, z, yaw, each value and three derivatives."""
        p, dp, ddp, dddp = self.phase(t)
        out = np.zeros((4, 4))
        for axis, k in ((0, 1.0), (1, 2.0)):
            a = self.amplitude
            s, c = math.sin(k * p), math.cos(k * p)
            out[axis, 0] = a * s
            out[axis, 1] = a * k * dp * c
            out[axis, 2] = a * k * (ddp * c - k * dp * dp * s)
            out[axis, 3] = a * k * (dddp * c - 3 * k * dp * ddp * s - k * k * dp ** 3 * c)
        return out

    def position(self, t: float) -> np.ndarray:
        return self.derivatives(t)[:3, 0]

    def _boundaries(self, max_length: float) -> List[float]:
        """Piece boundaries: the ramps and the constant-rate middle split separately (the
        phase is only C4 where a ramp ends), no piece longer than ``max_length``."""
        edges = [0.0]
        spans = [(0.0, self.ramp), (self.ramp, self.duration - self.ramp),
                 (self.duration - self.ramp, self.duration)] if self.ramp > 0 else \
            [(0.0, self.duration)]
        for a, b in spans:
            if b - a <= 1e-9:
                continue
            limit = max_length if (a, b) == spans[len(spans) // 2] or self.ramp == 0 \
                else min(max_length, self.ramp / 3.0)
            n = max(1, math.ceil((b - a) / limit - 1e-9))
            edges.extend(a + (b - a) * (i + 1) / n for i in range(n))
        return edges

    def pieces(self, max_pieces: int = 31,
               tolerance_m: float = 5e-5) -> Tuple[List[Tuple[np.ndarray, float]], float]:
        """Hermite pieces for the trajectory memory (at most ``max_pieces``) and the largest
        position error of the fit [m], sampled: pieces shrink until the error is below
        ``tolerance_m`` or the memory is full (about twelve pieces per period suffice)."""
        length = self.period / 12.0
        best = None
        while True:
            edges = self._boundaries(length)
            if len(edges) - 1 > max_pieces:
                break
            pieces, worst = self._fit(edges)
            best = (pieces, worst)
            if worst <= tolerance_m:
                break
            length *= 0.8
        if best is None:                           # too long for the memory: uniform pieces
            best = self._fit(list(np.linspace(0.0, self.duration, max_pieces + 1)))
        return best

    def _fit(self, edges: Sequence[float]):
        pieces = []
        worst = 0.0
        for t0, t1 in zip(edges[:-1], edges[1:]):
            h = t1 - t0
            a, b = self.derivatives(t0), self.derivatives(t1)
            coeffs = np.zeros((4, PP_SIZE))
            for axis in range(4):
                coeffs[axis] = hermite7(h, a[axis], b[axis])
            pieces.append((coeffs, h))
            for tau in np.linspace(0.0, h, 9):
                fit = np.array([poly_eval(coeffs[axis], tau) for axis in range(3)])
                worst = max(worst, float(np.max(np.abs(fit - self.position(t0 + tau)))))
        return pieces, worst


# ---- parameters --------------------------------------------------------------------------

# enumerations of the hgdo group by name (as hgdo.params names them), and units for listings
ENUMS: Dict[str, Dict[str, int]] = {
    "hgdo.preset": dict(PRESETS),
    "hgdo.observer": dict(OBSERVERS),
    "hgdo.outMode": {"force": 0, "force_torque": 1},
    "hgdo.pos500": {"off": 0, "on": 1},
}
UNITS: Dict[str, str] = {
    "eps1": "s", "eps2": "s", "mu1": "m/s", "mu2": "rad/s", "refWn": "rad/s", "mass": "kg",
    "motorTau": "s", "tiltMax": "deg", "dhat1Max": "m/s^2", "dhat2Max": "rad/s^2",
    "armLength": "m", "thrustMax": "N", "thrustMin": "N", "thrust2Torque": "m", "cfMass": "kg",
    **{f"lam1{a}": "1/s" for a in "xyz"}, **{f"k1{a}": "m/s^2" for a in "xyz"},
    **{f"L1{a}": "1/s" for a in "xyz"}, **{f"lam2{a}": "1/s" for a in "rpy"},
    **{f"k2{a}": "rad/s^2" for a in "rpy"}, **{f"L2{a}": "1/s" for a in "rpy"},
}


def _enum_value(name: str, value):
    """An enumeration given by name or number, as the integer the firmware stores."""
    table = ENUMS[name]
    if isinstance(value, str) and value.strip() in table:
        return table[value.strip()]
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: one of {sorted(table)} or a number, got {value!r}") \
            from None
    if not number.is_integer():
        raise ValueError(f"{name}: one of {sorted(table)} or an integer, got {value!r}")
    return int(number)


def _qualify(name: str) -> str:
    return name if "." in name else f"hgdo.{name}"


def _typed(full: str, value, where: str):
    """A file's or --set's value as a number (enumerations by name), or ValueError."""
    if full in ENUMS:
        try:
            return _enum_value(full, value)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (int, float)):
        return value
    raise ValueError(f"{where}{full}: expected a number, got {value!r}")


def _yaml_loader():
    """PyYAML's safe loader, but with YAML 1.2 floats: ``5e-2`` and ``1e30`` are numbers
    (YAML 1.1, PyYAML's default, reads a float without a dot as a string)."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"""^[-+]?(?:(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)
                       |\.[0-9_]+(?:[eE][-+]?[0-9]+)?)$""", re.X),
        list("-+0123456789."))
    return yaml, Loader


def load_param_file(path: pathlib.Path) -> List[Tuple[str, object]]:
    """Parameter writes from a YAML or JSON mapping: ``group.name: value``, nested
    ``group: {name: value}``, or bare ``name: value`` (group ``hgdo``); enumerations
    (``preset``, ``observer``, ``outMode``, ``pos500``) may be given by name. The preset, if
    any, comes first (writing it reloads every tunable). A malformed file raises ValueError
    naming the file (and the line, for YAML)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
    else:
        try:
            yaml, loader = _yaml_loader()
        except ImportError:
            raise ValueError(f"{path}: reading YAML needs PyYAML (pip install pyyaml), or use "
                             "JSON") from None
        try:
            data = yaml.load(text, Loader=loader)
        except yaml.YAMLError as exc:
            # where the broken construct starts (an unclosed bracket's line) when PyYAML
            # knows it, else where it noticed
            mark = getattr(exc, "context_mark", None) or getattr(exc, "problem_mark", None)
            where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ValueError(f"{where}: not valid YAML ({problem})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of parameter names to values")
    writes: List[Tuple[str, object]] = []

    def add(name, value):
        if isinstance(value, dict):
            for sub, v in value.items():
                add(f"{name}.{sub}", v)
            return
        full = _qualify(str(name))
        writes.append((full, _typed(full, value, f"{path}: ")))

    for key, value in data.items():
        add(key, value)
    return sorted(writes, key=lambda w: w[0] != "hgdo.preset")


def parse_set(text: str) -> Tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    name = _qualify(name.strip())
    value = value.strip()
    if name in ENUMS:
        try:
            return name, _enum_value(name, value)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: expected a number, got {value!r}") from None
    return name, (int(number) if number.is_integer() and "." not in value
                  and "e" not in value.lower() and "n" not in value.lower() else number)


def collect_writes(preset: Optional[str], files: Sequence[pathlib.Path],
                   sets: Sequence[Tuple[str, object]]) -> List[Tuple[str, object]]:
    writes: List[Tuple[str, object]] = []
    if preset is not None:
        writes.append(("hgdo.preset", PRESETS[preset]))
    for path in files:
        writes.extend(load_param_file(path))
    writes.extend(sets)
    return sorted(writes, key=lambda w: w[0] != "hgdo.preset")


def check_writes(link, writes: Sequence[Tuple[str, object]]) -> List[Tuple[str, object]]:
    """Everything about the writes that can be checked before one is made, so that they are
    written all or not at all: each name in the Crazyflie's table and writable, each value of
    its type, and the whole sequence, started from the vehicle's current hgdo values, accepted
    by the adapter and the core's own parameter check (hgdo_params_check) run here on the host
    build of the same adapter. Returns the writes as typed values; raises ParamError."""
    from .link import ParamError, check_value
    typed = []
    for name, value in writes:
        info = link.param_info(name)                 # ParamError if not in the table
        if info["read_only"]:
            raise ParamError(name, "read-only")
        typed.append((name, check_value(info["type"], value, name)))
    hgdo_writes = [(n, v) for n, v in typed if n.startswith("hgdo.")]
    if hgdo_writes:
        current = {n: link.read_param(n) for n in link.param_names("hgdo")}
        host_check(current, hgdo_writes)
    return typed


def host_check(current: Dict[str, str], writes: Sequence[Tuple[str, object]]) -> None:
    """Replay ``writes`` on the host build of the adapter, loaded with the vehicle's
    ``current`` values, one controller step after each as on the vehicle; the first write the
    adapter rejects (hgdo.nRejPar counts up, or the value does not stay) raises ParamError."""
    from . import firmware
    from .link import ParamError, same_value
    fc = firmware.FirmwareController(preset=None)
    tick = [1]

    def write(name, value):
        fc.set_param(name, value)
        fc.step(tick[0])
        tick[0] += 1

    def number(name, text):
        return float(text) if fc.param_info(name)["type"] == "float" else int(float(text))

    # the vehicle's state: its preset (a write reloads every tunable), then its tunables
    # copied in without notifying and applied together, as they stand on the vehicle
    if "hgdo.preset" in current:
        write("hgdo.preset", number("hgdo.preset", current["hgdo.preset"]))
    tunables = [n for n in current if n != "hgdo.preset" and n in fc.param_names()
                and not fc.param_info(n)["read_only"]]   # read-only: const on the vehicle
    for name in tunables:
        _, entry = fc._param_entry(name)
        ctype = "float" if fc.param_info(name)["type"] == "float" else \
            firmware.PARAM_TYPES[entry.type & 0x0F][0]
        firmware.ffi.cast(f"{ctype} *", entry.address)[0] = number(name, current[name])
    if tunables:
        write(tunables[0], number(tunables[0], current[tunables[0]]))    # notifies once
    rejected = fc.get_log("hgdo.nRejPar")
    for name, value in writes:
        if name not in fc.param_names():
            continue                                  # a newer firmware's name: TOC-checked
        write(name, value)
        back = fc.get_param(name)
        if fc.get_log("hgdo.nRejPar") != rejected or \
                not same_value(fc.param_info(name)["type"], value, str(back)):
            raise ParamError(name, f"{value} would be rejected by the controller's parameter "
                                   "check (checked on the host before writing anything)")


def format_param(name: str, value: str) -> str:
    """A parameter value as a person reads it: float32 at its shortest, enumerations by name,
    the unit."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    if name in ENUMS:
        names = {v: k for k, v in ENUMS[name].items()}
        return f"{names.get(int(number), '?')} ({int(number)})"
    shown = str(np.float32(number)) if not number.is_integer() else str(int(number))
    unit = UNITS.get(name.split(".", 1)[1] if name.startswith("hgdo.") else "")
    return f"{shown} {unit}" if unit else shown


def write_and_verify(link, name: str, value, settle_s: float = 0.01) -> str:
    """Write one parameter, wait for the echo, give the controller a step to apply (or reject)
    it, read it back and compare (float32 rounding for floats). Returns the value read."""
    from .link import ParamError, same_value
    info = link.param_info(name)
    link.write_param(name, value)
    time.sleep(settle_s)
    back = link.read_param(name)
    if not same_value(info["type"], value, back):
        if name.startswith("hgdo."):
            raise ParamError(name, f"rejected by the controller: wrote {value}, reads back "
                                   f"{back} (the adapter puts the previous values back and "
                                   "counts it in hgdo.nRejPar)")
        raise ParamError(name, f"wrote {value}, reads back {back}")
    return back


def check_firmware(link) -> None:
    """The firmware must carry our controller: its param and log groups in the TOCs."""
    from .link import LinkError
    missing = [what for what, groups in (("parameter", link.param_groups()),
                                         ("log", link.log_groups())) if "hgdo" not in groups]
    if missing:
        raise LinkError(
            f"the firmware on {link.uri} does not carry the hgdo controller (no 'hgdo' "
            f"{' or '.join(missing)} group in its tables). Build firmware_patch/ and flash it: "
            "make -C firmware_patch CRAZYFLIE_BASE=/path/to/crazyflie-firmware, then "
            f"cfloader flash firmware_patch/build/cf2.bin stm32-fw -w {link.uri} "
            "(see the README, 'Fly it', 'Flash').")
    for name in ("stabilizer.controller",):
        link.param_info(name)


# ---- logs ----------------------------------------------------------------------------------

class Recorder:
    """Collects the log blocks into 100 Hz rows (one per packet of block 0, with the latest
    values of the other blocks) and appends them to a CSV file as they arrive."""

    def __init__(self, blocks=LOG_BLOCKS):
        self.blocks = blocks
        self.names = [n for _, names in blocks for n in names]
        self.path: Optional[pathlib.Path] = None     # rows stay in memory until open()
        self._file = None
        self._csv = None
        self.lock = threading.Lock()
        self.latest: Dict[str, float] = {}
        self.block_ts: Dict[int, int] = {}
        self.rows: List[dict] = []
        self.counts = [0] * len(blocks)
        self.phase = "ground"
        self.last_rx: Optional[float] = None
        self._ts_offset = 0
        self._ts_last = None

    def open(self, path: pathlib.Path) -> None:
        """Start the CSV file (the rows so far, then each as it arrives): only once the flight
        is accepted, so that a refused flight leaves no results behind."""
        with self.lock:
            self.path = path
            self._file = open(path, "w", newline="")
            self._csv = csv.writer(self._file)
            self._csv.writerow(["t_ms", "phase"] + self.names)
            for row in self.rows:
                self._csv.writerow([row["t_ms"], row["phase"]] + [row[n] for n in self.names])

    def _unwrap(self, ts: int) -> int:
        if self._ts_last is not None and ts + self._ts_offset < self._ts_last - (1 << 23):
            self._ts_offset += 1 << 24
        value = ts + self._ts_offset
        self._ts_last = value
        return value

    def on_data(self, index: int, ts: int, data: dict) -> None:
        with self.lock:
            self.last_rx = time.monotonic()
            self.counts[index] += 1
            self.latest.update(data)
            if index != 0:
                return
            t_ms = self._unwrap(ts)
            row = {"t_ms": t_ms, "phase": self.phase}
            row.update({n: self.latest.get(n, float("nan")) for n in self.names})
            self.rows.append(row)
            if self._csv is not None:
                self._csv.writerow([t_ms, self.phase] + [row[n] for n in self.names])

    def value(self, name: str, default=float("nan")):
        with self.lock:
            return self.latest.get(name, default)

    def vehicle_ms(self) -> Optional[int]:
        with self.lock:
            return self.rows[-1]["t_ms"] if self.rows else None

    def close(self) -> None:
        with self.lock:
            if self._file is not None and not self._file.closed:
                self._file.close()


def flight_from_rows(rows: Sequence[dict], t0_ms: int, t1_ms: int):
    """The logged window [t0, t1] as an ``hgdo.sim.Flight`` (what the vehicle does not log:
    motor commands, true disturbances, the attitude command, body rates: NaN or zero)."""
    from ..simulation.closed_loop import Flight
    sel = [r for r in rows if t0_ms <= r["t_ms"] <= t1_ms]
    if len(sel) < 2:
        return None
    n = len(sel)

    def col(*names):
        return np.array([[float(r[name]) for name in names] for r in sel])

    eta = np.radians(col("stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw"))
    eta[:, 1] = -eta[:, 1]                         # the firmware logs pitch nose-up positive
    nan3 = np.full((n, 3), np.nan)
    return Flight(
        t=(np.array([r["t_ms"] for r in sel], dtype=float) - t0_ms) / 1000.0,
        position=col("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"),
        velocity=col("stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz"),
        eta=eta, omega=np.zeros((n, 3)),
        setpoint_position=col("ctrltarget.x", "ctrltarget.y", "ctrltarget.z"),
        setpoint_yaw=np.zeros(n), motor=np.full((n, 4), np.nan),
        thrust=col("hgdo.thrust")[:, 0], torque=col("hgdo.tqx", "hgdo.tqy", "hgdo.tqz"),
        dhat1=col("hgdo.d1x", "hgdo.d1y", "hgdo.d1z"),
        dhat2=col("hgdo.d2x", "hgdo.d2y", "hgdo.d2z"),
        d1_true=nan3, d2_true=nan3.copy(), eta_cmd=np.zeros((n, 3)),
        status=col("hgdo.status")[:, 0].astype(np.int32))


# ---- the flight ------------------------------------------------------------------------------

class FlightAbort(Exception):
    """Something the monitor saw that ends the flight (tracking error): land."""


class LandingFailed(Exception):
    """The landing's own criterion failed (not descending): the one case for a cut."""


PROGRESS_EVERY_S = 10.0            # "time left" lines during a flight
LAND_MARGIN_S = 2.0                # after the planned landing time, to reach the ground
GROUND_M = 0.05                    # "landed": within this of the take-off height ...
TOUCH_M = 0.02                     # ... and closer still before the motors stop
SINK_MPS, SINK_DEPTH_M = 0.1, 0.2  # then the setpoint sinks below the ground, this far
TOUCH_TIMEOUT_S = 4.0


class Flyer:
    def __init__(self, args, link, recorder: Recorder):
        self.args = args
        self.link = link
        self.rec = recorder
        self.abort_reason: Optional[str] = None
        self.in_flight = threading.Event()        # between take-off and landed
        self.landing = False                       # the monitor's aborts no longer apply
        self.armed = False                         # an arming request was sent
        self.watchdog_on = threading.Event()
        self.stop_monitor = threading.Event()
        self.streaming = args.commander == "stream"
        self.full_state = self.streaming           # False: this firmware flies positions only
        self.sent = 0                              # streamed setpoints
        # the emergency-stop watchdog, once fed, locks the vehicle whenever it expires
        # (supervisor.c: it is never disarmed; only the Landed state ignores it, until the
        # landed timeout): fed only where nothing else stops a vehicle that lost its link,
        # i.e. high-level-commander flights. Streamed flights have the commander watchdog.
        self.use_watchdog = not self.streaming and not args.no_link_watchdog
        self.stream_sp = None                      # last streamed (position, velocity, acc)
        self.home = (0.0, 0.0, 0.0)
        self.window: Optional[Tuple[int, int]] = None   # vehicle ms of the scenario
        self.progress: Optional[list] = None       # [label, start, total, next report]
        self.monitor = threading.Thread(target=self._monitor, name="hgdo-fly-monitor",
                                        daemon=True)

    # ---- monitor: link silence, tracking error, the emergency-stop watchdog -------------------
    def _monitor(self) -> None:
        from .link import LinkError
        far_since = None
        k = 0
        while not self.stop_monitor.wait(0.05):
            k += 1
            last = self.rec.last_rx
            if last is not None and time.monotonic() - last > self.args.link_timeout:
                self.link.declare_lost(f"no log data for {self.args.link_timeout:g} s")
            if self.watchdog_on.is_set() and k % 2 == 0:
                try:
                    self.link.emergency_stop_watchdog()
                except (LinkError, OSError, AttributeError):
                    pass
            position_mode = self.rec.value("hgdo.spKind", 0) == 1   # 1: position setpoint
            if self.in_flight.is_set() and self.abort_reason is None and position_mode \
                    and not self.landing:
                pos = np.array([self.rec.value(f"stateEstimate.{a}") for a in "xyz"])
                sp = np.array([self.rec.value(f"ctrltarget.{a}") for a in "xyz"])
                err = float(np.linalg.norm(pos - sp))
                if np.isfinite(err) and err > self.args.max_error:
                    far_since = far_since or time.monotonic()
                    if time.monotonic() - far_since > 0.3:
                        self.abort_reason = (f"tracking error {err:.2f} m > --max-error "
                                             f"{self.args.max_error:g} m")
                else:
                    far_since = None

    def wait(self, seconds: float) -> None:
        """Sleep, but raise at once if the link is lost or (except while landing) the monitor
        aborts."""
        from .link import LinkLost
        end = time.monotonic() + seconds
        while True:
            if self.link.lost.is_set():
                raise LinkLost(self.link.lost_reason)
            if self.abort_reason is not None and self.in_flight.is_set() and not self.landing:
                raise FlightAbort(self.abort_reason)
            self._report_progress()
            left = end - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(0.02, left))

    def wait_until(self, predicate, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.wait(0.02)
        return predicate()

    def _start_progress(self, label: str, total_s: float) -> None:
        now = time.monotonic()
        self.progress = [label, now, total_s, now + PROGRESS_EVERY_S]

    def _report_progress(self) -> None:
        if self.progress is None:
            return
        label, start, total, due = self.progress
        now = time.monotonic()
        if now >= due and now - start < total - 1.0:
            say(f"{label}: {now - start:.0f} s of {total:.0f} s, {total - (now - start):.0f} s "
                "left")
            self.progress[3] = due + PROGRESS_EVERY_S

    def z(self) -> float:
        return float(self.rec.value("stateEstimate.z"))

    # ---- phases ------------------------------------------------------------------------------
    def preflight(self) -> None:
        from .link import BIT_CRASHED, BIT_LOCKED, BIT_TUMBLED, LinkError
        if not self.wait_until(lambda: len(self.rec.rows) >= 5, 2.0):
            raise LinkError("no log data arrived within 2 s of starting the log blocks")
        vbat = float(self.rec.value("pm.vbat"))
        if math.isfinite(vbat) and vbat < self.args.min_vbat:
            raise LinkError(f"battery at {vbat:.2f} V, below --min-vbat {self.args.min_vbat:g}"
                            " V: charge it")
        bits = self.link.supervisor_bits()
        if bits is not None:
            for bit, what in ((BIT_LOCKED, "locked (after an emergency stop): restart it"),
                              (BIT_CRASHED, "crashed: recover or restart it"),
                              (BIT_TUMBLED, "tumbled: put it upright")):
                if bits >> bit & 1:
                    raise LinkError(f"the Crazyflie is {what}")
        if "kalman.resetEstimation" in self.link.param_names("kalman"):
            self.link.write_param("kalman.resetEstimation", 1)     # as cflib's examples
            time.sleep(0.1)
            self.link.write_param("kalman.resetEstimation", 0)
            self.wait_for_estimator()
        self.home = tuple(float(self.rec.value(f"stateEstimate.{a}")) for a in "xyz")

    def wait_for_estimator(self) -> None:
        """cflib's examples' test: the Kalman filter's position variances, sampled every
        100 ms, each vary by less than 0.001 over the last 10 samples."""
        from .link import LinkError
        names = [f"kalman.var{a}" for a in ("PX", "PY", "PZ")]
        if not all(n in self.link.log_names("kalman") for n in names):
            say("no kalman variances in this firmware's log table: waiting 2 s instead")
            self.wait(2.0)
            return
        history: List[Tuple[float, float, float]] = []
        lock = threading.Lock()

        def on_data(index, ts, data):
            with lock:
                history.append(tuple(float(data[n]) for n in names))

        self.link.start_logging([("variance", names)], 100, on_data)

        def settled():
            with lock:
                window = history[-10:]
            return len(window) == 10 and all(
                max(v[i] for v in window) - min(v[i] for v in window) < 0.001
                for i in range(3))

        t0 = time.monotonic()
        if not self.wait_until(settled, self.args.estimator_timeout):
            raise LinkError(f"the position estimate did not settle within "
                            f"{self.args.estimator_timeout:g} s (Kalman variances "
                            f"{history[-1] if history else 'not logged'}): is the positioning "
                            "system seeing the Crazyflie?")
        say(f"position estimate settled in {time.monotonic() - t0:.1f} s")

    def arm(self) -> None:
        from .link import BIT_CAN_FLY, LinkError
        if self.use_watchdog:
            self.watchdog_on.set()
        self.armed = True
        self.link.arm(True)

        def can_fly():
            bits = self.link.supervisor_bits()
            return bits is None or bool(bits >> BIT_CAN_FLY & 1)   # None: no supervisor port

        ok = self.wait_until(can_fly, 3.0)
        if not ok:
            raise LinkError("arming refused: the supervisor reports "
                            + self.link.describe_bits(self.link.supervisor_bits()))

    def takeoff(self) -> None:
        a = self.args
        self.rec.phase = "takeoff"
        self.in_flight.set()
        x0, y0, z0 = self.home
        if self.streaming:
            self._stream_segment(_ramp((x0, y0, z0), (x0, y0, z0 + a.height), a.takeoff_time),
                                 a.takeoff_time)
            self._stream_hold(a.settle)
        else:
            # a streamed setpoint outranks the high-level commander until this
            self.link.notify_setpoint_stop()
            time.sleep(0.02)
            self.link.takeoff(a.height + z0, a.takeoff_time)
            self.wait(a.takeoff_time + a.settle)
        if self.z() < z0 + 0.5 * a.height:
            raise FlightAbort(f"take-off failed: z = {self.z():.2f} m after "
                              f"{a.takeoff_time + a.settle:g} s")

    def fly_scenario(self) -> None:
        a = self.args
        if a.scenario == "hover":
            self.rec.phase = "hold"
            t0 = self.rec.vehicle_ms()
            self.window = (t0, t0 + int(a.duration * 1000))
            self._start_progress("hover", a.duration)
            if self.streaming:
                self._stream_hold(a.duration)
            else:
                self.wait(a.duration)
            self.progress = None
            return
        lem = Lemniscate(a.period, a.loops, a.ramp, a.size)
        origin = np.array((self.home[0], self.home[1], a.height + self.home[2]))
        if not self.streaming:
            pieces, err = lem.pieces()
            say(f"lemniscate: period {lem.period:g} s, {lem.loops} loop(s), ramps "
                f"{lem.ramp:g} s, {lem.duration:g} s in {len(pieces)} pieces "
                f"(fit error {err * 1e3:.3f} mm)")
            size = self.link.upload_trajectory(pieces)
            say(f"trajectory uploaded ({size} bytes)")
        else:
            say(f"lemniscate: period {lem.period:g} s, {lem.loops} loop(s), ramps "
                f"{lem.ramp:g} s, {lem.duration:g} s, streamed at 100 Hz as "
                + ("full-state setpoints" if self.full_state else "position setpoints"))
        self.rec.phase = "trajectory"
        t0 = self.rec.vehicle_ms()
        self.window = (t0, t0 + int(lem.duration * 1000))
        self._start_progress("lemniscate", lem.duration)
        if self.streaming:
            def along(u):
                d = lem.derivatives(u * lem.duration)
                return origin + d[:3, 0], d[:3, 1], d[:3, 2]
            self._stream_segment(along, lem.duration)
        else:
            self.link.start_trajectory(1, 1.0, relative=True)
            self.wait(lem.duration)
        self.progress = None
        self.rec.phase = "hold"
        if self.streaming:
            self._stream_hold(0.5)
        else:
            self.wait(0.5)

    def land(self) -> None:
        """Land and wait until down; the motors are off afterwards. The monitor's aborts do
        not apply any more (the landing is what an abort asks for); the landing fails only by
        its own criteria: LandingFailed when it stops descending above the ground, LinkLost
        when the link goes."""
        a = self.args
        self.landing = True
        self.rec.phase = "land"
        ground = self.home[2]
        if self.streaming:
            if self.stream_sp is not None:
                here = self.stream_sp[0]
            else:
                here = np.array([float(self.rec.value(f"stateEstimate.{c}")) for c in "xyz"])
            self._stream_segment(_ramp(here, (here[0], here[1], ground), a.land_time),
                                 a.land_time)
        else:
            self.link.land(ground, a.land_time)
            self.wait(a.land_time)
        self._touch_down(ground)
        if self.streaming:
            self.link.send_stop()
        else:
            self.link.hl_stop()
        self.in_flight.clear()                 # motors off from here on
        self.rec.phase = "landed"
        if self.streaming:
            self._stream_stop_until_landed()
        else:
            self._wait_not_flying()

    def _touch_down(self, ground: float) -> None:
        """After the planned landing: until within TOUCH_M of the ground, keep lowering the
        setpoint below it at SINK_MPS (a controller without its observer sits centimetres
        high in ground effect); LandingFailed if the height stops falling (by less than 1 cm
        in the last second) while still above GROUND_M, or after TOUCH_TIMEOUT_S."""
        start = time.monotonic()
        history: List[Tuple[float, float]] = []
        sink_from = None
        while True:
            now, z = time.monotonic(), self.z()
            if z < ground + TOUCH_M:
                return
            history.append((now, z))
            history = [(t, h) for t, h in history if now - t <= 1.0]
            stalled = now - start > 1.0 and history[0][1] - z < 0.01
            if (stalled and z > ground + GROUND_M) or now - start > TOUCH_TIMEOUT_S:
                if z < ground + GROUND_M:
                    return                      # down to within 5 cm: that is landed
                raise LandingFailed(f"not descending: z = {z:.2f} m, "
                                    f"{now - start:.1f} s after the planned landing ended")
            if self.streaming:
                if sink_from is None:
                    sink_from = now
                target = ground - min(SINK_DEPTH_M, SINK_MPS * (now - sink_from))
                x, y = self.stream_sp[0][:2]
                self._send((x, y, target), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                self.wait(0.01)
            else:
                if sink_from is None and now - start > 0.5:
                    sink_from = now
                    self.link.land(ground - SINK_DEPTH_M, SINK_DEPTH_M / SINK_MPS)
                self.wait(0.02)

    def stop_motors(self) -> None:
        """Motors off now: stop the high-level commander and send the stop setpoint."""
        for _ in range(3):
            try:
                self.link.hl_stop()
                self.link.send_stop()
            except Exception:
                pass
            time.sleep(0.02)
        self.in_flight.clear()

    def disarm(self) -> None:
        try:
            self.link.arm(False)
        except Exception:
            pass

    def _wait_not_flying(self) -> None:
        """The supervisor calls the vehicle flying for 2 s after the motors stop; closing the
        link before that would leave it to the commander watchdog."""
        from .link import BIT_FLYING
        self.wait_until(lambda: not ((self.link.supervisor_bits() or 0) >> BIT_FLYING & 1),
                        4.0)

    # ---- streaming ----------------------------------------------------------------------------
    def _send(self, position, velocity, acceleration) -> None:
        if self.full_state:
            self.link.send_full_state(position, velocity, acceleration, 0.0)
        else:
            self.link.send_position(*(float(v) for v in position), 0.0)
        self.stream_sp = (np.array(position, dtype=float), np.array(velocity, dtype=float),
                          np.array(acceleration, dtype=float))
        self.sent += 1
        if self.full_state and self.sent == 20 and self.rec.value("hgdo.spKind", 0) == 3:
            # 3: the adapter flies it as unsupported (an older adapter): positions it flies
            self.full_state = False
            say("this firmware's adapter does not fly full-state setpoints (hgdo.spKind = 3): "
                "streaming position setpoints, without feed-forward")

    def _stream_segment(self, along, duration_s: float, sleep=None) -> None:
        """Stream setpoints at 100 Hz along ``along(u)`` = (position, velocity, acceleration),
        u = 0..1 over ``duration_s``."""
        sleep = sleep or self.wait
        start = time.monotonic()
        k = 0
        while True:
            u = min(1.0, k * 0.01 / duration_s) if duration_s > 0 else 1.0
            self._send(*along(u))
            if u >= 1.0:
                return
            k += 1
            sleep(max(0.0, start + k * 0.01 - time.monotonic()))

    def _stream_hold(self, duration_s: float, sleep=None) -> None:
        position = self.stream_sp[0]
        self._stream_segment(lambda u: (position, np.zeros(3), np.zeros(3)), duration_s,
                             sleep)

    def _stream_until(self, predicate, timeout_s: float) -> bool:
        """Hold the last setpoint until ``predicate()`` or the timeout."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self._stream_hold(0.05)
        return predicate()

    def _stream_stop_until_landed(self) -> None:
        from .link import BIT_FLYING
        end = time.monotonic() + 4.0
        while time.monotonic() < end:
            self.link.send_stop()
            bits = self.link.supervisor_bits()
            if not ((bits or 0) >> BIT_FLYING & 1):
                break
            self.wait(0.1)
        self.link.notify_setpoint_stop()

    # ---- the whole flight, safe on every path -------------------------------------------------
    def run(self) -> int:
        from .link import LinkError, LinkLost
        self.monitor.start()
        code = EXIT_OK
        try:
            self.arm()
            say(f"armed; taking off to {self.args.height:g} m")
            self.takeoff()
            say(f"flying: {self.args.scenario}")
            self.fly_scenario()
            say("landing")
            self.land()
            say("landed, motors off")
        except KeyboardInterrupt:
            say("interrupted (Ctrl-C): landing; press Ctrl-C again to stop the motors at once")
            code = self._safe_end(EXIT_INTERRUPTED)
        except LinkLost as exc:
            code = self._link_lost(str(exc))
        except LandingFailed as exc:
            self.stop_motors()
            say(f"landing failed ({exc}): motors stopped")
            code = EXIT_FLIGHT_ERROR
        except (FlightAbort, LinkError, Exception) as exc:   # anything: land, then report
            kind = "aborted" if isinstance(exc, FlightAbort) else "error"
            say(f"{kind}: {exc}; landing")
            code = self._safe_end(EXIT_FLIGHT_ERROR)
        finally:
            if not self.link.lost.is_set():
                self.disarm()
            self.stop_monitor.set()
        return code

    def _safe_end(self, code: int) -> int:
        from .link import LinkLost
        if not self.in_flight.is_set():
            self.stop_motors()
            say("motors off (not flying)")
            return code
        try:
            self.land()
            say("landed, motors off")
        except KeyboardInterrupt:
            self.stop_motors()
            say("second Ctrl-C: motors stopped")
            return EXIT_INTERRUPTED
        except LinkLost as exc:
            return self._link_lost(str(exc))
        except LandingFailed as exc:
            self.stop_motors()
            say(f"landing failed ({exc}): motors stopped")
        except Exception as exc:
            self.stop_motors()
            say(f"landing failed (error: {exc}): motors stopped")
        return code

    def _link_lost(self, reason: str) -> int:
        """The logs went silent: the vehicle may still hear us (only the way back lost). Land
        it blind, as commanded landings, then stop streaming: no stop setpoint and no zero
        RPYT (cflib's disconnect) that would cut the motors of a vehicle still in the air."""
        a = self.args
        say(f"link lost ({reason}): landing blind in case the Crazyflie still hears us")
        if not self.in_flight.is_set():
            self.watchdog_on.clear()
            return EXIT_LINK_LOST
        try:
            if self.streaming:
                here = self.stream_sp[0] if self.stream_sp is not None else \
                    np.array((self.home[0], self.home[1], self.home[2] + a.height))
                ground = (here[0], here[1], self.home[2])
                self._stream_segment(_ramp(here, ground, a.land_time), a.land_time,
                                     sleep=time.sleep)
                self._stream_hold(1.0, sleep=time.sleep)           # settle on the ground
            else:
                for _ in range(3):
                    self.link.land(self.home[2], a.land_time)
                    time.sleep(0.02)
                time.sleep(a.land_time + 1.0)           # the watchdog feeds go on meanwhile
        except Exception:                               # best effort: the link is gone
            pass
        self.watchdog_on.clear()
        if self.streaming:
            what = ("if it did not hear the landing, its commander watchdog levels it after "
                    "0.5 s and stops the motors 2 s after the last setpoint")
        elif self.use_watchdog:
            what = ("if it did not hear the landing, its emergency-stop watchdog stopped the "
                    "motors 1 s after the last message from hgdo-fly (it is then locked: "
                    "restart it)")
        else:
            what = ("WARNING: --no-link-watchdog was given, so if it did not hear the landing "
                    "nothing on the vehicle stops it: it flies its last high-level command and "
                    "hovers")
        say(f"landing sent; {what}")
        self.in_flight.clear()
        return EXIT_LINK_LOST


def _ramp(start, end, duration_s: float):
    """A rest-to-rest septic smoothstep from ``start`` to ``end`` over ``duration_s``:
    along(u) = (position, velocity, acceleration)."""
    start = np.asarray(start, dtype=float)
    delta = np.asarray(end, dtype=float) - start
    T = max(duration_s, 1e-9)

    def along(u):
        _, s, ds, dds = _smoothstep(u)
        return start + delta * s, delta * ds / T, delta * dds / T ** 2

    return along


# ---- post-processing ------------------------------------------------------------------------

def report(rows, window, scenario: str, uri: str, out: pathlib.Path, plot: bool) -> None:
    from ..simulation import default_run as sim
    if window is None or window[0] is None:
        say("no complete scenario window in the logs: no RMS table")
        return
    rows = [r for r in rows if r["phase"] in ("trajectory", "hold")]
    if not rows:
        say("no log rows in the scenario: no RMS table")
        return
    t_last = rows[-1]["t_ms"]
    partial = t_last < window[1] - 2 * LOG_PERIOD_MS
    flight = flight_from_rows(rows, window[0], min(window[1], t_last))
    if flight is None:
        say("too few log rows in the scenario window: no RMS table")
        return
    what = scenario
    if partial:
        what = f"{scenario}, first {(t_last - window[0]) / 1000.0:.1f} s only"
    name = "hgdo (flown)"
    table = sim.rms_table({name: flight})
    lines = table.splitlines()
    lines[0] = (f"RMS tracking error ({what} as flown on {uri}, {len(flight.t)} log rows "
                "at 100 Hz; position vs ctrltarget, angles vs level: the firmware logs no "
                "attitude command)")
    table = "\n".join(lines)
    print()
    print(table, flush=True)
    (out / "rms.txt").write_text(table + "\n")
    if plot:
        path = out / f"flight_{scenario}.png"
        sim.plot_flights({name: flight}, path)
        say(f"figure: {path}")


def log_summary(rec: Recorder) -> str:
    rows = rec.rows
    if len(rows) < 2:
        return f"log: {len(rows)} rows"
    t = np.array([r["t_ms"] for r in rows], dtype=float)
    span = (t[-1] - t[0]) / 1000.0
    gaps = int(np.sum(np.diff(t) > 1.5 * LOG_PERIOD_MS))
    return (f"log: {len(rows)} rows over {span:.1f} s of vehicle time "
            f"({(len(rows) - 1) / span if span > 0 else 0:.1f} Hz), {gaps} gaps; packets per "
            f"block {rec.counts}; {rec.path}")


# ---- command line ---------------------------------------------------------------------------

def _common_link_args(ap: argparse.ArgumentParser) -> None:
    from .link import default_uri
    ap.add_argument("--uri", default=None,
                    help=f"Crazyflie URI (default $CFLIB_URI, else {default_uri()}); "
                         "udp://127.0.0.1:PORT for hgdo-sitl")
    ap.add_argument("--connect-timeout", type=float, default=10.0,
                    help="seconds to wait for the connection and the TOCs (default 10)")
    ap.add_argument("--cache", default=str(pathlib.Path.home() / ".cache" / "hgdo-fly"),
                    help="cflib TOC cache folder (default ~/.cache/hgdo-fly; '' = none)")


def build_fly_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Fly the hgdo controller on a Crazyflie or on hgdo-sitl, log it at "
                    "100 Hz and print its RMS table. 'hgdo-fly params --help' for the "
                    "parameter commands.",
        epilog="Dry run first: python -m hgdo.sitl --port 19850 & then "
               "hgdo-fly --uri udp://127.0.0.1:19850")
    _common_link_args(ap)
    ap.add_argument("--preset", choices=sorted(PRESETS), default=None,
                    help="write hgdo.preset first (reloads every tunable)")
    ap.add_argument("--params", type=pathlib.Path, action="append", default=[],
                    metavar="FILE", help="YAML or JSON file of parameter values (repeatable)")
    ap.add_argument("--set", type=parse_set, action="append", default=[], metavar="NAME=VALUE",
                    help="one parameter write, e.g. --set eps1=0.04 (group hgdo unless given)")
    ap.add_argument("--allow-paper-preset", action="store_true",
                    help="fly the paper preset on a vehicle anyway (it is unstable at motor "
                         "lags of 65 ms and more; the Crazyflie's are about that)")
    ap.add_argument("--scenario", choices=("lemniscate", "hover"), default="lemniscate",
                    help="what to fly (default lemniscate)")
    ap.add_argument("--commander", choices=("stream", "onboard"), default="stream",
                    help="stream: full-state setpoints (position, velocity, acceleration) "
                         "from here at 100 Hz, and a lost link stops the vehicle through its "
                         "commander watchdog (default); onboard: the trajectory uploaded to "
                         "the high-level commander, a lost link stopped by the emergency-stop "
                         "watchdog, which then locks the vehicle until restarted")
    ap.add_argument("--height", type=float, default=0.5,
                    help="flight height above the take-off point [m] (0.5)")
    ap.add_argument("--size", type=float, default=0.5,
                    help="lemniscate half-width A: x = A sin(phi), y = A sin(2 phi) [m] (0.5)")
    ap.add_argument("--period", type=float, default=40.0,
                    help="lemniscate period at full speed [s] (default 40, the paper's)")
    ap.add_argument("--loops", type=int, default=1, help="lemniscate loops (default 1)")
    ap.add_argument("--ramp", type=float, default=None,
                    help="lemniscate speed ramp at each end [s] (default min(2, period/4))")
    ap.add_argument("--duration", type=float, default=10.0, help="hover hold time [s] (10)")
    ap.add_argument("--takeoff-time", type=float, default=2.0, help="take-off time [s] (2)")
    ap.add_argument("--settle", type=float, default=1.0, help="hover after take-off [s] (1)")
    ap.add_argument("--land-time", type=float, default=2.0, help="landing time [s] (2)")
    ap.add_argument("--estimator-timeout", type=float, default=10.0,
                    help="longest wait for the position estimate to settle after the Kalman "
                         "filter's reset [s] (10)")
    room = ap.add_argument_group(
        "room limits", "what a flight may ask for; raise them explicitly for a larger space")
    room.add_argument("--max-height", type=float, default=ROOM_LIMITS["height"],
                      help=f"highest --height [m] ({ROOM_LIMITS['height']:g})")
    room.add_argument("--max-speed", type=float, default=ROOM_LIMITS["speed"],
                      help=f"fastest setpoint speed [m/s] ({ROOM_LIMITS['speed']:g})")
    room.add_argument("--max-size", type=float, default=ROOM_LIMITS["size"],
                      help=f"largest --size [m] ({ROOM_LIMITS['size']:g})")
    ap.add_argument("--max-error", type=float, default=0.5,
                    help="land if the position is this far from the setpoint for 0.3 s [m]")
    ap.add_argument("--min-vbat", type=float, default=3.6,
                    help="do not take off below this battery voltage [V] (3.6)")
    ap.add_argument("--link-timeout", type=float, default=0.5,
                    help="declare the link lost after this long without log data [s] (0.5)")
    ap.add_argument("--no-link-watchdog", action="store_true",
                    help="--commander onboard: do not feed the emergency-stop watchdog (the "
                         "vehicle is not locked afterwards, but a lost link leaves it flying "
                         "its last high-level command)")
    ap.add_argument("--out", type=pathlib.Path, default=None,
                    help="output folder (default results/fly-YYYYmmdd-HHMMSS)")
    ap.add_argument("--no-plot", action="store_true", help="no figure")
    return ap


def _connect(args):
    from .link import CrazyflieLink, quiet_cflib_logging
    quiet_cflib_logging()
    link = CrazyflieLink(args.uri, args.cache or None)
    say(f"connecting to {link.uri} (timeout {args.connect_timeout:g} s)")
    t0 = time.monotonic()
    link.connect(args.connect_timeout)
    say(f"connected in {time.monotonic() - t0:.1f} s (CRTP protocol {link.protocol_version})")
    return link


def _validate_fly_args(ap, args) -> None:
    for name in ("height", "size", "period", "takeoff_time", "land_time", "duration",
                 "max_error", "link_timeout", "connect_timeout", "estimator_timeout",
                 "max_height", "max_speed", "max_size"):
        value = getattr(args, name)
        if not (value > 0 and math.isfinite(value)):
            ap.error(f"--{name.replace('_', '-')} must be a positive number, got {value}")
    if not (args.settle >= 0 and math.isfinite(args.settle)):
        ap.error("--settle must be >= 0")
    for name, limit in (("height", "max_height"), ("size", "max_size")):
        if getattr(args, name) > getattr(args, limit):
            ap.error(f"--{name} {getattr(args, name):g} m is above the room limit "
                     f"--{limit.replace('_', '-')} {getattr(args, limit):g} m (raise it "
                     "explicitly for a larger space)")
    speeds = {"take-off": 1.875 * args.height / args.takeoff_time,    # septic smoothstep peak
              "landing": 1.875 * args.height / args.land_time}
    if args.scenario == "lemniscate":
        try:
            lem = Lemniscate(args.period, args.loops, args.ramp, args.size)
            pieces, err = lem.pieces()
        except ValueError as exc:
            ap.error(str(exc))
        if args.commander == "onboard" and err > 1e-3:
            ap.error(f"the lemniscate does not fit the 31-piece trajectory memory to 1 mm "
                     f"(error {err * 1e3:.1f} mm): fewer --loops or a longer --period")
        speeds["lemniscate"] = max(float(np.linalg.norm(lem.derivatives(t)[:3, 1]))
                                   for t in np.linspace(0.0, lem.duration, 2001))
    for what, speed in speeds.items():
        if speed > args.max_speed:
            ap.error(f"the {what} reaches {speed:.2f} m/s, above the room limit --max-speed "
                     f"{args.max_speed:g} m/s (slower: a longer --period or --takeoff-time/"
                     "--land-time, or raise --max-speed explicitly)")
    from ..cli.common import check_out_folder
    check_out_folder(ap, args.out or pathlib.Path("results"))


def _refuse_paper_preset(link, writes, allowed: bool) -> None:
    """The paper preset is unstable at the motor lags of a real Crazyflie (65 ms and more):
    it flies on a vehicle only with --allow-paper-preset."""
    from .link import LinkError
    chosen = dict(writes).get("hgdo.preset")
    if chosen is None:
        chosen = int(float(link.read_param("hgdo.preset")))
    if int(chosen) == PRESETS["paper"] and not allowed:
        raise LinkError("refusing to fly the paper preset: it is unstable at motor lags of "
                        "65 ms and more (a Crazyflie's); use --preset crazyflie, or "
                        "--allow-paper-preset if you mean it")


def fly_main(argv: Sequence[str]) -> int:
    ap = build_fly_parser()
    args = ap.parse_args(argv)
    _validate_fly_args(ap, args)
    try:
        writes = collect_writes(args.preset, args.params, args.set)
    except (OSError, ValueError) as exc:      # a file's mistake: one line, no usage block
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_NOT_FLOWN
    out = args.out or pathlib.Path("results") / datetime.datetime.now().strftime(
        "fly-%Y%m%d-%H%M%S")
    from .link import LinkError, LinkLost, ParamError
    link = None
    rec = None
    flyer = None
    code = EXIT_NOT_FLOWN
    try:
        link = _connect(args)
        check_firmware(link)
        writes = check_writes(link, writes)       # all or nothing: checked before any write
        _refuse_paper_preset(link, writes, args.allow_paper_preset)
        for name, value in writes:
            back = write_and_verify(link, name, value)
            say(f"{name} = {format_param(name, back)}")
        write_and_verify(link, "stabilizer.controller", 6)
        say("stabilizer.controller = 6 (hgdo, out of tree)")
        rec = Recorder()
        link.start_logging(LOG_BLOCKS, LOG_PERIOD_MS, rec.on_data)
        flyer = Flyer(args, link, rec)
        flyer.preflight()
        # accepted: from here on there are results (a refused flight leaves no folder)
        out.mkdir(parents=True, exist_ok=True)
        params = {n: link.read_param(n) for n in link.param_names("hgdo")}
        (out / "params.json").write_text(json.dumps(params, indent=1) + "\n")
        rec.open(out / "flight.csv")
        say(f"logging {len(rec.names)} variables in {len(LOG_BLOCKS)} blocks every "
            f"{LOG_PERIOD_MS} ms to {rec.path}")
        code = flyer.run()
    except KeyboardInterrupt:
        say("interrupted before take-off: nothing was armed")
        code = EXIT_INTERRUPTED
    except ParamError as exc:
        say(f"parameter {exc}; not flying")
        code = EXIT_NOT_FLOWN
    except LinkLost as exc:
        say(f"link lost before take-off ({exc}); nothing was armed")
        code = EXIT_LINK_LOST
    except LinkError as exc:
        say(f"{exc}")
        code = EXIT_NOT_FLOWN
    finally:
        if link is not None and link.cf is not None:
            if link.lost.is_set():
                link.close()
            else:
                bits = None
                flown = flyer is not None and flyer.armed
                try:
                    bits = link.supervisor_bits() if flown else None
                except Exception:
                    pass
                link.close()
                if bits is not None:
                    say(f"supervisor at disconnect: {link.describe_bits(bits)}")
                    if bits >> 1 & 1 and bits >> 2 & 1:
                        say("(disarmed, but this firmware arms itself again: the stock build "
                            "auto-arms; the motors stay off until a setpoint asks for thrust)")
                if flyer is not None and flyer.watchdog_on.is_set():
                    say("note: the emergency-stop watchdog was fed during the flight, so the "
                        "Crazyflie locks itself 1 s after this disconnect (motors are off); "
                        "restart it before the next flight")
        if rec is not None:
            rec.close()
    if rec is not None and rec.rows and rec.path is not None:
        say(log_summary(rec))
        if code in (EXIT_OK, EXIT_INTERRUPTED, EXIT_FLIGHT_ERROR, EXIT_LINK_LOST) and flyer:
            try:
                report(rec.rows, flyer.window, args.scenario, link.uri, out,
                       not args.no_plot)
            except Exception as exc:          # the flight is over; a plot must not hide it
                say(f"report failed: {exc}")
    return code


# ---- hgdo-fly params -----------------------------------------------------------------------

def build_params_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"{PROG} params",
                                 description="List, read, write and store hgdo parameters.")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="every parameter of a group with its value")
    _common_link_args(p)
    p.add_argument("--group", default="hgdo")
    p = sub.add_parser("get", help="read parameters from the Crazyflie")
    _common_link_args(p)
    p.add_argument("names", nargs="+")
    p = sub.add_parser("set", help="write parameters and read them back")
    _common_link_args(p)
    p.add_argument("assignments", nargs="*", type=parse_set, metavar="NAME=VALUE")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None)
    p.add_argument("--file", type=pathlib.Path, action="append", default=[])
    p.add_argument("--store", action="store_true", help="also store them persistently")
    for command, text in (("store", "store the current values persistently (EEPROM)"),
                          ("clear", "remove stored values (back to the defaults at boot)"),
                          ("state", "stored value and default of persistent parameters")):
        p = sub.add_parser(command, help=text)
        _common_link_args(p)
        p.add_argument("names", nargs="*", help="default: every hgdo parameter")
    return ap


def params_main(argv: Sequence[str]) -> int:
    ap = build_params_parser()
    args = ap.parse_args(argv)
    writes = []
    if args.command == "set":
        try:
            writes = collect_writes(args.preset, args.file, args.assignments)
        except (OSError, ValueError) as exc:
            print(f"{PROG} params: error: {exc}", file=sys.stderr)
            return EXIT_NOT_FLOWN
        if not writes:
            ap.error("nothing to set: give NAME=VALUE, --preset or --file")
    link = None
    from .link import LinkError
    try:
        link = _connect(args)
        check_firmware(link)
        if args.command == "list":
            names = link.param_names(args.group)
            if not names:
                raise LinkError(f"no parameter group {args.group!r}")
            print(f"{'name':<24s} {'value':<22s} {'type':<9s} {'access':<6s} persistent")
            for n in names:
                info = link.param_info(n)
                print(f"{n:<24s} {format_param(n, link.cached_value(n)):<22s} "
                      f"{info['type']:<9s} {'RO' if info['read_only'] else 'RW':<6s} "
                      f"{'yes' if info['persistent'] else 'no'}")
        elif args.command == "get":
            for n in args.names:
                print(f"{_qualify(n)} = {format_param(_qualify(n), link.read_param(_qualify(n)))}")
        elif args.command == "set":
            writes = check_writes(link, writes)    # all or nothing
            for name, value in writes:
                print(f"{name} = {format_param(name, write_and_verify(link, name, value))}")
            if args.store:
                for name, _ in writes:
                    ok = link.persistent_store(name)
                    print(f"{name}: {'stored' if ok else 'NOT stored'}")
        else:
            names = [_qualify(n) for n in args.names] or link.param_names("hgdo")
            failed = 0
            for n in names:
                if args.command == "store":
                    ok = link.persistent_store(n)
                    failed += not ok
                    print(f"{n}: {'stored' if ok else 'NOT stored'}")
                elif args.command == "clear":
                    ok = link.persistent_clear(n)
                    print(f"{n}: {'cleared' if ok else 'nothing stored'}")
                else:
                    state = link.persistent_state(n)
                    if state is None:
                        print(f"{n}: no state")
                    else:
                        stored, default, value = state
                        shown = format_param(n, value) if stored else ""
                        print(f"{n}: {'stored ' + shown if stored else 'not stored'} "
                              f"(default at boot {format_param(n, default)})")
            if failed:
                return EXIT_FLIGHT_ERROR
        return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except LinkError as exc:
        say(str(exc))
        return EXIT_NOT_FLOWN
    finally:
        if link is not None:
            link.close()


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)

    def on_term(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, on_term)
        # Ctrl-C must land even when started from a shell that ignores SIGINT for background
        # jobs (Python then keeps it ignored)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        from . import link  # noqa: F401  (a clear message if cflib is missing)
    except ImportError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_NOT_FLOWN
    if argv and argv[0] == "params":
        return params_main(argv[1:])
    return fly_main(argv)


if __name__ == "__main__":
    sys.exit(main())
