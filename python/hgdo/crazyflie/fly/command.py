"""The command line of hgdo-fly (``main``: ``hgdo-fly [options]`` and
``hgdo-fly params ...``)."""
from __future__ import annotations

import argparse
import datetime
import json
import math
import pathlib
import signal
import sys
import threading
import time
from typing import Optional, Sequence

import numpy as np

from ...controller.params import PRESETS
from .common import (EXIT_FLIGHT_ERROR, EXIT_INTERRUPTED, EXIT_LINK_LOST, EXIT_NOT_FLOWN, EXIT_OK,
                     LOG_BLOCKS, LOG_PERIOD_MS, PROG, ROOM_LIMITS, say)
from .flyer import Flyer
from .logs import Recorder, log_summary, report
from .param_file import (_qualify, check_firmware, check_writes, collect_writes, format_param,
                         parse_set, write_and_verify)
from .trajectory import Lemniscate




# ---- command line ---------------------------------------------------------------------------

def _common_link_args(ap: argparse.ArgumentParser) -> None:
    from ..link import default_uri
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
    from ..link import CrazyflieLink, quiet_cflib_logging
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
    from ...cli.common import check_out_folder
    check_out_folder(ap, args.out or pathlib.Path("results"))


def _refuse_paper_preset(link, writes, allowed: bool) -> None:
    """The paper preset is unstable at the motor lags of a real Crazyflie (65 ms and more):
    it flies on a vehicle only with --allow-paper-preset."""
    from ..link import LinkError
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
    from ..link import LinkError, LinkLost, ParamError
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
    from ..link import LinkError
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
        from .. import link  # noqa: F401  (a clear message if cflib is missing)
    except ImportError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_NOT_FLOWN
    if argv and argv[0] == "params":
        return params_main(argv[1:])
    return fly_main(argv)


if __name__ == "__main__":
    sys.exit(main())
