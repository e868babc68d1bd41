"""Monte Carlo over plant and weather: ``hgdo-sim montecarlo``.

N flights of a scenario (default ``envelope``: the crazyflie preset on the lemniscate in
Dryden turbulence with lab sensing and the realistic vehicle), each with its own seed. The
seed gives the flight's measurement noise, its turbulence and its plant (mass, inertia, motor
lag, kappa, drag, per-motor thrust, start offset: ``scenarios.Mismatch``), so a flight is
re-flown alone with ``hgdo-sim --scenario NAME --seed SEED``. Flight i's seed is drawn from
``numpy.random.SeedSequence([base_seed, i])``: it depends on nothing but (base_seed, i), so
the results are the same however the flights are spread over processes or machines.

Executors: local worker processes by default (``--jobs``), or a Dask distributed cluster
(``--scheduler ADDRESS`` or ``DASK_SCHEDULER_ADDRESS``; ``pip install 'hgdo[cluster]'``),
with the flights batched per task so the C loop, not the scheduler, dominates. Both return
the flights in index order, and the JSON holds nothing that depends on where they ran.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pathlib
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from . import scenarios as sc

AXES = ("x", "y", "z", "3d")
DIP_WINDOW_S = 1.0          # the start-up dip is the largest z sag over the first second
LOST_M = 1.0                # a flight more than 1 m off its setpoint is lost (a crash in a lab)
DEFAULT_FLIGHTS = 200
DEFAULT_WORST = 5
DEFAULT_OUT = pathlib.Path("results/montecarlo")

# The adapter keeps its state in file-level statics: one flight at a time per process, even
# when a Dask worker runs several tasks in threads.
_ADAPTER_LOCK = threading.Lock()


def flight_seed(base_seed: int, index: int) -> int:
    """The seed of flight ``index`` (a 31-bit integer, so ``--seed`` takes it back)."""
    state = np.random.SeedSequence([int(base_seed), int(index)]).generate_state(1)[0]
    return int(state) & 0x7FFFFFFF


# ---- one flight --------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    """What every flight of a run shares (pickled once per batch)."""

    scenario: sc.Scenario
    controller: sc.ControllerSpec
    duration_s: float
    param_writes: tuple = ()        # ((name, value), ...) written after the preset


def _writes(job: Job) -> dict:
    writes = job.controller.param_writes()
    writes.update(dict(job.param_writes))
    return writes


def fly_one(job: Job, seed: int, keep_flight: bool = False):
    """Fly one seed; returns the flight's record (and the FastFlight if ``keep_flight``)."""
    scn = job.scenario
    n = int(round(job.duration_s / sc.DT))
    env = sc.inputs(scn, n, seed)
    pp = scn.plant_params(seed)
    with _ADAPTER_LOCK:
        f = sc.fastsim.fly(pp, job.duration_s, scn.trajectory.track(n),
                           param_writes=_writes(job), **env)
    n_ok = f.ticks_flown
    err = f.position_error()[:n_ok]
    far = np.nonzero(np.linalg.norm(err, axis=1) > LOST_M)[0]
    lost_tick = int(far[0]) + 1 if len(far) else (n_ok if f.diverged else None)
    # diverged: the loop blew up (left 1 km, non-finite) or the vehicle went 1 m astray
    rec = {"seed": int(seed), "plant": sc.describe_plant(pp, scn.nominal_plant()),
           "diverged": lost_tick is not None,
           "diverged_at_s": None if lost_tick is None else lost_tick * sc.DT}
    if rec["diverged"]:
        rec.update({f"rms_{a}_m": None for a in AXES})
        rec.update(dip_m=None, max_error_m=None, pinned=None)
    else:
        r = f.rms_position_error()
        first = f.t <= DIP_WINDOW_S
        rec.update({f"rms_{a}_m": float(v) for a, v in zip("xyz", r)})
        rec["rms_3d_m"] = float(np.sqrt(np.sum(r ** 2)))
        # z_d - z > 0 is the vehicle below its setpoint
        rec["dip_m"] = float(max(0.0, err[first, 2].max()))
        rec["max_error_m"] = float(np.linalg.norm(err, axis=1).max())
        rec["pinned"] = float(np.mean(((f.motor <= 1e-3) | (f.motor >= 1.0 - 1e-3))
                                      .any(axis=1)))
    return (rec, f) if keep_flight else rec


def fly_batch(job: Job, items: Sequence[tuple]) -> List[dict]:
    """Worker task: fly [(index, seed), ...]; records carry their index."""
    out = []
    for index, seed in items:
        rec = fly_one(job, seed)
        rec["index"] = int(index)
        out.append(rec)
    return out


# ---- executors ---------------------------------------------------------------------------

class LocalExecutor:
    """Batches on local worker processes (in this process for jobs = 1)."""

    def __init__(self, jobs: Optional[int] = None):
        if jobs is None:
            jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
                else (os.cpu_count() or 1)
        self.jobs = max(1, int(jobs))
        self.workers = self.jobs
        self.name = f"local, {self.jobs} process{'es' if self.jobs > 1 else ''}"

    def map(self, fn: Callable, job, batches: Sequence, on_done: Callable = None) -> List:
        results = [None] * len(batches)
        if self.jobs == 1:
            for i, b in enumerate(batches):
                results[i] = fn(job, b)
                on_done and on_done(results[i])
            return results
        import concurrent.futures as cf
        from .paper_run import _pool
        with _pool(self.jobs) as pool:
            futures = {pool.submit(fn, job, b): i for i, b in enumerate(batches)}
            for fut in cf.as_completed(futures):
                results[futures[fut]] = fut.result()
                on_done and on_done(results[futures[fut]])
        return results

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DaskExecutor:
    """Batches as tasks on a Dask distributed cluster (``address`` of its scheduler, or a
    ``distributed.Client``). Start workers with ``--nthreads 1``: one flight runs at a time
    per worker process (the adapter is a per-process singleton)."""

    def __init__(self, address):
        try:
            from distributed import Client
        except ImportError:
            raise RuntimeError("--scheduler needs Dask: pip install 'hgdo[cluster]' "
                               "(dask[distributed])") from None
        if isinstance(address, Client):
            self.client, self._own = address, False
        else:
            try:
                self.client, self._own = Client(address, timeout="10s"), True
            except (OSError, TimeoutError, ValueError) as exc:
                raise RuntimeError(f"--scheduler {address}: cannot connect ({exc})") from None
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get("nthreads", 1) for w in info["workers"].values()))
        self.name = f"dask {self.client.scheduler.address}, {len(info['workers'])} workers"

    def map(self, fn: Callable, job, batches: Sequence, on_done: Callable = None) -> List:
        from distributed import as_completed
        job_f = self.client.scatter(job, broadcast=True)
        futures = [self.client.submit(fn, job_f, b, pure=False) for b in batches]
        index = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(batches)
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            on_done and on_done(results[index[fut.key]])
        return results

    def close(self):
        if self._own:
            self.client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def executor(scheduler: Optional[str] = None, jobs: Optional[int] = None):
    """The executor a user asked for: Dask when ``scheduler`` (or DASK_SCHEDULER_ADDRESS)
    names a scheduler, else local processes."""
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    return DaskExecutor(address) if address else LocalExecutor(jobs)


def batches_of(items: Sequence, workers: int, batch: Optional[int] = None) -> List[list]:
    """Split into batches: ``batch`` flights each, or about 4 batches per worker."""
    if batch is None:
        batch = max(1, math.ceil(len(items) / (4 * max(1, workers))))
    return [list(items[i:i + batch]) for i in range(0, len(items), batch)]


# ---- a run -------------------------------------------------------------------------------

@dataclass
class Result:
    job: Job
    base_seed: int
    flights: List[dict]
    wall_s: float = 0.0
    executor: str = ""

    def summary(self) -> dict:
        ok = [f for f in self.flights if not f["diverged"]]
        out = {"flights": len(self.flights), "diverged": len(self.flights) - len(ok)}
        for a in AXES:
            v = np.array([f[f"rms_{a}_m"] for f in ok])
            out[f"rms_{a}_m"] = ({"median": float(np.median(v)),
                                  "p95": float(np.percentile(v, 95)), "max": float(v.max())}
                                 if len(v) else None)
        dips = np.array([f["dip_m"] for f in ok])
        out["dip_m"] = ({"median": float(np.median(dips)), "p95": float(np.percentile(dips, 95)),
                         "max": float(dips.max())} if len(dips) else None)
        lags = [f["plant"]["motor_tau_s"] for f in self.flights if f["diverged"]]
        out["diverged_lag_min_s"] = min(lags) if lags else None
        return out

    def worst(self, k: int = DEFAULT_WORST) -> List[dict]:
        """Diverged first (earliest first), then by 3D RMS, largest first."""
        key = lambda f: (0, f["diverged_at_s"], 0.0) if f["diverged"] else (1, 0, -f["rms_3d_m"])
        return sorted(self.flights, key=key)[:k]

    def to_json(self) -> dict:
        scn = self.job.scenario
        return {"scenario": scn.name, "definition": sc.describe(scn),
                "controller": dataclasses.asdict(self.job.controller),
                "param_writes": dict(self.job.param_writes), "duration_s": self.job.duration_s,
                "base_seed": self.base_seed, "summary": self.summary(),
                "flights": self.flights}


def run(scn: sc.Scenario, flights: int, base_seed: Optional[int] = None,
        duration_s: Optional[float] = None, ex=None, batch: Optional[int] = None,
        param_writes: Optional[dict] = None, controller: Optional[sc.ControllerSpec] = None,
        seeds: Optional[Sequence[int]] = None, progress: bool = False,
        progress_stream=None) -> Result:
    """Fly ``flights`` seeds of ``scn`` (or the explicit ``seeds``) on the executor ``ex``
    (default: local processes) and return them in index order."""
    base = scn.seed if base_seed is None else int(base_seed)
    job = Job(scn, controller or scn.controllers[0],
              float(scn.duration_s if duration_s is None else duration_s),
              tuple(sorted((param_writes or {}).items())))
    if seeds is None:
        seeds = [flight_seed(base, i) for i in range(flights)]
    items = list(enumerate(int(s) for s in seeds))
    own = ex is None
    ex = LocalExecutor() if own else ex
    from .paper_run import Progress
    bar = Progress(len(items), progress_stream, progress)
    t0 = time.perf_counter()
    try:
        parts = ex.map(fly_batch, job, batches_of(items, ex.workers, batch),
                       on_done=lambda recs: [bar.step() for _ in recs])
    finally:
        if own:
            ex.close()
    recs = sorted((r for part in parts for r in part), key=lambda r: r["index"])
    return Result(job, base, recs, time.perf_counter() - t0, ex.name)


# ---- report ------------------------------------------------------------------------------

def format_summary(res: Result) -> str:
    s = res.summary()
    scn = res.job.scenario
    lines = [f"{scn.name}: {s['flights']} flights of {res.job.duration_s:g} s, "
             f"{s['diverged']} diverged"
             + (f" (all with lag >= {1e3 * s['diverged_lag_min_s']:.0f} ms)"
                if s["diverged"] else ""),
             "",
             f"{'RMS [mm]':<12s} {'median':>8s} {'p95':>8s} {'max':>8s}"]
    for a in AXES + ("dip",):
        d = s["dip_m"] if a == "dip" else s[f"rms_{a}_m"]
        name = "dip (1st s)" if a == "dip" else a
        if d is None:
            lines.append(f"{name:<12s} {'-':>8s} {'-':>8s} {'-':>8s}")
        else:
            lines.append(f"{name:<12s} {1e3 * d['median']:8.2f} {1e3 * d['p95']:8.2f} "
                         f"{1e3 * d['max']:8.2f}")
    return "\n".join(lines)


def reflight_command(res: Result, seed: int, argv_ranges: Sequence[str] = ()) -> str:
    """The command that flies this flight again (plant included)."""
    scn = res.job.scenario
    base = sc.SCENARIOS.get(scn.name)
    if base is not None and base == scn and not res.job.param_writes \
            and res.job.duration_s == scn.duration_s:
        return f"hgdo-sim --scenario {scn.name} --seed {seed} --plot"
    extra = " ".join(argv_ranges)
    return f"hgdo-sim montecarlo --scenario {scn.name} {extra} --seeds {seed}".replace("  ", " ")


def format_worst(res: Result, k: int, argv_ranges: Sequence[str] = ()) -> str:
    lines = [f"worst {k} (re-fly any one with the command below it):"]
    for f in res.worst(k):
        what = (f"diverged at {f['diverged_at_s']:.2f} s" if f["diverged"]
                else f"3D RMS {1e3 * f['rms_3d_m']:.1f} mm, dip {1e3 * f['dip_m']:.1f} mm")
        lines.append(f"  #{f['index']:<5d} seed {f['seed']:<11d} {what}; "
                     f"{sc.format_plant(f['plant'])}")
        lines.append(f"         {reflight_command(res, f['seed'], argv_ranges)}")
    return "\n".join(lines)


def write_json(res: Result, path: pathlib.Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res.to_json(), indent=1, sort_keys=True) + "\n")


def figures(res: Result, out_dir: pathlib.Path, worst: int = 3) -> List[pathlib.Path]:
    """CDF of the RMS, divergence over lag x mass, the worst trajectories."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    name = res.job.scenario.name
    paths = []
    ok = [f for f in res.flights if not f["diverged"]]
    ndiv = len(res.flights) - len(ok)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for a in AXES:
        v = np.sort([1e3 * f[f"rms_{a}_m"] for f in ok])
        if len(v):
            ax.step(v, np.arange(1, len(v) + 1) / len(res.flights), where="post",
                    label=a if a != "3d" else "3D", lw=2.0 if a == "3d" else 1.2)
    ax.set_xscale("log")
    ax.axhline(0.95, color="0.6", lw=0.8, ls=":")
    ax.set(xlabel="RMS position error over the flight [mm]",
           ylabel="fraction of all flights", ylim=(0, 1.02),
           title=f"{name}: {len(res.flights)} flights, {ndiv} diverged "
                 f"(the curves end at {1 - ndiv / max(1, len(res.flights)):.2f})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    paths.append(_save(fig, out_dir / f"{name}_rms_cdf.png", plt))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    lag = np.array([1e3 * f["plant"]["motor_tau_s"] for f in res.flights])
    mass = np.array([100 * f["plant"]["mass"] for f in res.flights])
    div = np.array([f["diverged"] for f in res.flights])
    if len(ok):
        rms3 = np.array([1e3 * f["rms_3d_m"] for f in ok])
        sca = ax.scatter(lag[~div], mass[~div], c=rms3, cmap="viridis", s=14,
                         norm=matplotlib.colors.LogNorm(vmin=max(rms3.min(), 0.1),
                                                        vmax=max(rms3.max(), 0.2)))
        fig.colorbar(sca, ax=ax, label="3D RMS [mm]")
    if div.any():
        ax.scatter(lag[div], mass[div], marker="x", color="red", s=40, label="diverged")
        ax.legend(loc="upper left")
    ax.set(xlabel="motor lag [ms]", ylabel="mass error [%]",
           title=f"{name}: divergence over motor lag and mass")
    ax.grid(True, alpha=0.3)
    paths.append(_save(fig, out_dir / f"{name}_lag_mass.png", plt))

    picks = res.worst(worst)
    if picks:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        for f in picks:
            _, flight = fly_one(res.job, f["seed"], keep_flight=True)
            n = flight.ticks_flown
            if f["diverged"]:     # up to 0.5 s after it went astray
                n = min(n, int(round((f["diverged_at_s"] + 0.5) / sc.DT)))
            e = np.linalg.norm(flight.position_error()[:n], axis=1) * 1e3
            label = (f"#{f['index']} lag {1e3 * f['plant']['motor_tau_s']:.0f} ms, mass "
                     f"{100 * f['plant']['mass']:+.0f}%")
            axes[0].plot(flight.t[:n], e, lw=1, label=label)
            axes[1].plot(flight.position[:n, 0], flight.position[:n, 1], lw=1, label=label)
        axes[1].plot(flight.setpoint_position[:, 0], flight.setpoint_position[:, 1], "k--",
                     lw=0.8, label="desired")
        axes[0].set(xlabel="t [s]", ylabel="|x_d - x| [mm]", yscale="log",
                    title=f"{name}: the {len(picks)} worst flights")
        axes[1].set(xlabel="x [m]", ylabel="y [m]", title="top view")
        axes[1].set_aspect("equal", adjustable="datalim")
        axes[0].legend(fontsize=7)
        axes[0].grid(True, which="both", alpha=0.3)
        paths.append(_save(fig, out_dir / f"{name}_worst.png", plt))
    return paths


def _save(fig, path, plt):
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


# ---- command line ------------------------------------------------------------------------

def _range(text: str):
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW:HIGH, got {text!r}") from None
    return lo, hi


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and 0.0 <= v < 0.9):
        raise argparse.ArgumentTypeError(f"must be in [0, 0.9), got {text}")
    return v


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _write(text: str):
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}") from None


RANGE_OPTIONS = ("mass", "inertia", "lag", "kappa", "drag", "motor_scale", "start_offset")


def parser() -> argparse.ArgumentParser:
    d = sc.Mismatch()
    ap = argparse.ArgumentParser(
        prog="hgdo-sim montecarlo",
        description="N flights of a scenario, each with its own seed for the noise, the "
                    "turbulence and the plant (sampled uniformly in the ranges below, relative "
                    "ranges as +- fractions of the nominal value).")
    ap.add_argument("--scenario", default="envelope",
                    help="envelope (default) | envelope_plain | envelope_paper | any scenario "
                         "of `hgdo-sim list`")
    ap.add_argument("--flights", type=_count, default=DEFAULT_FLIGHTS,
                    help=f"number of flights (default {DEFAULT_FLIGHTS})")
    ap.add_argument("--seed", type=int, default=None,
                    help="base seed: flight i gets SeedSequence([seed, i]) (default: the "
                         "scenario's)")
    ap.add_argument("--seeds", type=lambda t: [int(v) for v in t.split(",")], default=None,
                    help="fly exactly these flight seeds (comma separated) instead")
    ap.add_argument("--duration", type=float, default=None,
                    help="flight length [s] (default: the scenario's, 40)")
    ap.add_argument("--mass", type=_fraction, default=None, help=f"+- mass (default {d.mass})")
    ap.add_argument("--inertia", type=_fraction, default=None,
                    help=f"+- inertia, each axis (default {d.inertia})")
    ap.add_argument("--lag", type=_range, default=None, metavar="LOW:HIGH",
                    help="motor lag range [s] (default %g:%g)" % d.motor_tau_s)
    ap.add_argument("--kappa", type=_fraction, default=None,
                    help=f"+- yaw torque per newton (default {d.kappa})")
    ap.add_argument("--drag", type=_fraction, default=None, help=f"+- drag (default {d.drag})")
    ap.add_argument("--motor-scale", type=_fraction, default=None,
                    help=f"+- thrust of each motor (default {d.motor_scale})")
    ap.add_argument("--start-offset", type=float, default=None,
                    help=f"+- start offset per axis [m] (default {d.start_offset_m})")
    ap.add_argument("--param", type=_write, action="append", default=[], metavar="NAME=VALUE",
                    help="write an adapter parameter after the preset (hgdo.NAME), repeatable")
    ap.add_argument("--jobs", type=_count, default=None,
                    help="local worker processes (default: the CPUs available)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on a Dask distributed scheduler (or set DASK_SCHEDULER_ADDRESS)")
    ap.add_argument("--batch", type=_count, default=None,
                    help="flights per task (default: about 4 tasks per worker)")
    ap.add_argument("--worst", type=int, default=DEFAULT_WORST,
                    help=f"worst flights to name (default {DEFAULT_WORST})")
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT,
                    help=f"output folder (default {DEFAULT_OUT})")
    ap.add_argument("--no-plot", action="store_true", help="no figures")
    return ap


def scenario_from_args(args, ap) -> sc.Scenario:
    try:
        scn = sc.scenario(args.scenario)
    except ValueError as exc:
        ap.error(str(exc))
    given = {k: getattr(args, k) for k in RANGE_OPTIONS if getattr(args, k) is not None}
    if not given:
        return scn
    base = scn.mismatch or sc.Mismatch(mass=0.0, inertia=0.0, motor_tau_s=(
        scn.nominal_plant().motor_tau,) * 2, kappa=0.0, drag=0.0, motor_scale=0.0)
    names = {"lag": "motor_tau_s", "start_offset": "start_offset_m"}
    try:
        mm = dataclasses.replace(base, **{names.get(k, k): v for k, v in given.items()})
    except ValueError as exc:
        ap.error(f"--{exc}")
    return dataclasses.replace(scn, mismatch=mm)


def main(argv: Optional[Sequence[str]] = None, stream=None) -> int:
    stream = sys.stdout if stream is None else stream
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = parser()
    args = ap.parse_args(argv)
    scn = scenario_from_args(args, ap)
    if args.duration is not None and not (math.isfinite(args.duration)
                                          and 0 < args.duration <= 600):
        ap.error(f"--duration: must be in (0, 600] s, got {args.duration:g}")
    if args.seeds is not None and any(s < 0 for s in args.seeds):
        ap.error("--seeds: must be >= 0")
    writes = {}
    for name, value in args.param:
        writes[name if "." in name else f"hgdo.{name}"] = value
    try:
        ex = executor(args.scheduler, args.jobs)
    except RuntimeError as exc:
        ap.error(str(exc))
    try:
        from ..controller.params import ParamError
        try:
            res = run(scn, args.flights, args.seed, args.duration, ex, args.batch, writes,
                      seeds=args.seeds, progress=True)
        except (ParamError, ValueError) as exc:
            ap.error(f"{exc}")
    finally:
        ex.close()
    print(f"flew {len(res.flights)} flights on {res.executor} in {res.wall_s:.1f} s", file=stream)
    print(format_summary(res), file=stream)
    ranges = [a for a in _range_argv(argv)]
    print(file=stream)
    print(format_worst(res, max(0, min(args.worst, len(res.flights))), ranges), file=stream)
    path = args.out / f"{scn.name}.json"
    write_json(res, path)
    print(f"\nJSON: {path}", file=stream)
    if not args.no_plot:
        for p in figures(res, args.out):
            print(f"figure: {p}", file=stream)
    return 0


def _range_argv(argv: Sequence[str]) -> List[str]:
    """The options of argv that change the flights (for the re-flight command)."""
    keep = {"--mass", "--inertia", "--lag", "--kappa", "--drag", "--motor-scale",
            "--start-offset", "--param", "--duration"}
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        key = a.split("=", 1)[0]
        if key in keep:
            if "=" in a:
                out.append(a)
            elif i + 1 < len(argv):
                out += [a, argv[i + 1]]
                i += 1
        i += 1
    return out


__all__ = ["flight_seed", "fly_one", "fly_batch", "run", "Result", "Job", "LocalExecutor",
           "DaskExecutor", "executor", "format_summary", "format_worst", "figures", "main"]
