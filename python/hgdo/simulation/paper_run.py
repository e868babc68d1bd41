"""The paper reproduction's flights: the paper's hardware tables, one flight in a worker
(``FlightSummary``), the whole run on a process pool (``PaperRun``, ``run``)."""
from __future__ import annotations

import concurrent.futures as cf
import functools
import multiprocessing
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import scenarios as sc
from .fastsim import DT



# ---- the paper's hardware tables (RMS, m and rad; rows x, y, z, psi, phi, theta) -------------

PAPER_COLUMNS = ("eps 0.01", "eps 0.04", "eps 0.08", "Ref.[10]", "SMC")
PAPER_TABLES = {
    2: {"title": "Table 2: lemniscate (fan near the path), hardware",
        "x": (0.022, 0.035, 0.056, 0.060, 0.111), "y": (0.044, 0.070, 0.119, 0.128, 0.242),
        "z": (0.037, 0.050, 0.064, 0.072, 0.018), "psi": (0.021, 0.032, 0.041, 0.044, 0.054),
        "phi": (0.008, 0.010, 0.013, 0.019, 0.041),
        "theta": (0.006, 0.008, 0.009, 0.012, 0.018)},
    3: {"title": "Table 3: ground effect (lemniscate at 10 cm), hardware",
        "x": (0.028, 0.033, 0.036, 0.037, 0.042), "y": (0.037, 0.041, 0.043, 0.042, 0.044),
        "z": (0.012, 0.013, 0.014, 0.013, 0.014), "psi": (0.026, 0.030, 0.031, 0.031, 0.044),
        "phi": (0.016, 0.020, 0.023, 0.024, 0.028),
        "theta": (0.007, 0.010, 0.012, 0.013, 0.016)},
    4: {"title": "Table 4: hover at [0.5, 0.5, 0.5] next to a fan, hardware",
        "x": (0.042, 0.044, 0.055, 0.044, 0.065), "y": (0.043, 0.044, 0.055, 0.043, 0.064),
        "z": (0.045, 0.045, 0.054, 0.060, 0.065), "psi": (0.023, 0.033, 0.036, 0.054, 0.069),
        "phi": (0.008, 0.018, 0.021, 0.024, 0.027),
        "theta": (0.010, 0.016, 0.019, 0.022, 0.026)},
}
# which simulated controller stands in each paper column
PAPER_COLUMN_OF = {"hgdo_0.01": 0, "hgdo_0.04": 1, "hgdo_0.08": 2, "eso": 3, "smc": 4}
ROWS = ("x", "y", "z", "psi", "phi", "theta")
SHORT = {"hgdo_0.01": "HGDO.01", "hgdo_0.04": "HGDO.04", "hgdo_0.08": "HGDO.08",
         "eso": "ESO*", "smc": "SMC", "ude": "UDE", "ude_paper": "UDE-p"}


# ---- one flight in a worker --------------------------------------------------------------------

@dataclass
class FlightSummary:
    """What a worker sends back: the numbers, and decimated time series for the figures."""

    scenario: str
    controller: str
    label: str
    seed: int
    duration_s: float
    rms: dict                       # whole flight
    rms_after: dict                 # after the transient window (t >= after_s)
    after_s: float
    estimation: dict                # RMS of dhat - d_true (d1 m/s^2, d2 rad/s^2)
    diverged: bool
    ticks_flown: int
    wall_s: float                   # the C loop
    series: dict = field(repr=False, default_factory=dict)   # 100 Hz
    head: dict = field(repr=False, default_factory=dict)     # first 2 s at 1 kHz


SERIES = ("position", "setpoint_position", "eta", "eta_cmd", "dhat1", "d1_true", "dhat2",
          "d2_true", "velocity", "thrust", "wind")


def _estimation_errors(f, sel_first, sel_after) -> dict:
    out = {}
    for name, est, true in (("d1", f.dhat1, f.d1_true), ("d2", f.dhat2, f.d2_true)):
        err = est - true
        for key, sel in (("all", slice(None)), ("first_1s", sel_first), ("after", sel_after)):
            out[f"{name}_{key}"] = [float(v) for v in np.sqrt(np.nanmean(err[sel] ** 2, axis=0))]
        out[f"{name}_peak_first_1s"] = float(np.nanmax(np.abs(est[sel_first])))
    return out


def _lumped_d1(f, mass_ctrl: float, gravity: float = 9.81) -> np.ndarray:
    """The disturbance in the controller's own model, x2' + g - b(eta) T_app/m_ctrl: what the
    observer should estimate when the plant differs from the model (mismatch figure)."""
    acc = np.gradient(f.velocity, DT, axis=0)
    phi, th, psi = f.eta[:, 0], f.eta[:, 1], f.eta[:, 2]
    b = np.stack([np.cos(phi) * np.sin(th) * np.cos(psi) + np.sin(phi) * np.sin(psi),
                  np.cos(phi) * np.sin(th) * np.sin(psi) - np.sin(phi) * np.cos(psi),
                  np.cos(phi) * np.cos(th)], axis=1)
    return acc + np.array([0.0, 0.0, gravity]) - b * (f.thrust[:, None] / mass_ctrl)


@functools.lru_cache(maxsize=2)
def _env(scn: sc.Scenario, n: int, seed: int) -> dict:
    return sc.inputs(scn, n, seed)


def fly_job(job) -> FlightSummary:
    """Worker: fly (scenario, controller index, duration, seed); summarise."""
    scn, index, duration, seed = job
    ctrl = scn.controllers[index]
    n = int(round(duration / DT))
    f = sc.fly(scn, ctrl, duration, seed, env=_env(scn, n, seed))
    return summarise(scn, ctrl, f, seed, duration)


def summarise(scn: sc.Scenario, ctrl: sc.ControllerSpec, f, seed: int,
              duration: float) -> FlightSummary:
    """The numbers of one flight, and its time series decimated for the figures."""
    after_s = min(10.0, 0.5 * duration)
    sel_first = f.t <= 1.0
    sel_after = f.t >= after_s
    series = {name: getattr(f, name)[9::10].astype(np.float32) for name in SERIES}
    series["t"] = f.t[9::10]
    head = {"t": f.t[:2000], "dhat1": f.dhat1[:2000].astype(np.float32),
            "d1_true": f.d1_true[:2000].astype(np.float32)}
    if scn.name == "mismatch":
        from ..controller.params import Params
        series["d1_lumped"] = _lumped_d1(f, Params.preset(scn.preset).mass_kg)[9::10] \
            .astype(np.float32)
    return FlightSummary(
        scenario=scn.name, controller=ctrl.name, label=ctrl.label, seed=seed,
        duration_s=duration, rms=sc.rms(f), rms_after=sc.rms(f, after_s), after_s=after_s,
        estimation=_estimation_errors(f, sel_first, sel_after) if not f.diverged else {},
        diverged=f.diverged, ticks_flown=f.ticks_flown, wall_s=f.wall_s, series=series,
        head=head)


# ---- the whole reproduction ------------------------------------------------------------------

@dataclass
class PaperRun:
    scenarios: List[sc.Scenario]
    flights: Dict[Tuple[str, str], FlightSummary]
    wall_s: float
    jobs: int
    duration_s: Optional[float]

    def get(self, scenario: str, controller: str) -> Optional[FlightSummary]:
        return self.flights.get((scenario, controller))

    def of(self, scn: sc.Scenario) -> List[FlightSummary]:
        return [self.flights[(scn.name, c.name)] for c in scn.controllers
                if (scn.name, c.name) in self.flights]


class Progress:
    """A one-line progress bar on a stream (a bar on a terminal, a few lines otherwise)."""

    def __init__(self, total: int, stream=None, enabled: bool = True):
        stream = sys.stderr if stream is None else stream
        self.total, self.done, self.stream, self.enabled = total, 0, stream, enabled
        self.t0 = time.perf_counter()
        self.tty = enabled and hasattr(stream, "isatty") and stream.isatty()
        self._last_decile = -1

    def step(self, what: str = "") -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / self.total
        elapsed = time.perf_counter() - self.t0
        if self.tty:
            width = 30
            bar = "#" * int(width * frac) + "." * (width - int(width * frac))
            self.stream.write(f"\r[{bar}] {self.done}/{self.total} flights {elapsed:5.1f} s "
                              f"{what[:40]:<40s}")
            if self.done == self.total:
                self.stream.write("\n")
        elif int(frac * 10) != self._last_decile or self.done == self.total:
            self._last_decile = int(frac * 10)
            self.stream.write(f"  {self.done}/{self.total} flights ({100 * frac:3.0f} %), "
                              f"{elapsed:.1f} s\n")
        self.stream.flush()


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent (which ends them): no traceback from each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(jobs: int):
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_ignore_sigint)


def _end_now(pool) -> None:
    """Ctrl-C: drop the queued flights and end the running ones at once (shutdown alone
    waits for every flight in progress)."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(1.0)


def run(scenario_list: Optional[Sequence[sc.Scenario]] = None, jobs: Optional[int] = None,
        duration_s: Optional[float] = None, seed: Optional[int] = None,
        progress: bool = True, progress_stream=None) -> PaperRun:
    """Fly every (scenario, controller) pair on ``jobs`` worker processes (default: the CPUs
    this process may use, at most 8); ``duration_s``/``seed`` override every scenario's."""
    scns = list(sc.SCENARIO_LIST if scenario_list is None else scenario_list)
    if jobs is None:
        jobs = max(1, min(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                          else (os.cpu_count() or 1), 8))
    work = []
    for scn in scns:
        d = scn.duration_s if duration_s is None else duration_s
        s = scn.seed if seed is None else seed
        work += [(scn, i, d, s) for i in range(len(scn.controllers))]
    bar = Progress(len(work), progress_stream, progress)
    t0 = time.perf_counter()
    flights = {}
    if jobs <= 1:
        for job in work:
            fs = fly_job(job)
            flights[(fs.scenario, fs.controller)] = fs
            bar.step(f"{fs.scenario} / {fs.label}")
    else:
        pool = _pool(jobs)
        try:
            futures = [pool.submit(fly_job, job) for job in work]
            for fut in cf.as_completed(futures):
                fs = fut.result()
                flights[(fs.scenario, fs.controller)] = fs
                bar.step(f"{fs.scenario} / {fs.label}")
        except BaseException:
            _end_now(pool)
            raise
        pool.shutdown(wait=True)
    return PaperRun(scns, flights, time.perf_counter() - t0, jobs, duration_s)
