"""The flight's logs: the 100 Hz recorder, the flight window as an ``hgdo.sim.Flight``,
the report (RMS table and figure, as hgdo-sim) and the log summary."""
from __future__ import annotations

import csv
import pathlib
import threading
import time
from typing import Dict, List, Optional, Sequence

import numpy as np

from .common import LOG_BLOCKS, LOG_PERIOD_MS, say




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
    from ...simulation.closed_loop import Flight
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




# ---- post-processing ------------------------------------------------------------------------

def report(rows, window, scenario: str, uri: str, out: pathlib.Path, plot: bool) -> None:
    from ...simulation import default_run as sim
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
