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

The parts: ``paper_run`` (the flights on a process pool), ``paper_tables`` (tables and the
paper's claims), ``paper_figures``; this module writes the files and is the command's body.
"""
from __future__ import annotations

import csv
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
from typing import List, Optional


from . import scenarios as sc
from .paper_figures import FIGURES, figures  # noqa: F401
from .paper_run import (PAPER_COLUMN_OF, PAPER_COLUMNS, PAPER_TABLES, FlightSummary,  # noqa: F401
                        PaperRun, Progress, _ignore_sigint, fly_job, run, summarise)
from .paper_tables import (claims, format_claims, format_noise_table, format_table,  # noqa: F401
                           markdown_noise_table, markdown_side_by_side, markdown_table,
                           table_rows)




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
