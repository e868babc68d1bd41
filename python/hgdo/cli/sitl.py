"""``hgdo-sitl``: the command line of the simulated Crazyflie (``hgdo.crazyflie.sitl``)."""
from __future__ import annotations

import argparse
import math
import pathlib
import signal
import sys


from ..simulation.plant import PlantParams

from ..crazyflie.sitl import Sitl


def _parse_vec3(text: str):
    parts = [float(p) for p in text.split(",")]
    if len(parts) != 3 or not all(math.isfinite(p) for p in parts):
        raise argparse.ArgumentTypeError(f"expected three numbers FX,FY,FZ, got {text!r}")
    return tuple(parts)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hgdo-sitl",
        description="A simulated Crazyflie on udp://HOST:PORT: enough CRTP for unmodified "
                    "cflib, with the hgdo controller (through the firmware adapter) flying the "
                    "reference plant at 1 kHz in real time.")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=19850,
                    help="UDP port (default 19850, the first port cflib's UDP scan probes; "
                         "0 = any free port, printed at start)")
    ap.add_argument("--plant", choices=("crazyflie", "paper"), default="crazyflie",
                    help="reference plant parameters (default crazyflie)")
    ap.add_argument("--noise", choices=("crazyflie", "none"), default="crazyflie",
                    help="measurement noise on the state estimate and gyro (default crazyflie)")
    ap.add_argument("--state-rate", type=float, default=100.0,
                    help="rate of the state estimate [Hz] (default 100, as the Kalman filter)")
    ap.add_argument("--seed", type=int, default=0, help="noise seed")
    ap.add_argument("--disturbance", choices=("none", "paper"), default="none",
                    help="external force: the paper's sinusoidal disturbance on x, y, z")
    ap.add_argument("--force", type=_parse_vec3, default=None, metavar="FX,FY,FZ",
                    help="constant external force, world frame [N] (added to --disturbance)")
    ap.add_argument("--require-arming", action="store_true",
                    help="CONFIG_MOTORS_REQUIRE_ARMING: no auto-arming (the stock build "
                         "auto-arms)")
    ap.add_argument("--storage", type=pathlib.Path, default=None,
                    help="JSON file for persistent parameters (survives restarts; default: "
                         "in memory only)")
    ap.add_argument("--verbose", action="store_true", help="also print every parameter write")
    ap.add_argument("--stock-firmware", action="store_true",
                    help="imitate a firmware without the hgdo app: no hgdo parameter or log "
                         "group in the tables (tests hgdo-fly's firmware check)")
    ap.add_argument("--exit-after", type=float, default=None, metavar="SECONDS",
                    help="stop after this wall time (a safety net for scripts and tests)")
    ap.add_argument("--fault-link-drop-after", type=float, default=None, metavar="SECONDS",
                    help="FAULT INJECTION (tests): this long after take-off, receive and send "
                         "nothing more, as if the radio link were lost; the vehicle flies on")
    ap.add_argument("--fault-downlink-drop-after", type=float, default=None,
                    metavar="SECONDS",
                    help="FAULT INJECTION (tests): this long after take-off, send nothing more "
                         "but keep receiving (the client sees a lost link, the vehicle still "
                         "hears it)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from ..simulation import closed_loop as sim
    plant_params = PlantParams.crazyflie() if args.plant == "crazyflie" else PlantParams.paper()
    noise = sim.SensorNoise.crazyflie() if args.noise == "crazyflie" else None
    if not (args.state_rate > 0 and math.isfinite(args.state_rate)):
        build_parser().error("--state-rate must be a positive number")
    forces = []
    if args.disturbance == "paper":
        forces.append(sim.sinusoidal_force(plant_params.mass))
    if args.force is not None:
        forces.append(sim.constant_force(args.force))

    def total_force(t, forces=forces):
        return tuple(sum(f(t)[i] for f in forces) for i in range(3))

    force_fn = total_force if forces else None
    try:
        server = Sitl(args.host, args.port, plant_params=plant_params, noise=noise,
                      state_rate_hz=args.state_rate, seed=args.seed,
                      auto_arm=not args.require_arming, force_fn=force_fn,
                      storage_path=args.storage, verbose=args.verbose,
                      hgdo_tables=not args.stock_firmware,
                      link_drop_after_s=args.fault_link_drop_after,
                      downlink_drop_after_s=args.fault_downlink_drop_after,
                      exit_after_s=args.exit_after)
    except OSError as exc:
        print(f"hgdo-sitl: cannot bind udp://{args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2

    def on_signal(signum, frame):
        server.stop_event.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    server.serve_forever()
    server.sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
