"""``hgdo-sim``: the command line of the simulation (``main``).

``hgdo-sim`` runs the embedded default (``hgdo.simulation.default_run``), ``hgdo-sim paper`` the
full reproduction (``hgdo.simulation.paper``), ``hgdo-sim --help`` lists the rest. The old module
path ``hgdo.sim`` is this module: it re-exports the closed loop
(``hgdo.simulation.closed_loop``) and the default run, as the old ``hgdo.sim`` held both.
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
from typing import Optional, Sequence

import numpy as np

from ..controller.params import ParamError
from ..simulation.closed_loop import (TWO_PI, CoreDriver, FirmwareDriver,  # noqa: F401
                                      Flight, SensorNoise, constant_force, fly, hover,
                                      lemniscate, paper_sinusoid, sinusoidal_force)
from ..simulation.default_run import (DEFAULT_DURATION_S, default_cases,  # noqa: F401
                                      plot_flights, rms_table, run_default)
from .common import check_out_folder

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
    from ..simulation import scenarios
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
    from ..simulation import paper, scenarios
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
    from ..simulation import scenarios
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
    from ..simulation import paper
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
        from ..simulation import montecarlo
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
