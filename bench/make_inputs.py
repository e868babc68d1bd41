#!/usr/bin/env python3
"""Regenerate the recorded input streams of the cost benchmarks (bench/*.bin).

Two streams, each a 9 s closed-loop flight on the realistic Crazyflie plant (motor lag, drag,
100 Hz state estimate, sensor noise with seed 1, the paper's sinusoidal disturbance), flown by
the C core with the "crazyflie" preset at 1 kHz; the exact measurement and setpoint structs the
core saw on every tick are written out (float32 / int32, little-endian, the layout of
hgdo_measurement_t / hgdo_setpoint_t, which is the same on x86-64 and Cortex-M4):

* ``manoeuvre`` (bench/manoeuvre_inputs.bin, the stream of hgdo-bench's Cortex-M4 tables and
  of the CI gate): a lemniscate of period 6 s with the yaw setpoint sweeping +-30 deg (period
  3 s, so sinf/cosf leave their small-argument fast paths), then position steps of
  (2.0, -1.5, +0.5) m at 5 s and back down to 0.4 m below the last point at 7 s, which tilt the
  vehicle into the tilt cone and saturate the mixer (make_inputs.py --check counts the ticks);
* ``lemniscate`` (bench/flight_inputs.bin, the host benchmark bench_step's stream): the
  paper's lemniscate (period 40 s), yaw 0.

The files are build outputs (git-ignored): recorded on first use (`ensure`, about 1 s each;
hgdo-bench, the CI gate, tools/emu and tools/bit_identity.py call it) and deterministic (fixed
seeds, the C core flies). A change of the core or the preset that moves the flight moves the
stream, so the gate's budgets are re-baselined with it (`hgdo-bench --write-budget`). The
benchmarks replay them open-loop, so any parameter set can run on them. Format (little-endian):

    offset 0   char[8]  magic "HGDOIN01"
    offset 8   uint32   n, the number of ticks (tick k + 1 is record k)
    offset 12  uint16   sizeof(hgdo_measurement_t) = 48
    offset 14  uint16   sizeof(hgdo_setpoint_t) = 60
    offset 16  n measurement records, then n setpoint records

    python bench/make_inputs.py [--stream manoeuvre|lemniscate] [--ticks 9000] [--out FILE]
    python bench/make_inputs.py --check [--stream ...]   # what the stream exercises
"""
import argparse
import math
import pathlib
import struct

MAGIC = b"HGDOIN01"
HEADER = struct.Struct("<8sIHH")
DEFAULT_TICKS = 9000
HERE = pathlib.Path(__file__).resolve().parent
STREAMS = {"manoeuvre": HERE / "manoeuvre_inputs.bin", "lemniscate": HERE / "flight_inputs.bin"}
DEFAULT_PATH = STREAMS["lemniscate"]
MANOEUVRE_PATH = STREAMS["manoeuvre"]

YAW_SWEEP_RAD = math.radians(30.0)
YAW_SWEEP_PERIOD_S = 3.0
MANOEUVRE_OMEGA = 2.0 * math.pi / 6.0
# (start time [s], offset [m] from the lemniscate's point at the first step)
MANOEUVRE_STEPS = ((5.0, (2.0, -1.5, 0.5)), (7.0, (0.0, 0.0, -0.4)))


def manoeuvre(t: float):
    """The setpoint of the manoeuvre stream at time t (see the module docstring)."""
    from hgdo import Setpoint, sim
    yaw = YAW_SWEEP_RAD * math.sin(2.0 * math.pi * t / YAW_SWEEP_PERIOD_S)
    first_step = MANOEUVRE_STEPS[0][0]
    if t < first_step:
        lem = sim.lemniscate(t, omega=MANOEUVRE_OMEGA)
        return Setpoint("position", position_m=lem.position_m, velocity_mps=lem.velocity_mps,
                        acceleration_mps2=lem.acceleration_mps2, yaw_rad=yaw)
    offset = [o for start, o in MANOEUVRE_STEPS if t >= start][-1]
    base = sim.lemniscate(first_step, omega=MANOEUVRE_OMEGA).position_m
    return Setpoint("position", position_m=tuple(b + o for b, o in zip(base, offset)),
                    velocity_mps=(0.0, 0.0, 0.0), acceleration_mps2=(0.0, 0.0, 0.0),
                    yaw_rad=yaw)


def record(ticks: int = DEFAULT_TICKS, stream: str = "lemniscate"):
    """(measurements, setpoints) structured arrays of the recorded flight."""
    from hgdo import Params, sim
    from hgdo.plant import PlantParams
    setpoint_fn = manoeuvre if stream == "manoeuvre" else sim.lemniscate
    flight = sim.fly(Params.preset("crazyflie"), PlantParams.crazyflie(), ticks * 1e-3,
                     setpoint_fn, force_fn=sim.sinusoidal_force(0.029), record_inputs=True,
                     state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=1)
    return flight.measurements, flight.setpoints


def exercised(measurements, setpoints) -> dict:
    """What a stream exercises when the crazyflie preset replays it: yaw setpoint range, the
    largest attitude, and the ticks on which each limiting path of the core ran."""
    import numpy as np
    from hgdo import Controller, Params
    out = Controller(Params.preset("crazyflie")).run_batch(measurements, setpoints)
    flags = out["event_flags"]
    names = {"tilt_cone": 8, "uz_floor": 4, "thrust_clamp": 16, "mixer_rp_desat": 32,
             "mixer_yaw_desat": 64, "mixer_thrust_desat": 128, "hold": 256}
    result = {f"{k}_ticks": int(((flags & bit) != 0).sum()) for k, bit in names.items()}
    result["yaw_setpoint_deg"] = [float(np.degrees(setpoints["yaw_rad"].min())),
                                  float(np.degrees(setpoints["yaw_rad"].max()))]
    result["max_abs_angle_deg"] = [float(v) for v in
                                   np.degrees(np.abs(measurements["eta_rad"]).max(axis=0))]
    result["ticks_not_ok"] = int((out["status"] != 0).sum())
    return result


def write(path: pathlib.Path, measurements, setpoints) -> None:
    n = len(measurements)
    head = HEADER.pack(MAGIC, n, measurements.dtype.itemsize, setpoints.dtype.itemsize)
    path.write_bytes(head + measurements.tobytes() + setpoints.tobytes())


def ensure(stream: str, path: pathlib.Path = None) -> pathlib.Path:
    """The stream's file (default: its file in bench/), recorded first if it is missing."""
    path = pathlib.Path(path) if path is not None else STREAMS[stream]
    if not path.exists():
        meas, sps = record(DEFAULT_TICKS, stream)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(".partial")
        write(partial, meas, sps)
        partial.replace(path)  # whole or not at all
    return path


def read(path: pathlib.Path = DEFAULT_PATH):
    """(measurements, setpoints) as structured arrays of the core's dtypes."""
    import numpy as np
    from hgdo.core import MEASUREMENT_DTYPE, SETPOINT_DTYPE
    data = pathlib.Path(path).read_bytes()
    magic, n, msize, ssize = HEADER.unpack_from(data)
    if magic != MAGIC or msize != MEASUREMENT_DTYPE.itemsize or ssize != SETPOINT_DTYPE.itemsize:
        raise ValueError(f"{path}: not an hgdo input stream of this layout")
    off = HEADER.size
    meas = np.frombuffer(data, dtype=MEASUREMENT_DTYPE, count=n, offset=off)
    sps = np.frombuffer(data, dtype=SETPOINT_DTYPE, count=n, offset=off + n * msize)
    return meas, sps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stream", choices=sorted(STREAMS), default="manoeuvre")
    ap.add_argument("--ticks", type=int, default=DEFAULT_TICKS)
    ap.add_argument("--out", type=pathlib.Path, default=None,
                    help="default: the stream's file in bench/")
    ap.add_argument("--check", action="store_true",
                    help="print what the stream exercises (recorded first if missing)")
    args = ap.parse_args()
    out = args.out or STREAMS[args.stream]
    if args.check:
        meas, sps = read(ensure(args.stream, out))
        for key, value in exercised(meas, sps).items():
            print(f"{key}: {value}")
        return 0
    meas, sps = record(args.ticks, args.stream)
    write(out, meas, sps)
    print(f"wrote {out}: {len(meas)} ticks, {out.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
