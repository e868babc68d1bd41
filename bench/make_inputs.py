#!/usr/bin/env python3
"""Regenerate bench/flight_inputs.bin: the recorded input stream of the cost benchmarks.

A 9 s closed-loop flight of the paper's lemniscate on the realistic Crazyflie plant (motor lag,
drag, 100 Hz state estimate, sensor noise with seed 1, the paper's sinusoidal disturbance),
flown by the C core with the "crazyflie" preset at 1 kHz; the exact measurement and setpoint
structs the core saw on every tick are written out (float32 / int32, little-endian, the
layout of hgdo_measurement_t / hgdo_setpoint_t, which is the same on x86-64 and Cortex-M4).

The file is committed so that the instruction budget (tests/test_cost_budget.py) does not move
when a preset is retuned; the benchmarks replay it open-loop, so any parameter set can run on
it. Format (little-endian):

    offset 0   char[8]  magic "HGDOIN01"
    offset 8   uint32   n, the number of ticks (tick k + 1 is record k)
    offset 12  uint16   sizeof(hgdo_measurement_t) = 48
    offset 14  uint16   sizeof(hgdo_setpoint_t) = 60
    offset 16  n measurement records, then n setpoint records

    python bench/make_inputs.py [--ticks 9000] [--out bench/flight_inputs.bin]
"""
import argparse
import pathlib
import struct

MAGIC = b"HGDOIN01"
HEADER = struct.Struct("<8sIHH")
DEFAULT_TICKS = 9000
DEFAULT_PATH = pathlib.Path(__file__).resolve().parent / "flight_inputs.bin"


def record(ticks: int = DEFAULT_TICKS):
    """(measurements, setpoints) structured arrays of the recorded flight."""
    from hgdo import Params, sim
    from hgdo.plant import PlantParams
    flight = sim.fly(Params.preset("crazyflie"), PlantParams.crazyflie(), ticks * 1e-3,
                     sim.lemniscate, force_fn=sim.sinusoidal_force(0.029), record_inputs=True,
                     state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=1)
    return flight.measurements, flight.setpoints


def write(path: pathlib.Path, measurements, setpoints) -> None:
    n = len(measurements)
    head = HEADER.pack(MAGIC, n, measurements.dtype.itemsize, setpoints.dtype.itemsize)
    path.write_bytes(head + measurements.tobytes() + setpoints.tobytes())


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
    ap.add_argument("--ticks", type=int, default=DEFAULT_TICKS)
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_PATH)
    args = ap.parse_args()
    meas, sps = record(args.ticks)
    write(args.out, meas, sps)
    print(f"wrote {args.out}: {len(meas)} ticks, {args.out.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
