"""The paper's experiments reproduced in simulation (``hgdo-sim paper``).

Every scenario of :mod:`hgdo.scenarios` is flown with each of its controllers through the
firmware adapter (controllerOutOfTree at 1 kHz, the C loop of :mod:`hgdo.fastsim`), flights
spread over worker processes (the adapter is one instance per process). Outputs, in
``out_dir``:

- ``tables.txt`` / ``tables.md``: per-scenario RMS tables (x, y, z [m]; psi, phi, theta [rad]
  against the command and against zero), the paper's hardware Tables 2-4 beside the
  scenarios that mirror them, and the paper's claims checked against the numbers;
- ``rms.csv`` (every number, long format) and ``results.json`` (the same plus the scenario
  definitions, seeds and wall times);
- PNG figures in the paper's kinds: disturbance estimate vs truth for the eps sweep and the
  baselines (sinusoid, Dryden, noise), the trajectory in 3D and from the top, position and
  attitude tracking, tracking error, the lab analogues, and the plant-mismatch case.
"""
from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import functools
import json
import math
import multiprocessing
import os
import pathlib
import platform
import shutil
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


# ---- tables ------------------------------------------------------------------------------------

def _metric(rms: dict, row: str, against: str) -> float:
    return rms[row] if row in ("x", "y", "z") else rms[f"{row}_{against}"]


def _fmt(v: float, width: int = 8) -> str:
    if v is None:
        return " " * width
    if not math.isfinite(v):
        return f"{'div.':>{width}s}"
    return f"{v:{width}.4f}" if v < 10 else f"{v:{width}.1f}"


def table_rows(run_: PaperRun, scn: sc.Scenario) -> List[dict]:
    """Rows of one scenario's table: metric, against, sim values per controller, paper values."""
    flights = run_.of(scn)
    paper = PAPER_TABLES.get(scn.paper_table)
    rows = []
    for against in ("cmd", "zero"):
        for row in ROWS:
            if against == "zero" and row in ("x", "y", "z"):
                continue
            sim = [_metric(f.rms, row, against) for f in flights]
            pap = list(paper[row]) if paper and (row in ("x", "y", "z") or against == "zero") \
                else None
            name = row if row in ("x", "y", "z") else f"{row} vs {'cmd' if against == 'cmd' else '0'}"
            rows.append({"metric": name, "row": row, "against": against, "sim": sim,
                         "paper": pap})
    return rows


def format_table(run_: PaperRun, scn: sc.Scenario) -> str:
    flights = run_.of(scn)
    paper = PAPER_TABLES.get(scn.paper_table)
    cols = [SHORT.get(f.controller, f.controller[:8]) for f in flights]
    head = f"{'RMS [m, rad]':<14s}" + "".join(f"{c:>9s}" for c in cols)
    if paper:
        head += "  ||" + "".join(f"{c.replace('eps ', ''):>9s}" for c in PAPER_COLUMNS)
    lines = [f"== {scn.name}: {scn.title}"]
    if paper:
        lines.append(f"   beside it (after ||): the paper's {paper['title']}")
    lines += [head, "-" * len(head)]
    for r in table_rows(run_, scn):
        line = f"{r['metric']:<14s}" + "".join(f" {_fmt(v)}" for v in r["sim"])
        if paper:
            line += "  ||" + ("".join(f" {_fmt(v)}" for v in r["paper"]) if r["paper"] else "")
        lines.append(line)
    legend = ", ".join(f"{SHORT.get(f.controller, f.controller)} = {f.label}" for f in flights)
    lines.append(f"   {legend}; whole flight of {flights[0].duration_s:g} s, seed "
                 f"{flights[0].seed}" if flights else "")
    return "\n".join(lines)


def format_noise_table(run_: PaperRun) -> str:
    """The noise sweep: one block per level, position RMS [m] per controller."""
    group = [s for s in run_.scenarios if s.group == "noise"]
    if not group:
        return ""
    base = next((s for s in run_.scenarios if s.name == "sinusoid"), None)
    levels = ([base] if base else []) + group
    ctrls = group[0].controllers
    head = f"{'noise level':<22s}{'':4s}" + "".join(
        f"{SHORT.get(c.name, c.name[:8]):>9s}" for c in ctrls)
    lines = ["== noise sweep: lemniscate with the sinusoidal disturbance, position RMS [m] and "
             "phi vs cmd [rad]", head, "-" * len(head)]
    for s in levels:
        label = "none" if s is base else s.name.replace("noise_", "")
        for row, against in (("x", ""), ("y", ""), ("z", ""), ("phi", "cmd")):
            vals = []
            for c in ctrls:
                f = run_.get(s.name, c.name)
                vals.append(_metric(f.rms, row, against or "cmd") if f else float("nan"))
            name = label if row == "x" else ""
            metric = row if row != "phi" else "phi cmd"
            lines.append(f"{name:<22s}{metric:<8s}" + "".join(f" {_fmt(v)}" for v in vals))
    lines.append("   paper levels: 'noise power' P read as variance on every measured state "
                 "(sigma = sqrt(P)); crazyflie: 1 mm, 7 mm/s, 4 mrad, 4 mrad/s; div. = left "
                 "1 km (crashed)")
    return "\n".join(lines)


def markdown_table(run_: PaperRun, scn: sc.Scenario) -> str:
    flights = run_.of(scn)
    paper = PAPER_TABLES.get(scn.paper_table)
    cols = [f.label.replace(" (Ref. [10] stand-in)", "*") for f in flights]
    head = ["RMS"] + cols + ([f"paper {c}" for c in PAPER_COLUMNS] if paper else [])
    out = [f"**{scn.name}**: {scn.title}" + (f" (beside: the paper's {paper['title']})"
                                               if paper else ""), "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table_rows(run_, scn):
        cells = [r["metric"]] + [_fmt(v, 0).strip() for v in r["sim"]]
        if paper:
            cells += ([f"{v:.3f}" for v in r["paper"]] if r["paper"] else [""] * 5)
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def markdown_side_by_side(run_: PaperRun, names: Sequence[str]) -> str:
    """One compact table for the variants of a lab scenario (e.g. lab and ideal sensing):
    each cell "simulated (paper)", the paper's five columns, angles against zero as the
    paper's targets are zero."""
    scns = [s for s in run_.scenarios if s.name in names]
    if not scns or not scns[0].paper_table:
        return ""
    paper = PAPER_TABLES[scns[0].paper_table]
    head = ["RMS [m, rad]"] + [f"{c}: sim (paper)" for c in
                               ("HGDO eps 0.01", "HGDO eps 0.04", "HGDO eps 0.08",
                                "ESO* (Ref. [10])", "SMC only")]
    out = [f"**{paper['title'].replace(', hardware', '')}**: simulated beside the paper's "
           f"hardware values", ""]
    for scn in scns:
        sensing = "lab sensing" if scn.noise is not None else "ideal sensing"
        out += [f"*{scn.name}* ({sensing})", "", "| " + " | ".join(head) + " |",
                "|" + "---|" * len(head)]
        for row in ROWS:
            cells = [row if row in ("x", "y", "z") else f"{row} vs 0"]
            for key, col in PAPER_COLUMN_OF.items():
                fs = run_.get(scn.name, key)
                v = float("nan") if fs is None else _metric(fs.rms, row, "zero")
                cells.append(f"{_fmt(v, 0).strip()} ({paper[row][col]:.3f})")
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out).rstrip()


def markdown_noise_table(run_: PaperRun) -> str:
    group = [s for s in run_.scenarios if s.group == "noise"]
    if not group:
        return ""
    base = next((s for s in run_.scenarios if s.name == "sinusoid"), None)
    ctrls = group[0].controllers
    head = ["noise", "RMS"] + [c.label.replace(" (Ref. [10] stand-in)", "*") for c in ctrls]
    out = ["**noise sweep**: lemniscate, sinusoidal disturbance", "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in ([base] if base else []) + group:
        label = "none" if s is base else s.name.replace("noise_", "")
        for row in ("x", "y", "z", "phi"):
            vals = []
            for c in ctrls:
                f = run_.get(s.name, c.name)
                vals.append(_fmt(_metric(f.rms, row, "cmd"), 0).strip() if f else "")
            out.append("| " + " | ".join([label if row == "x" else "",
                                          row if row != "phi" else "phi vs cmd"] + vals) + " |")
    return "\n".join(out)


# ---- the paper's claims, checked -----------------------------------------------------------

def _pos(fs: Optional[FlightSummary]) -> Optional[np.ndarray]:
    return None if fs is None else np.array([fs.rms["x"], fs.rms["y"], fs.rms["z"]])


def _norm3(fs: FlightSummary) -> float:
    """3D position RMS, sqrt(mean |x_d - x|^2) [m] (inf for a crashed flight)."""
    v = float(np.sqrt(np.sum(_pos(fs) ** 2)))
    return v if math.isfinite(v) else float("inf")


def claims(run_: PaperRun) -> List[dict]:
    """The paper's claims that simulation can test, each with a verdict and the numbers."""
    out = []
    g = run_.get

    def add(cid, claim, source, holds, evidence):
        out.append({"id": cid, "claim": claim, "source": source,
                    "verdict": "holds" if holds else "does not hold", "evidence": evidence})

    def fmt3(v):
        return "[" + ", ".join(f"{1e3 * x:.1f}" for x in v) + "] mm"

    for name in ("sinusoid", "dryden"):
        fl = [g(name, c) for c in ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08", "smc")]
        if all(fl) and not any(f.diverged for f in fl):
            p = [_pos(f) for f in fl]
            ok = all(np.all(p[i] <= p[i + 1] * (1 + 1e-9)) for i in range(2)) and \
                np.all(p[2] < p[3])
            add(f"order_{name}", "position RMS ordered eps 0.01 <= 0.04 <= 0.08 < SMC only "
                "(no noise)", f"SPEC 9, simulation section ({name})", ok,
                "; ".join(f"{lab} {fmt3(v)}" for lab, v in
                          zip(("0.01", "0.04", "0.08", "SMC"), p)))
            est = [fl[i].estimation["d1_after"][0] for i in range(3)]
            add(f"estimate_{name}", "the smaller eps, the better the disturbance estimate",
                f"Fig. SimSin/SimDryden ({name})", est[0] <= est[1] <= est[2],
                "RMS(dhat1_x - d1_x) after the transient: " +
                ", ".join(f"eps {e}: {v:.4f} m/s^2" for e, v in zip((0.01, 0.04, 0.08), est)))
    a, b = g("sinusoid", "ude"), g("sinusoid", "hgdo_0.01")
    if a and b:
        diff = max(abs(a.rms[k] - b.rms[k]) for k in a.rms)
        add("ude_equals_hgdo", "UDE (consistent start, tau = eps) equals the HGDO",
            "SPEC 3/8", diff < 1e-6, f"largest RMS difference {diff:.2e}")
    a, b, c = g("sinusoid", "ude_paper"), g("sinusoid", "hgdo_0.01"), g("sinusoid", "ude")
    if a and b and c:
        pa, pb = a.estimation["d1_peak_first_1s"], b.estimation["d1_peak_first_1s"]
        after = abs(a.estimation["d1_after"][0] - c.estimation["d1_after"][0])
        add("ude_overshoot", "UDE shows a large overshoot at the start; after it, its accuracy "
            "equals the HGDO with eps = 0.01", "simulation section, Fig. SimSin",
            pa > 3 * pb and after < 1e-4,
            f"peak |dhat1| in the first second: UDE paper start {pa:.2f}, HGDO {pb:.2f} m/s^2 "
            f"(from the start value x(0)/tau, not from the estimator: started consistently "
            f"the UDE is the HGDO); estimate error after {a.after_s:g} s differs by {after:.1e}")
    a, b = g("sinusoid", "hgdo_0.08"), g("sinusoid", "eso")
    if a and b:
        ea, eb = a.estimation["d1_first_1s"][0], b.estimation["d1_first_1s"][0]
        add("faster_than_ref10", "even with eps = 0.08 the HGDO converges faster than Ref. "
            "[10]", "simulation section", ea < eb,
            f"RMS estimate error in the first second: HGDO eps 0.08 {ea:.4f}, ESO stand-in "
            f"{eb:.4f} m/s^2 (the stand-in is not Ref. [10]'s observer)")
    fl = {(lvl, k): g(lvl, k) for lvl in ("noise_crazyflie", "noise_paper_0.001")
          for k in ("hgdo_0.01", "smc")}
    if all(fl.values()):
        n3 = {key: _norm3(f) for key, f in fl.items()}
        add("noise_paper_levels", "with the paper's noise levels the eps = 0.01 estimates stay "
            "reasonable and the tracking better than the benchmarks", "Fig. noise",
            n3[("noise_paper_0.001", "hgdo_0.01")] <= n3[("noise_paper_0.001", "smc")],
            f"lowest paper level, 0.001 W read as variance (sigma 32 mm, 32 mm/s, 32 mrad, "
            f"32 mrad/s): 3D position RMS HGDO eps 0.01 "
            f"{1e3 * n3[('noise_paper_0.001', 'hgdo_0.01')]:.0f} mm, SMC only "
            f"{1e3 * n3[('noise_paper_0.001', 'smc')]:.0f} mm")
        add("noise_realistic", "with realistic Crazyflie noise the HGDO (eps = 0.01) still "
            "beats SMC only", "Fig. noise, realistic levels (ours)",
            n3[("noise_crazyflie", "hgdo_0.01")] < n3[("noise_crazyflie", "smc")],
            f"1 mm, 7 mm/s, 4 mrad, 4 mrad/s: 3D position RMS HGDO eps 0.01 "
            f"{1e3 * n3[('noise_crazyflie', 'hgdo_0.01')]:.1f} mm, SMC only "
            f"{1e3 * n3[('noise_crazyflie', 'smc')]:.1f} mm")
    for scn in (s for s in run_.scenarios if s.paper_table):
        name = scn.name
        fl = {k: g(name, k) for k in PAPER_COLUMN_OF}
        if not all(fl.values()):
            continue
        n3 = {k: _norm3(f) for k, f in fl.items()}
        sensing = "lab sensing" if scn.noise is not None else "ideal sensing"
        table = f"Table {scn.paper_table} ({name}, {sensing})"
        listing = "; ".join(f"{SHORT[k]} {1e3 * v:.1f}" for k, v in n3.items())
        add(f"smc_worst_{name}", "SMC only has the largest position error", table,
            all(n3["smc"] >= v for v in n3.values()), f"3D position RMS [mm]: {listing}")
        add(f"eps001_best_{name}", "HGDO with eps = 0.01 has the smallest position error of "
            "the HGDOs and SMC", table,
            all(n3["hgdo_0.01"] <= n3[k] * (1 + 1e-9) for k in n3 if k != "eso"),
            f"3D position RMS [mm]: {listing}")
        add(f"beats_ref10_{name}", "every HGDO, even eps = 0.08, beats Ref. [10]", table,
            all(n3[k] < n3["eso"] for k in ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")),
            f"3D position RMS [mm]: {listing} (ESO* is a stand-in, not Ref. [10])")
    return out


def format_claims(items: List[dict]) -> str:
    lines = ["== the paper's claims in simulation"]
    for c in items:
        lines.append(f"[{c['verdict']:>13s}] {c['claim']} ({c['source']})")
        lines.append(f"{'':16s}{c['evidence']}")
    return "\n".join(lines)


# ---- files -------------------------------------------------------------------------------------

def write_outputs(run_: PaperRun, out_dir: pathlib.Path, text: str, md: str) -> List[pathlib.Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    (out_dir / "tables.txt").write_text(text + "\n")
    (out_dir / "tables.md").write_text(md + "\n")
    paths += [out_dir / "tables.txt", out_dir / "tables.md"]
    with open(out_dir / "rms.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scenario", "controller", "label", "window", "metric", "value", "unit",
                    "paper_table", "paper_value", "seed", "duration_s", "diverged"])
        for scn in run_.scenarios:
            paper = PAPER_TABLES.get(scn.paper_table)
            for fs in run_.of(scn):
                col = PAPER_COLUMN_OF.get(fs.controller)
                for window, values in (("all", fs.rms), (f"t>={fs.after_s:g}s", fs.rms_after)):
                    for metric, value in values.items():
                        row = metric.split("_")[0]
                        pv = ""
                        if paper and col is not None and window == "all" and \
                                (metric in ("x", "y", "z") or metric.endswith("_zero")):
                            pv = paper[row][col]
                        unit = "m" if metric in ("x", "y", "z") else "rad"
                        w.writerow([scn.name, fs.controller, fs.label, window, metric,
                                    f"{value:.6g}", unit, scn.paper_table or "", pv, fs.seed,
                                    fs.duration_s, int(fs.diverged)])
    paths.append(out_dir / "rms.csv")
    doc = {
        "command": "hgdo-sim paper", "jobs": run_.jobs, "wall_s": round(run_.wall_s, 3),
        "python": platform.python_version(), "machine": platform.machine(),
        "duration_override_s": run_.duration_s,
        "paper_tables": {str(k): v for k, v in PAPER_TABLES.items()},
        "paper_columns": PAPER_COLUMNS,
        "claims": claims(run_),
        "scenarios": {},
    }
    for scn in run_.scenarios:
        doc["scenarios"][scn.name] = {
            "definition": sc.describe(scn),
            "flights": {fs.controller: {
                "label": fs.label, "seed": fs.seed, "duration_s": fs.duration_s,
                "rms": fs.rms, "rms_after": fs.rms_after, "after_s": fs.after_s,
                "estimation_error": fs.estimation, "diverged": fs.diverged,
                "ticks_flown": fs.ticks_flown, "c_loop_wall_s": round(fs.wall_s, 4)}
                for fs in run_.of(scn)}}

    def clean(x):
        if isinstance(x, float):
            return float(f"{x:.6g}") if math.isfinite(x) else None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x
    (out_dir / "results.json").write_text(json.dumps(clean(doc), separators=(",", ":")) + "\n")
    paths.append(out_dir / "results.json")
    return paths


# ---- figures -------------------------------------------------------------------------------

COLORS = {"hgdo_0.01": "C0", "hgdo_0.04": "C1", "hgdo_0.08": "C2", "eso": "C5", "smc": "C3",
          "ude": "C9", "ude_paper": "C6"}
DPI = 80


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 8, "axes.titlesize": 9, "legend.fontsize": 7,
                         "lines.linewidth": 0.9})
    return plt


def _save(fig, path):
    """Write a small PNG: rendered at DPI, then reduced to a 256-colour palette."""
    import io

    import warnings

    import matplotlib.pyplot as plt
    with warnings.catch_warnings():   # a short flight can leave too little room: keep going
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png")
    plt.close(fig)
    try:
        from PIL import Image
        buf.seek(0)
        with Image.open(buf) as im:
            im.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE) \
                .save(path, format="PNG", optimize=True)
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        pathlib.Path(path).write_bytes(buf.getvalue())
    return path


def fig_estimates(run_: PaperRun, name: str, path, title: str):
    """Estimate vs true d1_x: the eps sweep and the baselines, whole flight and first 1.5 s."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 5.6), gridspec_kw={"width_ratios": [2.2, 1]})
    groups = (("eps sweep", ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")),
              ("baselines", ("hgdo_0.01", "eso", "ude", "ude_paper")))
    for row, (gname, keys) in enumerate(groups):
        first = next((run_.get(name, k) for k in keys if run_.get(name, k)), None)
        if first is None:
            continue
        for col, (src, xmax) in enumerate((("series", None), ("head", 1.5))):
            ax = axes[row, col]
            data = getattr(first, src)
            ax.plot(data["t"], data["d1_true"][:, 0], "k", lw=1.6, label="true $d_{1x}$")
            for k in keys:
                fs = run_.get(name, k)
                if fs is None or fs.diverged:
                    continue
                d = getattr(fs, src)
                ax.plot(d["t"], d["dhat1"][:, 0], color=COLORS[k], label=fs.label, lw=0.9,
                        ls="--" if k == "ude" else "-")
            true = data["d1_true"][:, 0]
            lo, hi = float(np.min(true)), float(np.max(true))
            pad = 0.6 * (hi - lo) + 0.05
            ax.set_ylim(lo - pad, hi + pad)
            if xmax:
                ax.set_xlim(0, xmax)
            ax.set(xlabel="t [s]", ylabel="[m/s$^2$]",
                   title=f"{gname}" + (" (first 1.5 s)" if xmax else ""))
            if col == 0:
                ax.legend(loc="upper right", ncol=2)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


NOISE_WINDOW_S = 10.0


def fig_noise(run_: PaperRun, path):
    plt = _plt()
    levels = [s for s in run_.scenarios if s.group == "noise"]
    if not levels:
        return None
    fig, axes = plt.subplots(len(levels), 1, figsize=(10, 1.9 * len(levels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, s in zip(axes, levels):
        ref = next((f for f in run_.of(s) if not f.diverged), None)
        if ref is None:
            continue
        ax.plot(ref.series["t"], ref.series["d1_true"][:, 0], "k", lw=1.6, label="true",
                zorder=5)
        for k in ("hgdo_0.01", "hgdo_0.08", "eso"):
            fs = run_.get(s.name, k)
            if fs is None:
                continue
            if fs.diverged:
                ax.plot([], [], color=COLORS[k], label=f"{fs.label}: crashed")
                continue
            sel = fs.series["t"] <= NOISE_WINDOW_S
            ax.plot(fs.series["t"][sel], fs.series["dhat1"][sel, 0], color=COLORS[k], lw=0.6,
                    alpha=0.8, label=fs.label)
        true = ref.series["d1_true"][:, 0]
        ax.set_ylim(float(true.min()) - 1.5, float(true.max()) + 1.5)
        ax.set_xlim(0.0, NOISE_WINDOW_S)
        ax.set(ylabel="$d_{1x}$ [m/s$^2$]", title=s.title.split(": ", 1)[-1])
        ax.legend(loc="upper right", ncol=4)
    axes[-1].set_xlabel("t [s] (first %g s of the 40 s flights)" % NOISE_WINDOW_S)
    fig.suptitle("Sinusoidal disturbance and its estimate with measurement noise "
                 "(paper Fig. noise)", fontsize=10)
    return _save(fig, path)


def _controllers(run_, name):
    return [f for f in run_.of(next(s for s in run_.scenarios if s.name == name))
            if not f.diverged]


def fig_trajectory(run_: PaperRun, name: str, path, title: str):
    plt = _plt()
    fig = plt.figure(figsize=(11, 4.6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    fl = _controllers(run_, name)
    if not fl:
        return None
    sp = fl[0].series["setpoint_position"]
    ax3.plot(sp[:, 0], sp[:, 1], sp[:, 2], "k--", lw=1.2, label="desired")
    ax2.plot(sp[:, 0], sp[:, 1], "k--", lw=1.2, label="desired")
    for fs in fl:
        p = fs.series["position"]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=COLORS.get(fs.controller), label=fs.label)
        ax2.plot(p[:, 0], p[:, 1], color=COLORS.get(fs.controller), label=fs.label)
    zs = np.concatenate([sp[:, 2]] + [fs.series["position"][:, 2] for fs in fl])
    zmid = 0.5 * (float(np.nanmax(zs)) + float(np.nanmin(zs)))
    half = max(0.1, 0.5 * (float(np.nanmax(zs)) - float(np.nanmin(zs))) + 0.02)
    ax3.set_zlim(zmid - half, zmid + half)        # no exaggerated millimetres
    ax3.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="3D")
    scn = next(s for s in run_.scenarios if s.name == name)
    for dist in scn.disturbances:
        if isinstance(dist, sc.FanRegion):
            o, u = np.asarray(dist.fan.origin_m), dist.fan.unit_direction()
            ax2.annotate("", xy=(o[0] + 0.25 * u[0], o[1] + 0.25 * u[1]), xytext=(o[0], o[1]),
                         arrowprops=dict(arrowstyle="-|>", color="0.3", lw=1.5))
            # beside the arrow's foot, inside the axes (below it, the label was cut off)
            ax2.text(o[0] + 0.03, o[1] + 0.05, f"fan, {dist.fan.speed_mps:.2f} m/s",
                     fontsize=7, ha="left", va="center", color="0.3")
    ax2.set(xlabel="x [m]", ylabel="y [m]", title="top view")
    ax2.axis("equal")
    ax2.legend(loc="upper left", fontsize=6)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_position(run_: PaperRun, name: str, path, title: str, error: bool = False):
    plt = _plt()
    fl = _controllers(run_, name)
    if not fl:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    t = fl[0].series["t"]
    for i, ax in enumerate(axes):
        if not error:
            ax.plot(t, fl[0].series["setpoint_position"][:, i], "k--", lw=1.3, label="desired")
        for fs in fl:
            p, s = fs.series["position"][:, i], fs.series["setpoint_position"][:, i]
            ax.plot(t, (s - p) if error else p, color=COLORS.get(fs.controller), label=fs.label)
        ax.set_ylabel(("$e_%s$" if error else "%s") % "xyz"[i] + " [m]")
    _legend_above(axes[0])
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def _legend_above(ax) -> None:
    """Seven controllers' legend in a row above the axes, where it covers no data."""
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.02, 1.0, 0.2), mode="expand", ncol=4,
              fontsize=7, frameon=False, borderaxespad=0.0)


def fig_attitude(run_: PaperRun, name: str, path, title: str):
    plt = _plt()
    fl = _controllers(run_, name)
    if not fl:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    t = fl[0].series["t"]
    names = ("$\\phi$ (roll)", "$\\theta$ (pitch)", "$\\psi$ (yaw)")
    for i, ax in enumerate(axes):
        ax.axhline(0.0, color="k", ls="--", lw=1.0, label="desired 0 (paper)")
        for fs in fl:
            ax.plot(t, np.degrees(fs.series["eta"][:, i]), color=COLORS.get(fs.controller),
                    label=fs.label)
        ax.set_ylabel(names[i] + " [deg]")
    _legend_above(axes[0])
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_ground_effect(run_: PaperRun, path):
    plt = _plt()
    cols = [(n, t) for n, t in (("ground_effect_ideal", "ideal sensing"),
                                ("ground_effect", "lab sensing (100 Hz state, noise)"))
            if any(s.name == n for s in run_.scenarios)]
    if not cols:
        return None
    fig, axes = plt.subplots(3, len(cols), figsize=(11, 5.6), sharex=True, squeeze=False)
    for j, (name, ttl) in enumerate(cols):
        fl = [f for f in _controllers(run_, name)
              if f.controller in ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")]
        if not fl:
            continue
        t = fl[0].series["t"]
        for i in range(3):
            ax = axes[i, j]
            true = fl[0].series["d1_true"][:, i]
            ax.plot(t, true, "k", lw=1.4, label="true", zorder=5)
            for fs in fl:
                est = fs.series["dhat1"][:, i]
                if j > 0:   # noise swamps a 0.03 m/s^2 effect: show the 1 s running mean
                    width = min(100, len(est))      # ("same" is the longer of the two)
                    est = np.convolve(est, np.ones(width) / width, mode="same")
                ax.plot(t, est, color=COLORS[fs.controller], lw=0.8, alpha=0.9,
                        label=fs.label + (" (1 s mean)" if j > 0 else ""))
            lo, hi = float(np.min(true)), float(np.max(true))
            pad = max(0.05, 0.5 * (hi - lo))
            ax.set_ylim(lo - pad, hi + pad)
            ax.set_ylabel(f"$d_{{1{'xyz'[i]}}}$ [m/s$^2$]")
        axes[0, j].set_title(ttl)
        axes[0, j].legend(loc="upper right", ncol=2)
        axes[-1, j].set_xlabel("t [s]")
    fig.suptitle("Disturbance estimates at 0.1 m in ground effect: +0.32 % thrust = "
                 "0.031 m/s$^2$ on z (paper Fig. dis_estimation_gr)", fontsize=10)
    return _save(fig, path)


def fig_hover(run_: PaperRun, name: str, path, title: str):
    plt = _plt()
    fl = _controllers(run_, name)
    if not fl:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(11, 5), sharex=True)
    t = fl[0].series["t"]
    for fs in fl:
        err = fs.series["setpoint_position"] - fs.series["position"]
        for i in range(3):
            axes[0, i].plot(t, err[:, i], color=COLORS.get(fs.controller), label=fs.label)
            axes[1, i].plot(t, np.degrees(fs.series["eta"][:, i]),
                            color=COLORS.get(fs.controller), label=fs.label)
    for i in range(3):
        axes[0, i].set_ylabel(f"$e_{'xyz'[i]}$ [m]")
        axes[1, i].set_ylabel(("$\\phi$", "$\\theta$", "$\\psi$")[i] + " [deg]")
        axes[1, i].set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right", fontsize=6)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_mismatch(run_: PaperRun, path):
    plt = _plt()
    a = run_.get("mismatch", "hgdo_0.01")
    if a is None or a.diverged or "d1_lumped" not in a.series:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.4))
    t = a.series["t"]
    for col, i in enumerate((0, 2)):
        ax = axes[0, col]
        ax.plot(t, a.series["d1_true"][:, i], "k", lw=1.2,
                label="external + drag (plant.d1_true)")
        ax.plot(t, a.series["d1_lumped"][:, i], color="0.55", lw=2.4,
                label="lumped in the controller's model")
        ax.plot(t, a.series["dhat1"][:, i], color="C0", lw=0.6, label="HGDO eps=0.01 estimate")
        ax.set(xlabel="t [s]", ylabel=f"$d_{{1{'xyz'[i]}}}$ [m/s$^2$]",
               title=f"what the observer absorbs, {'xyz'[i]}")
        ax.legend(loc="lower right", fontsize=6)
    for col, (scn, ttl) in enumerate((("sinusoid", "paper vehicle (model = plant)"),
                                      ("mismatch", "Crazyflie constants, 30 ms lag, drag"))):
        ax = axes[1, col]
        for k in ("hgdo_0.01", "hgdo_0.08", "smc"):
            fs = run_.get(scn, k)
            if fs is None or fs.diverged:
                continue
            err = np.linalg.norm(fs.series["setpoint_position"] - fs.series["position"], axis=1)
            ax.semilogy(fs.series["t"], np.maximum(err, 1e-5), color=COLORS[k], label=fs.label)
        ax.set(xlabel="t [s]", ylabel="|x_d - x| [m]", title=f"tracking error: {ttl}")
        ax.legend(loc="lower right", fontsize=6)
    fig.suptitle("Plant mismatch: the paper's controller (m = 28 g, J = diag(1.4, 1.4, 2.17)e-5, "
                 "no lag) on the Crazyflie plant", fontsize=10)
    return _save(fig, path)


def fig_realistic(run_: PaperRun, path):
    plt = _plt()
    fl = _controllers(run_, "realistic")
    if not fl:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    for fs in fl:
        err = np.linalg.norm(fs.series["setpoint_position"] - fs.series["position"], axis=1)
        axes[0].semilogy(fs.series["t"], np.maximum(err, 1e-5), color=COLORS.get(fs.controller),
                         label=fs.label)
    axes[0].set(xlabel="t [s]", ylabel="|x_d - x| [m]", title="tracking error")
    axes[0].legend(loc="lower right", fontsize=6, ncol=2)
    a = next((f for f in fl if f.controller == "hgdo_0.04"), fl[0])
    axes[1].plot(a.series["t"], a.series["d1_true"][:, 0], "k", lw=1.2, label="true",
                 zorder=5)
    axes[1].plot(a.series["t"], a.series["dhat1"][:, 0], color="C1", lw=0.6,
                 label=f"{a.label} estimate")
    axes[1].set(xlabel="t [s]", ylabel="$d_{1x}$ [m/s$^2$]", title="estimate (x)")
    axes[1].legend(loc="upper right", fontsize=6)
    fig.suptitle("Realistic Crazyflie: crazyflie preset and plant (30 ms motor lag, drag), "
                 "100 Hz state, sensor noise", fontsize=10)
    return _save(fig, path)


FIGURES = (
    ("fig_sinusoid_estimates.png", lambda r, p: fig_estimates(
        r, "sinusoid", p, "Sinusoidal disturbance and its estimate (paper Fig. SimSin), start "
        "on the trajectory")),
    ("fig_dryden_estimates.png", lambda r, p: fig_estimates(
        r, "dryden", p, "Dryden turbulence: drag disturbance and its estimate (paper Fig. "
        "SimDryden)")),
    ("fig_noise_estimates.png", fig_noise),
    ("fig_trajectory_3d.png", lambda r, p: fig_trajectory(
        r, "sinusoid_rest", p, "Trajectory, from rest at the origin, sinusoidal disturbance "
        "(paper Fig. 3D_trajectory_sim)")),
    ("fig_position_tracking.png", lambda r, p: fig_position(
        r, "sinusoid_rest", p, "Position tracking from rest, sinusoidal disturbance "
        "(paper Fig. position_tracking_sim)")),
    ("fig_tracking_error.png", lambda r, p: fig_position(
        r, "lemniscate_fan", p, "Position tracking error, lemniscate past a fan, lab sensing "
        "(paper Fig. error_position_im)", error=True)),
    ("fig_attitude_tracking.png", lambda r, p: fig_attitude(
        r, "lemniscate_fan", p, "Attitude, lemniscate past a fan, lab sensing "
        "(paper Fig. Euler_angles_tracking)")),
    ("fig_lab_trajectories.png", lambda r, p: fig_trajectory(
        r, "lemniscate_fan", p, "Lemniscate past a fan (jet along +y from (0.5, -0.5)), lab "
        "sensing (paper Fig. 3D_trajectory_im)")),
    ("fig_ground_effect.png", fig_ground_effect),
    ("fig_hover_fan.png", lambda r, p: fig_hover(
        r, "hover_fan", p, "Take-off and hover next to a fan, lab sensing (paper Figs. "
        "error_position_ho, Euler_angles_hold)")),
    ("fig_hover_fan_moment.png", lambda r, p: fig_hover(
        r, "hover_fan_moment", p, "Hover next to the fan with the drag 2 mm above the centre "
        "of mass (a roll moment)")),
    ("fig_mismatch.png", fig_mismatch),
    ("fig_realistic.png", fig_realistic),
)


def figures(run_: PaperRun, out_dir: pathlib.Path) -> List[pathlib.Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, fn in FIGURES:
        try:
            p = fn(run_, out_dir / fname)
        except StopIteration:  # a scenario it needs was not flown
            p = None
        if p is not None:
            paths.append(pathlib.Path(p))
    return paths


# ---- the command ---------------------------------------------------------------------------

def _figure_worker(run_: PaperRun, out_dir: pathlib.Path) -> None:
    _ignore_sigint()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    figures(run_, out_dir)


def _figures_interruptibly(run_: PaperRun, out_dir: pathlib.Path) -> List[pathlib.Path]:
    """figures(), in a forked child where fork exists: one matplotlib render can hold the
    interpreter for more than a second, and Ctrl-C must end the command within one."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return figures(run_, out_dir)
    child = multiprocessing.get_context("fork").Process(target=_figure_worker,
                                                        args=(run_, out_dir), daemon=True)
    # a Ctrl-C arriving during the fork would be noted in memory the child copies, and
    # raised in the child: hold it in the kernel until the child exists (it ignores it)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        child.start()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})   # may raise here
        child.join()
    except BaseException:
        if child.pid is not None:
            child.terminate()
            child.join(1.0)
        raise
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if child.exitcode != 0:
        raise RuntimeError(f"writing the figures failed (exit code {child.exitcode})")
    return [out_dir / name for name, _ in FIGURES if (out_dir / name).exists()]


def reproduce(out_dir: pathlib.Path = pathlib.Path("results/paper"), jobs: Optional[int] = None,
              duration_s: Optional[float] = None, seed: Optional[int] = None,
              plot: bool = True, scenario_list=None, stream=None,
              progress: bool = True) -> PaperRun:
    """``hgdo-sim paper``: fly, print the tables beside the paper's, write files."""
    stream = sys.stdout if stream is None else stream
    t0 = time.perf_counter()
    scns = list(sc.SCENARIO_LIST if scenario_list is None else scenario_list)
    n = sum(len(s.controllers) for s in scns)
    print(f"hgdo-sim paper: {len(scns)} scenarios, {n} flights through controllerOutOfTree "
          f"at 1 kHz", file=stream)
    run_ = run(scns, jobs, duration_s, seed, progress=progress)
    blocks = [format_table(run_, s) for s in run_.scenarios if s.group != "noise"]
    noise = format_noise_table(run_)
    if noise:
        blocks.append(noise)
    blocks.append(format_claims(claims(run_)))
    text = "\n\n".join(blocks)
    md_blocks = [markdown_table(run_, s) for s in run_.scenarios if s.group != "noise"]
    lab = [s.name for s in run_.scenarios if s.paper_table and not s.name.endswith("_ideal")]
    md_blocks += [markdown_side_by_side(run_, (name, name + "_ideal")) for name in lab]
    if noise:
        md_blocks.append(markdown_noise_table(run_))
    md_blocks.append("\n".join(f"- **{c['verdict']}**: {c['claim']} ({c['source']}): "
                               f"{c['evidence']}" for c in claims(run_)))
    md = "\n\n".join(md_blocks)
    print(file=stream)
    print(text, file=stream)
    # everything goes to a staging folder first and moves into out_dir only when complete:
    # an interrupted run leaves no partial folder that looks like a result
    staging = out_dir.parent / f".{out_dir.name}.incomplete-{os.getpid()}"
    try:
        written = write_outputs(run_, staging, text, md)
        t_fig = time.perf_counter()
        if plot:
            print(f"writing figures ({len(FIGURES)}) ...", file=stream, flush=True)
            written += _figures_interruptibly(run_, staging)
        out_dir.mkdir(parents=True, exist_ok=True)
        files = []
        for path in written:
            target = out_dir / path.name
            os.replace(path, target)
            files.append(target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    c_loop = sum(f.wall_s for f in run_.flights.values())
    print(f"\n{len(run_.flights)} flights in {run_.wall_s:.1f} s on {run_.jobs} processes "
          f"(C loops {c_loop:.1f} s in all), figures {time.perf_counter() - t_fig:.1f} s, "
          f"total {time.perf_counter() - t0:.1f} s", file=stream)
    print(f"wrote {len(files)} files to {out_dir}/: " + ", ".join(p.name for p in files),
          file=stream)
    return run_


__all__ = ["run", "reproduce", "claims", "format_table", "PAPER_TABLES", "PaperRun",
           "FlightSummary", "figures", "write_outputs"]
