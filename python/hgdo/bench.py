"""hgdo-bench: what the controller costs, on this PC and on the Crazyflie's Cortex-M4.

One command runs every figure of the README section "What it costs" and prints one table per part, with the machine,
the compilers, the flags and the git commit in the header, and writes all of it as JSON:

* Cortex-M4 (emulated, exact; tools/emu): the code that flies, ``controllerOutOfTree`` (the
  firmware adapter and the core with the firmware's flags, on the vehicle's ARM layout of the
  firmware types), and ``hgdo_step`` alone, over the recorded manoeuvre stream
  (bench/manoeuvre_inputs.bin: yaw sweep, tilt cone, mixer saturation): instructions of the
  worst full / inner-only / skipped tick and per 1 kHz tick, an *estimated* cycle range from
  the Cortex-M4 TRM timings, microseconds at 168 MHz, where the instructions go, soft-float
  check, sizes and stack; cross-checked against QEMU (netduinoplus2) when qemu-system-arm is
  installed. JSON: ``as_flown.*`` and ``core.*`` (full_tick_insns, inner_tick_insns,
  skipped_tick_insns, mean_insns_per_tick, stack_bytes, *_cycles_lo/hi). The core runs for
  every variant the core offers (observers, mixers, rates).
* ``--firmware DIR`` (a crazyflie-firmware checkout, as CRAZYFLIE_BASE): the stock controllers
  (PID, Mellinger, INDI, Brescianini, Lee) built from it with its own flags in a temporary
  folder and counted on the same stream through the firmware's entry points, beside hgdo.
* host (C): ``bench_step`` (core at -O2) and ``bench_step_os`` (core at the firmware's -Os)
  replay bench/flight_inputs.bin and time full / inner-only / skipped ticks and each module
  alone, min / median / p99 ns over >= 1e5 samples each. Host timings are noisy (shared
  machine, frequency scaling) and are never gated.
* host (Python): one cffi call of hgdo_step, one ``Controller.step`` (with and without the
  copy), the array steps (``bind_step``, ``step_into``), ``ControllerArray`` per vehicle-tick
  over 1000 vehicles, and the throughput of ``Controller.run_batch``.

``--write-budget`` re-measures the figures the CI gate checks (tests/test_cost_budget.py) and
rewrites bench/budget.json (measured + 3 %). Sources: a checkout (found from the current
folder, or ``--source``), else the copy shipped with the installed package (Cortex-M4 and
Python parts only). Needs cmake and a C compiler; the Cortex-M4 part needs arm-none-eabi-gcc +
newlib and the ``[bench]`` extra (unicorn, capstone, pyelftools).

The benchmark is its own concern: it may import ``hgdo.controller`` only (the command line is
``hgdo.cli.bench``); its line count is the build, emulation and report steps in one place.
"""
from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import math
import os
import pathlib
import platform
import re
import shutil
import subprocess
import tempfile
import sys
import time
from typing import Dict, List, Optional, Sequence

import numpy as np

# name -> overrides of the "crazyflie" preset (hgdo.Params.replace keywords)
VARIANTS: Dict[str, dict] = {
    "hgdo": {},
    "smc_only": {"observer": "off"},
    "ude": {"observer": "ude"},
    "eso": {"observer": "eso"},
    "plus_mixer": {"mixer": "plus_paper"},
    "all_500hz": {"outer_rate_hz": 500},
}
VARIANT_TEXT = {
    "hgdo": "HGDO, X mixer + desat, 100/500 Hz (default)",
    "smc_only": "SMC only (observer off)",
    "ude": "UDE observer",
    "eso": "ESO observer",
    "plus_mixer": "'+' mixer, clip only",
    "all_500hz": "all loops at 500 Hz",
}
CPU_HZ = 168e6
# the recorded input streams (bench/make_inputs.py): the Cortex-M4 tables and the CI gate run
# the manoeuvre (yaw sweep, tilt, saturation), the host timings the lemniscate
STREAM_FILES = {"manoeuvre": "bench/manoeuvre_inputs.bin", "lemniscate": "bench/flight_inputs.bin"}
KINDS = ("full", "inner", "skipped")
KIND_TEXT = {"full": "full tick", "inner": "inner-only", "skipped": "skipped"}


# ---- environment ---------------------------------------------------------------------------

PACKAGED_SOURCE = pathlib.Path(__file__).resolve().parent / "_bench_source"


def is_checkout(p: pathlib.Path) -> bool:
    return (p / "csrc" / "hgdo.h").exists() and (p / "bench" / "bench_step.c").exists()


def is_packaged(p: pathlib.Path) -> bool:
    """The sources setup.py ships with an installed package: the Cortex-M4 part only (the host
    C benchmarks build the whole tree)."""
    return (p / "PACKAGED").exists()


def find_source(explicit: Optional[pathlib.Path]) -> pathlib.Path:
    """The checkout: --source, else the current folder or a parent, else this package's
    checkout (editable install), else the sources shipped with the installed package."""
    if explicit is not None:
        if not is_checkout(explicit):
            raise SystemExit(f"hgdo-bench: --source {explicit} is not an hgdo checkout "
                             "(no csrc/hgdo.h, bench/bench_step.c)")
        return explicit.resolve()
    for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents,
              pathlib.Path(__file__).resolve().parents[2]]:
        if is_checkout(p):
            return p.resolve()
    if (PACKAGED_SOURCE / "csrc" / "hgdo.h").exists():
        return PACKAGED_SOURCE
    raise SystemExit("hgdo-bench: no hgdo sources found: run it from a checkout or pass "
                     "--source DIR (git clone the hgdo repository; pip install '.[bench]')")


def _first_line(cmd: Sequence[str]) -> str:
    try:
        out = subprocess.run(list(cmd), capture_output=True, text=True, check=True).stdout
        return out.splitlines()[0].strip() if out else "?"
    except (OSError, subprocess.CalledProcessError):
        return "not found"


def _cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git(source: pathlib.Path) -> str:
    if is_packaged(source):
        return f"installed package hgdo {_pkg_version('hgdo')} (sources shipped with it)"
    try:
        rev = subprocess.run(["git", "-C", str(source), "rev-parse", "--short=12", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--",
                                "csrc", "bench", "tools/emu", "CMakeLists.txt", "cmake"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return rev + (" (+ local changes to the benchmarked sources)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"


def _pkg_version(name: str) -> str:
    try:
        from importlib.metadata import version
        return version(name)
    except Exception:  # noqa: BLE001 - any failure means "not installed"
        return "not installed"


def environment(source: pathlib.Path) -> dict:
    m4_flags = ""
    tc = source / "cmake" / "arm-none-eabi.cmake"
    if tc.exists():
        mo = re.search(r"set\(HGDO_M4_FLAGS(.*?)\)", tc.read_text(), re.S)
        if mo:
            m4_flags = " ".join(mo.group(1).split())
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.node()}: {_cpu_model()}, {os.cpu_count()} cores, "
                   f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "host_cc": _first_line(["cc", "--version"]),
        "target_cc": _first_line(["arm-none-eabi-gcc", "--version"]),
        "host_core_flags": "-O2 | -Os, -std=gnu11 -fno-strict-aliasing -ffp-contract=off "
                           "-fno-math-errno",
        "target_flags": f"{m4_flags} -std=gnu11 -fno-math-errno -fno-strict-aliasing "
                        "-ffp-contract=off -DCRAZYFLIE_FW, newlib-nano libc + libm",
        "git_commit": _git(source),
        "unicorn": _pkg_version("unicorn"),
        "capstone": _pkg_version("capstone"),
        "qemu": _first_line(["qemu-system-arm", "--version"]),
    }


def read_stream(source: pathlib.Path, name: str):
    """(measurements, setpoints) of a recorded stream (STREAM_FILES), recorded first if
    missing (a build output); beside the sources, or in a temporary folder if those are
    read-only (an installed package)."""
    inputs = load_module(source / "bench" / "make_inputs.py", "hgdo_bench_inputs")
    path = source / STREAM_FILES[name]
    if not path.exists() and not os.access(path.parent, os.W_OK):
        path = pathlib.Path(tempfile.gettempdir()) / "hgdo-bench-streams" / path.name
    return inputs.read(inputs.ensure(name, path))


def _params(overrides: dict):
    from hgdo import Params
    return Params.preset("crazyflie").replace(**overrides)


# ---- host, C -------------------------------------------------------------------------------

def build_host(source: pathlib.Path, build: pathlib.Path) -> None:
    if not (build / "CMakeCache.txt").exists():
        subprocess.run(["cmake", "-S", str(source), "-B", str(build),
                        "-DCMAKE_BUILD_TYPE=Release"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(build), "-j2", "--target", "bench_step",
                    "bench_step_os"], check=True, stdout=subprocess.DEVNULL)


def host_c(build: pathlib.Path, variants: Sequence[str], samples: int) -> dict:
    from hgdo.controller.params import MIXERS, OBSERVERS
    results: dict = {}
    for name in variants:
        p = _params(VARIANTS[name])
        args = ["--json", "--samples", str(samples),
                "--observer", str(OBSERVERS[p.observer] if isinstance(p.observer, str)
                                  else p.observer),
                "--mixer", str(MIXERS[p.mixer] if isinstance(p.mixer, str) else p.mixer),
                "--outer-hz", str(p.outer_rate_hz)]
        results[name] = {}
        for exe, opt in (("bench_step", "O2"), ("bench_step_os", "Os")):
            out = subprocess.run([str(build / exe)] + args, capture_output=True, text=True,
                                 check=True).stdout
            results[name][opt] = json.loads(out)
    return results


# ---- host, Python --------------------------------------------------------------------------

def host_python(meas: np.ndarray, sps: np.ndarray, calls: int) -> dict:
    """ns per cffi call of hgdo_step, per Controller.step, and run_batch ticks per second."""
    import hgdo
    from hgdo.controller.core import ffi, lib, params_to_c
    ctrl_c = ffi.new("hgdo_controller_t *")
    lib.hgdo_init(ctrl_c, params_to_c(_params({})))
    m = ffi.new("hgdo_measurement_t *")
    s = ffi.new("hgdo_setpoint_t *")
    o = ffi.new("hgdo_output_t *")
    ffi.buffer(m)[:] = meas[100].tobytes()
    ffi.buffer(s)[:] = sps[100].tobytes()
    step = lib.hgdo_step

    def best_of(fn, n: int, repeats: int = 5) -> float:
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter_ns()
            fn(n)
            best = min(best, (time.perf_counter_ns() - t0) / n)
        return best

    def raw(n: int) -> None:
        for tick in range(1, n + 1):  # ticks 1..n: the 1 kHz mix of tick kinds
            step(ctrl_c, m, s, tick, o)

    def loop_only(n: int) -> None:
        for tick in range(1, n + 1):
            pass

    ctrl = hgdo.Controller(_params({}))
    mm = hgdo.Measurement(position_m=tuple(meas[100]["position_m"]),
                          velocity_mps=tuple(meas[100]["velocity_mps"]),
                          eta_rad=tuple(meas[100]["eta_rad"]),
                          gyro_radps=tuple(meas[100]["gyro_radps"]))
    sp = hgdo.Setpoint.hover((0.0, 0.0, 0.5))

    def wrapped(n: int) -> None:
        for tick in range(1, n + 1):
            ctrl.step(mm, sp, tick)

    def wrapped_no_copy(n: int) -> None:
        for tick in range(1, n + 1):
            ctrl.step(mm, sp, tick, copy=False)

    # the array steps (hgdo.controller.arrays): preallocated numpy records, no conversion
    m_rec, s_rec = meas[100:101].copy(), sps[100:101].copy()
    o_rec = np.zeros(1, dtype=hgdo.OUTPUT_DTYPE)
    bound = hgdo.bind_step(hgdo.Controller(_params({})), m_rec, s_rec, o_rec)
    into_ctrl = hgdo.Controller(_params({}))

    def bound_step(n: int) -> None:
        for tick in range(1, n + 1):
            bound(tick)

    def step_into(n: int) -> None:
        for tick in range(1, n + 1):
            hgdo.step_into(into_ctrl, m_rec, s_rec, tick, o_rec)

    vehicles = 1000
    fleet = hgdo.ControllerArray(_params({}), vehicles)
    fleet_meas = np.repeat(meas[100:101], vehicles)
    fleet_sps = np.repeat(sps[100:101], vehicles)
    fleet_out = fleet.outputs()

    def many(n: int) -> None:
        for tick in range(1, n + 1):
            fleet.step(fleet_meas, fleet_sps, tick, fleet_out)

    raw_ns = best_of(raw, calls)
    loop_ns = best_of(loop_only, calls)
    wrapped_ns = best_of(wrapped, max(calls // 10, 1000))
    no_copy_ns = best_of(wrapped_no_copy, max(calls // 10, 1000))
    bound_ns = best_of(bound_step, calls)
    into_ns = best_of(step_into, max(calls // 10, 1000))
    many_ns = best_of(many, max(calls // 1000, 20)) / vehicles
    batch = hgdo.Controller(_params({}))
    reps = 5
    best = float("inf")
    for _ in range(reps):
        batch.reset()
        t0 = time.perf_counter_ns()
        batch.run_batch(meas, sps, first_tick=1)
        best = min(best, (time.perf_counter_ns() - t0) * 1e-9)
    return {"cffi_call_ns": raw_ns, "python_loop_ns": loop_ns,
            "controller_step_ns": wrapped_ns, "controller_step_no_copy_ns": no_copy_ns,
            "bound_step_ns": bound_ns, "step_into_ns": into_ns, "many_vehicles": vehicles,
            "many_ns_per_vehicle_tick": many_ns, "batch_ticks": len(meas),
            "batch_ticks_per_s": len(meas) / best, "batch_ns_per_tick": best * 1e9 / len(meas)}


# ---- Cortex-M4 -----------------------------------------------------------------------------

# Per tick, the controller harness writes back the core's event flags (0 for a stock
# controller), control_t.controlMode and its four float fields (tools/emu/harness_controller.c).
CONTROLLER_TICK_DTYPE = np.dtype([("event_flags", "<u4"), ("control_mode", "<u4"),
                                  ("value", "<f4", (4,))])
FLOWN_IMAGE, FLOWN_ENTRY = "hgdo_emu_flown.elf", "controllerOutOfTree"
CORE_IMAGE, CORE_ENTRY = "hgdo_emu.elf", "hgdo_step"
STARTUP_TICKS = 10   # the first 10-tick period (start-up) is left out of every figure


def load_module(path: pathlib.Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _kind_of(flags: np.ndarray) -> np.ndarray:
    """Tick kinds from the core's event flags."""
    ran = flags & 3
    kinds = np.full(len(flags), "", dtype=object)
    kinds[ran == 3] = "full"
    kinds[ran == 2] = "inner"
    kinds[ran == 0] = "skipped"
    return kinds  # ran == 1: the first position tick (outer loop alone, off the grid)


def _kind_of_tick(n: int, first_tick: int = 1) -> np.ndarray:
    """Tick kinds from stabilizerStep, the firmware's rates: position 100 Hz, attitude 500 Hz
    (RATE_DO_EXECUTE); for the stock controllers, which report no flags."""
    step = np.arange(first_tick, first_tick + n)
    kinds = np.full(n, "skipped", dtype=object)
    kinds[step % 2 == 0] = "inner"
    kinds[step % 10 == 0] = "full"
    return kinds


def summarise(run, kinds: np.ndarray) -> dict:
    """The gated figures of one emulated run: per tick kind the worst (max) and median
    instruction count and the estimated cycles of the worst tick, the mean per 1 kHz tick over
    whole 10-tick periods, the stack. The start-up period is excluded."""
    t = np.array(run.ticks)
    lo, hi = np.array(run.cycles_lo), np.array(run.cycles_hi)
    n = len(t)
    row: dict = {"ticks": n, "stack_bytes": int(run.stack_bytes),
                 "double_routines_executed": dict(run.double_hits)}
    steady = np.zeros(n, dtype=bool)
    steady[STARTUP_TICKS:n - (n - STARTUP_TICKS) % 10] = True
    for kind in KINDS:
        sel = (kinds == kind) & steady
        if not sel.any():
            continue
        row[f"{kind}_tick_insns"] = int(t[sel].max())
        row[f"{kind}_tick_insns_median"] = int(np.median(t[sel]))
        row[f"{kind}_tick_count"] = int(sel.sum())
        row[f"{kind}_tick_cycles_lo"] = int(lo[sel].max())
        row[f"{kind}_tick_cycles_hi"] = int(hi[sel].max())
    row["mean_insns_per_tick"] = float(t[steady].mean())
    row["mean_cycles_per_tick_lo"] = float(lo[steady].mean())
    row["mean_cycles_per_tick_hi"] = float(hi[steady].mean())
    row["worst_tick_insns"] = int(t.max())
    return row


def _core_params(name: str = "hgdo") -> bytes:
    from hgdo.controller.core import ffi, params_to_c
    return bytes(ffi.buffer(params_to_c(_params(VARIANTS[name]))))


def run_flown(emulate, image, meas: np.ndarray, sps: np.ndarray, n: int):
    """controllerOutOfTree over n ticks: (run, kinds from the core's flags, per-tick output)."""
    emu = emulate.Unicorn(image, FLOWN_ENTRY)
    r = emu.run(b"", meas[:n].tobytes(), sps[:n].tobytes(), n,
                out_size=CONTROLLER_TICK_DTYPE.itemsize)
    outs = np.frombuffer(r.outputs, dtype=CONTROLLER_TICK_DTYPE)
    if r.init_status != 0 or r.failures or len(r.ticks) != n:
        raise RuntimeError(f"{FLOWN_ENTRY}: test {r.init_status}, {r.failures} unconverted "
                           f"records, {len(r.ticks)} of {n} ticks")
    return emu, r, _kind_of(outs["event_flags"]), outs


def run_core(emulate, image, meas: np.ndarray, sps: np.ndarray, n: int, variant: str = "hgdo"):
    """hgdo_step alone over n ticks: (emu, run, kinds)."""
    from hgdo.controller.core import OUTPUT_DTYPE
    emu = emulate.Unicorn(image, CORE_ENTRY)
    r = emu.run(_core_params(variant), meas[:n].tobytes(), sps[:n].tobytes(), n,
                out_size=OUTPUT_DTYPE.itemsize)
    if r.init_status != 0 or r.failures or len(r.ticks) != n:
        raise RuntimeError(f"{variant}: init {r.init_status}, {r.failures} failed, "
                           f"{len(r.ticks)} of {n} ticks")
    outs = np.frombuffer(r.outputs, dtype=OUTPUT_DTYPE)
    return emu, r, _kind_of(outs["event_flags"])


def gate_figures(source: pathlib.Path, build: pathlib.Path, ticks: int,
                 progress=lambda msg: None) -> dict:
    """What the CI gate checks (tests/test_cost_budget.py, --write-budget): the as-flown and
    core rows on the first ``ticks`` of the manoeuvre stream, and the counting check."""
    emulate = load_module(source / "tools" / "emu" / "emulate.py", "hgdo_emulate")
    meas, sps = read_stream(source, "manoeuvre")
    n = min(ticks, len(meas))
    progress("building the Cortex-M4 images (cmake, arm-none-eabi-gcc)")
    flown = emulate.Image(emulate.build_image(build, source, target=FLOWN_IMAGE))
    core = emulate.Image(emulate.build_image(build, source, target=CORE_IMAGE))
    progress(f"emulating {FLOWN_ENTRY}: {n} ticks")
    emu, r, kinds, _ = run_flown(emulate, flown, meas, sps, n)
    known = emulate.verify_known_loop(emu, 10)
    as_flown = summarise(r, kinds)
    progress(f"emulating {CORE_ENTRY}: {n} ticks")
    _, rc, kc = run_core(emulate, core, meas, sps, n)
    return {"ticks": n, "stream": STREAM_FILES["manoeuvre"], "as_flown": as_flown,
            "core": summarise(rc, kc), "known_loop": list(known),
            "double_routines_linked": sorted({f.name for f in flown.double_funcs} |
                                             {f.name for f in core.double_funcs})}


def m4_sizes(build: pathlib.Path) -> dict:
    per_object = {}
    for lib in ("libhgdo_m4.a", "libhgdo_adapter_m4.a"):
        out = subprocess.run(["arm-none-eabi-size", "-t", str(build / lib)], capture_output=True,
                             text=True, check=True).stdout.splitlines()
        for line in out[1:]:
            cols = line.split()
            if len(cols) >= 6 and cols[5] != "(TOTALS)":
                name = cols[5].split(".c.obj")[0] if ".c.obj" in cols[5] else cols[5]
                per_object[name] = {"text": int(cols[0]), "data": int(cols[1]),
                                    "bss": int(cols[2])}
    per_object["(TOTALS)"] = {k: sum(v[k] for v in per_object.values())
                              for k in ("text", "data", "bss")}
    frames = {}
    for su in build.rglob("*.su"):
        if "hgdo_m4" not in str(su) and "hgdo_adapter_m4" not in str(su):
            continue
        for line in su.read_text().splitlines():
            where, nbytes, kind = line.rsplit(None, 2)
            frames[where.split(":")[-1]] = int(nbytes)
    return {"objects": per_object, "frames": frames}


def _breakdown(emu, params: bytes, meas, sps, kinds) -> dict:
    """One full tick in detail: the difference of two runs one tick apart (self instructions
    per function)."""
    full_ticks = np.nonzero(kinds == "full")[0]
    if not len(full_ticks):
        return {}
    k = int(full_ticks[len(full_ticks) // 2]) + 1
    a = emu.run(params, meas[:k].tobytes(), sps[:k].tobytes(), k)
    b = emu.run(params, meas[:k - 1].tobytes(), sps[:k - 1].tobytes(), k - 1)
    diff = {f: a.per_function.get(f, 0) - b.per_function.get(f, 0) for f in a.per_function}
    return {"tick": k, "instructions": a.ticks[-1],
            "functions": {f: d for f, d in sorted(diff.items(), key=lambda kv: -kv[1]) if d}}


def _thrust_of(outs: np.ndarray) -> np.ndarray:
    """The collective thrust each tick's control_t asks for, in its mode's unit: legacy
    (controlMode 0: the float after three int16, i.e. value[2]), force/torque (1: thrustSi),
    force (2: the sum of the normalised motor forces)."""
    mode, v = outs["control_mode"], outs["value"]
    thrust = np.zeros(len(outs), dtype=np.float32)
    thrust[mode == 0] = v[mode == 0, 2]   # the other fields of a union member are not set
    thrust[mode == 1] = v[mode == 1, 0]
    thrust[mode == 2] = v[mode == 2].sum(axis=1)
    return thrust


def stock_rows(source: pathlib.Path, firmware: pathlib.Path, meas: np.ndarray,
               sps: np.ndarray, n: int, progress=lambda msg: None) -> dict:
    """The firmware's stock controllers, built from the checkout in a temporary folder (GPL
    code: nothing built from it is kept) and counted on the same stream."""
    import tempfile
    emulate = load_module(source / "tools" / "emu" / "emulate.py", "hgdo_emulate")
    rows: dict = {}
    with tempfile.TemporaryDirectory(prefix="hgdo-bench-fw-") as tmp:
        progress(f"building the stock controllers of {firmware} (firmware flags)")
        try:
            images = emulate.build_stock_images(firmware, pathlib.Path(tmp), source)
        except subprocess.CalledProcessError as exc:
            raise SystemExit(f"hgdo-bench: building the firmware's controllers failed: "
                             f"{' '.join(exc.cmd[-3:])}: {exc.stderr.strip().splitlines()[-1:]}")
        except FileNotFoundError as exc:
            raise SystemExit(f"hgdo-bench: --firmware: {exc}")
        kinds = _kind_of_tick(n)
        for name, elf in images.items():
            init, test, step = emulate.STOCK_CONTROLLERS[name]
            progress(f"emulating {step}: {n} ticks")
            emu = emulate.Unicorn(emulate.Image(elf), step)
            r = emu.run(b"", meas[:n].tobytes(), sps[:n].tobytes(), n,
                        out_size=CONTROLLER_TICK_DTYPE.itemsize)
            if r.init_status != 0 or len(r.ticks) != n:
                raise RuntimeError(f"{name}: {test}() {r.init_status}, {len(r.ticks)} of {n}")
            outs = np.frombuffer(r.outputs, dtype=CONTROLLER_TICK_DTYPE)
            row = summarise(r, kinds)
            row["entry"] = f"{init}() once, {step}(...) per tick"
            row["control_modes"] = sorted({int(m) for m in outs["control_mode"]})
            row["thrust_on_fraction"] = float(np.mean(_thrust_of(outs)[STARTUP_TICKS:] > 0))
            rows[name] = row
    return {"firmware": str(firmware), "firmware_commit": emulate.firmware_commit(firmware),
            "controllers": rows}


def m4(source: pathlib.Path, build: pathlib.Path, variants: Sequence[str], ticks: int,
       meas: np.ndarray, sps: np.ndarray, qemu_ticks: int, progress=lambda msg: None) -> dict:
    emulate = load_module(source / "tools" / "emu" / "emulate.py", "hgdo_emulate")
    progress("building the Cortex-M4 images (cmake, arm-none-eabi-gcc)")
    core_image = emulate.Image(emulate.build_image(build, source, target=CORE_IMAGE))
    flown_image = emulate.Image(emulate.build_image(build, source, target=FLOWN_IMAGE))
    n = min(ticks, len(meas))
    progress(f"emulating {FLOWN_ENTRY} (adapter + core): {n} ticks")
    emu_f, rf, kinds_f, outs_f = run_flown(emulate, flown_image, meas, sps, n)
    expected, block, naive = emulate.verify_known_loop(emu_f, 10)
    result: dict = {"known_loop": {"n": 10, "expected": expected, "block_hook": block,
                                   "per_instruction_hook": naive},
                    "sizes": m4_sizes(build), "variants": {},
                    "double_routines_linked": sorted({f.name for f in flown_image.double_funcs} |
                                                     {f.name for f in core_image.double_funcs})}
    flown = summarise(rf, kinds_f)
    flown["per_function_per_tick"] = {k: v / n for k, v in sorted(
        rf.per_function.items(), key=lambda kv: -kv[1])}
    progress(f"{FLOWN_ENTRY}: one full tick in detail")
    flown["full_tick_breakdown"] = _breakdown(emu_f, b"", meas, sps, kinds_f)
    result["as_flown"] = flown
    for name in variants:
        progress(f"emulating {CORE_ENTRY} ({name}): {n} ticks")
        emu, r, kinds = run_core(emulate, core_image, meas, sps, n, name)
        entry = summarise(r, kinds)
        entry["per_function_per_tick"] = {k: v / n for k, v in sorted(
            r.per_function.items(), key=lambda kv: -kv[1])}
        entry["per_class"] = r.per_class
        if name == "hgdo":
            entry["full_tick_breakdown"] = _breakdown(emu, _core_params(name), meas, sps, kinds)
        result["variants"][name] = entry
    if "hgdo" in result["variants"]:
        result["core"] = result["variants"]["hgdo"]
    if qemu_ticks and emulate.qemu_available():
        q = min(qemu_ticks, n)
        checks = {}
        for label, image, entry, params in (
                ("as_flown", flown_image, FLOWN_ENTRY, b""),
                ("core", core_image, CORE_ENTRY, _core_params(variants[0]))):
            progress(f"QEMU cross-check of {entry}: {q} ticks")
            qemu_counts = emulate.qemu_count(image, params, meas[:q].tobytes(),
                                             sps[:q].tobytes(), q, entry=entry)
            uni = emulate.Unicorn(image, entry).run(params, meas[:q].tobytes(),
                                                    sps[:q].tobytes(), q).ticks
            diffs = sum(1 for a, b in zip(qemu_counts, uni) if a != b)
            checks[label] = {"entry": entry, "ticks": q, "identical": qemu_counts == uni,
                             "ticks_differing": diffs + abs(len(qemu_counts) - len(uni)),
                             "qemu_total": sum(qemu_counts), "unicorn_total": sum(uni)}
        checks["known_loop_qemu"] = emulate.qemu_known_loop(core_image, 10)
        result["qemu_cross_check"] = checks
    else:
        result["qemu_cross_check"] = None
        result["qemu_skipped"] = ("--qemu-ticks 0" if not qemu_ticks
                                  else "qemu-system-arm not installed")
    return result


# ---- tables --------------------------------------------------------------------------------

def _table(headers: List[str], rows: List[List[str]]) -> str:
    widths = [max(len(str(r[i])) for r in [headers] + rows) for i in range(len(headers))]
    fmt = lambda r: "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w)  # noqa: E731
                              for i, (c, w) in enumerate(zip(r, widths)))
    return "\n".join([fmt(headers), "  ".join("-" * w for w in widths)] + [fmt(r) for r in rows])


def format_report(report: dict) -> str:
    env = report["environment"]
    lines = ["hgdo-bench: cost of the hgdo controller",
             f"  date      {env['date_utc']} UTC",
             f"  machine   {env['machine']}",
             f"  commit    {env['git_commit']}",
             f"  host cc   {env['host_cc']}; core flags {env['host_core_flags']}",
             f"  target cc {env['target_cc']}",
             f"  target    {env['target_flags']}",
             f"  emulator  unicorn {env['unicorn']}, capstone {env['capstone']}; "
             f"{env['qemu']}",
             f"  inputs    {report['inputs']}", ""]
    host = report.get("host_c")
    if host:
        base = host["hgdo"]
        lines.append("Host, C (ns per call; min / median / p99; noisy: a shared machine; "
                     f"timer overhead {base['O2']['timer_overhead_ns']:.0f} ns subtracted "
                     "from step samples, modules timed in blocks of 64)")
        case_text = {"full": "full tick (outer+inner+mixer)", "inner": "inner-only tick",
                     "skipped": "skipped tick", "observer": "observer alone",
                     "smc_pos": "SMC position loop alone", "smc_att": "SMC attitude loop + H",
                     "ref": "reference filter alone", "mixer": "mixer alone"}
        rows = []
        for case, text in case_text.items():
            row = [text]
            for opt in ("O2", "Os"):
                c = base[opt]["cases"][case]
                row.append(f"{c['min_ns']:.0f} / {c['median_ns']:.0f} / {c['p99_ns']:.0f}")
            rows.append(row)
        rows.append(["1 kHz mean (untimed replay)"] +
                    [f"{base[o]['mean_1khz_ns']:.0f}" for o in ("O2", "Os")])
        lines += [_table(["default variant", "-O2", "-Os (firmware)"], rows), ""]
        rows = []
        for name, v in host.items():
            rows.append([VARIANT_TEXT[name]] + [
                f"{v[o]['cases'][k]['median_ns']:.0f}" if v[o]["cases"][k] else "-"
                for o in ("O2", "Os") for k in ("full", "inner", "skipped")] + [
                f"{v[o]['mean_1khz_ns']:.0f}" for o in ("O2", "Os")])
        lines += [_table(["variant, median ns", "full O2", "inner O2", "skip O2", "full Os",
                          "inner Os", "skip Os", "1kHz O2", "1kHz Os"], rows), ""]
    py = report.get("host_python")
    if py:
        lines += ["Host, Python",
                  _table(["what", "value"], [
                      ["one cffi call of hgdo_step (ticks 1..n)", f"{py['cffi_call_ns']:.0f} ns"],
                      ["  of which the Python for-loop", f"{py['python_loop_ns']:.0f} ns"],
                      ["one Controller.step (wrapper, copies)", f"{py['controller_step_ns']:.0f} ns"],
                      ["python step cost: Controller.step(copy=False)",
                       f"{py['controller_step_no_copy_ns']:.0f} ns"],
                      ["python step cost: arrays, bind_step (preallocated records)",
                       f"{py['bound_step_ns']:.0f} ns"],
                      ["python step cost: arrays, step_into (records per call)",
                       f"{py['step_into_ns']:.0f} ns"],
                      [f"python step cost: ControllerArray, {py['many_vehicles']}-vehicle "
                       "batch, per vehicle-tick", f"{py['many_ns_per_vehicle_tick']:.0f} ns"],
                      [f"Controller.run_batch, {py['batch_ticks']} ticks",
                       f"{py['batch_ticks_per_s'] / 1e6:.2f} M ticks/s "
                       f"({py['batch_ns_per_tick']:.0f} ns/tick)"]]), ""]
    m4r = report.get("m4")
    if m4r:
        lines += format_m4(m4r, report.get("stock"))
    return "\n".join(lines)


def _cost_row(label: str, v: dict) -> List[str]:
    def cell(kind: str) -> str:
        return str(v[f"{kind}_tick_insns"]) if f"{kind}_tick_insns" in v else "-"
    return [label, cell("full"), cell("inner"), cell("skipped"),
            f"{v['mean_insns_per_tick']:.0f}",
            f"{v['full_tick_cycles_lo']}-{v['full_tick_cycles_hi']}",
            f"{v['full_tick_cycles_hi'] / CPU_HZ * 1e6:.1f}",
            f"{v['mean_cycles_per_tick_lo']:.0f}-{v['mean_cycles_per_tick_hi']:.0f}",
            f"{v['mean_cycles_per_tick_hi'] / CPU_HZ * 1e6:.2f}",
            "none" if not v["double_routines_executed"] else "executed", str(v["stack_bytes"])]


COST_HEADERS = ["controller (instructions)", "full", "inner", "skipped", "mean/tick",
                "full cyc est", "full us", "mean cyc est", "mean us", "soft-float", "stack B"]


def format_m4(m4r: dict, stock: Optional[dict]) -> List[str]:
    kl = m4r["known_loop"]
    a = m4r["as_flown"]
    lines = ["Cortex-M4, emulated (instructions exact; cycles an ESTIMATE from the TRM's "
             "per-instruction timings, no flash wait states; us at 168 MHz from the high "
             "estimate). full / inner / skipped: the worst tick of that kind; mean: per 1 kHz "
             f"tick; stream {m4r['stream']}, {a['ticks']} ticks",
             f"  counting check: emu_known_loop(10) = {kl['expected']} instructions, "
             f"block hook {kl['block_hook']}, per-instruction hook "
             f"{kl['per_instruction_hook']} (misses failed IT-block instructions)"]
    q = m4r.get("qemu_cross_check")
    if q:
        for label in ("as_flown", "core"):
            c = q[label]
            lines.append(f"  QEMU cross-check of {c['entry']} ({c['ticks']} ticks): "
                         f"{'identical per tick' if c['identical'] else 'DIFFERENT'} "
                         f"({c['qemu_total']} vs {c['unicorn_total']} instructions)")
        lines.append(f"  known loop under QEMU: {q['known_loop_qemu']}")
    else:
        lines.append(f"  QEMU cross-check: skipped ({m4r.get('qemu_skipped', 'not run')})")
    rows = [_cost_row("hgdo as flown: controllerOutOfTree", a)]
    if "core" in m4r:
        rows.append(_cost_row("hgdo_step alone (the core)", m4r["core"]))
    if stock:
        for name, v in sorted(stock["controllers"].items(),
                              key=lambda kv: kv[1]["mean_insns_per_tick"]):
            rows.append(_cost_row(f"{name} (stock)", v))
    lines += [_table(COST_HEADERS, rows)]
    if stock:
        lines.append(f"  stock controllers: {stock['firmware']} at {stock['firmware_commit']}, "
                     "built with the firmware's flags, called through the entry points of its "
                     "controller table; tick kinds by stabilizerStep (position 100 Hz, "
                     "attitude 500 Hz)")
    else:
        lines.append("  (the firmware's stock controllers beside these: hgdo-bench --firmware "
                     "DIR, a crazyflie-firmware checkout)")
    lines.append("")
    rows = []
    for name, v in m4r["variants"].items():
        r = _cost_row(VARIANT_TEXT[name], v)
        rows.append(r)
    if rows:
        lines += ["hgdo_step alone, per core variant", _table(
            ["variant (instructions)"] + COST_HEADERS[1:], rows), ""]
    for label, v in (("as flown (controllerOutOfTree)", a),
                     ("hgdo_step alone", m4r.get("core"))):
        if not v or not v.get("full_tick_breakdown"):
            continue
        b = v["full_tick_breakdown"]
        per = v["per_function_per_tick"]
        names = list(b["functions"])[:14]
        rows = [[f, b["functions"][f], f"{per.get(f, 0.0):.1f}"] for f in names]
        lines += [f"Where the instructions go, {label}: one full tick (tick {b['tick']}, "
                  f"{b['instructions']} instructions) and the 1 kHz average",
                  _table(["function (self)", "full tick", "per 1 kHz tick"], rows), ""]
    s = m4r["sizes"]
    objs = s["objects"]
    tot = objs.get("(TOTALS)", {})
    parts = [f"{k} {v['text']}" for k, v in objs.items() if k != "(TOTALS)"]
    frames = s["frames"]
    lines += ["Cortex-M4 memory (the firmware's objects: libhgdo_m4.a, libhgdo_adapter_m4.a)",
              f"  .text {tot.get('text', '?')} B ({', '.join(parts)}), .data "
              f"{tot.get('data', '?')} B, .bss {tot.get('bss', '?')} B",
              f"  stack: frames controllerOutOfTree {frames.get('controllerOutOfTree', '?')} B, "
              f"hgdo_step {frames.get('hgdo_step', '?')} B (-fstack-usage); measured worst "
              f"case with callees (libm included): as flown {a['stack_bytes']} B, core "
              f"{m4r.get('core', {}).get('stack_bytes', '?')} B",
              f"  double-precision routines linked into the images: "
              f"{', '.join(m4r['double_routines_linked']) or 'none'}", ""]
    return lines


# ---- the CI gate's budget ------------------------------------------------------------------

BUDGET_MARGIN = 0.03      # budgets = measured x 1.03, rounded up (stack: + 64 B)
STACK_MARGIN_BYTES = 64
BUDGET_KEYS = ("full_tick_insns", "skipped_tick_insns", "mean_insns_per_tick",
               "full_tick_cycles_hi", "mean_cycles_per_tick_hi")


def budget_from(figures: dict, commit: str) -> dict:
    """bench/budget.json from gate_figures(): each gated figure of the as-flown and core rows
    plus BUDGET_MARGIN, with the measured values beside them."""
    budget: dict = {
        "note": "CI gate of tests/test_cost_budget.py: emulated Cortex-M4 (tools/emu, firmware "
                "flags, newlib-nano) on the first 'ticks' of the stream; as_flown is "
                "controllerOutOfTree (adapter + core), core is hgdo_step alone (crazyflie "
                "preset). *_tick_insns: the worst tick of that kind; mean_*: per 1 kHz tick; "
                "*_cycles_hi: the high cycle estimate. Budget = measured x "
                f"{1 + BUDGET_MARGIN:g} rounded up, stack + {STACK_MARGIN_BYTES} B. Counts are "
                "deterministic: a change is a change of the code path or the compiler. "
                "Re-baseline with `hgdo-bench --write-budget` and say why in the commit.",
        "stream": figures["stream"], "ticks": figures["ticks"], "margin": BUDGET_MARGIN,
        "measured_at": commit, "measured": {}}
    for row in ("as_flown", "core"):
        v = figures[row]
        budget[row] = {k: int(math.ceil(v[k] * (1 + BUDGET_MARGIN))) for k in BUDGET_KEYS}
        budget[row]["stack_bytes"] = v["stack_bytes"] + STACK_MARGIN_BYTES
        budget["measured"][row] = {k: v[k] for k in BUDGET_KEYS + ("stack_bytes",)}
    return budget


# ---- command line --------------------------------------------------------------------------

class Progress:
    """One line per step on stderr, with the time since the start."""

    def __init__(self, quiet: bool = False):
        self.t0 = time.monotonic()
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(f"hgdo-bench [{time.monotonic() - self.t0:5.1f} s] {msg} ...", file=sys.stderr,
                  flush=True)


def _m4_missing() -> List[str]:
    missing = [t for t in ("arm-none-eabi-gcc", "cmake") if shutil.which(t) is None]
    return missing + [m for m in ("unicorn", "capstone", "elftools")
                      if importlib.util.find_spec(m) is None]


M4_HOWTO = ("apt: cmake gcc-arm-none-eabi libnewlib-arm-none-eabi; pip: 'hgdo[bench]' "
            "(unicorn capstone pyelftools)")


def write_budget(source: pathlib.Path, build: pathlib.Path, path: pathlib.Path,
                 progress) -> int:
    missing = _m4_missing()
    if missing:
        raise SystemExit(f"hgdo-bench: --write-budget needs {' '.join(missing)} ({M4_HOWTO})")
    ticks = len(read_stream(source, "manoeuvre")[0])
    figures = gate_figures(source, build, ticks, progress)
    old = json.loads(path.read_text()) if path.exists() else {}
    budget = budget_from(figures, _git(source))
    path.write_text(json.dumps(budget, indent=1) + "\n")
    for row in ("as_flown", "core"):
        for k in BUDGET_KEYS + ("stack_bytes",):
            before = old.get(row, {}).get(k, "-") if isinstance(old.get(row), dict) else "-"
            print(f"{row}.{k}: measured {budget['measured'][row][k]:.1f}, budget {before} -> "
                  f"{budget[row][k]}")
    print(f"(budget written to {path})")
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="hgdo-bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", type=pathlib.Path, help="hgdo checkout (default: found)")
    ap.add_argument("--build", type=pathlib.Path,
                    help="build folder (default: <source>/build-bench)")
    ap.add_argument("--json", type=pathlib.Path, default=None,
                    help="write the figures here (default: <source>/results/cost.json)")
    ap.add_argument("--firmware", type=pathlib.Path, default=None, metavar="DIR",
                    help="a crazyflie-firmware checkout (CRAZYFLIE_BASE): also count its "
                         "stock controllers (PID, Mellinger, INDI, Brescianini, Lee)")
    ap.add_argument("--write-budget", action="store_true",
                    help="measure the gated figures and rewrite bench/budget.json (the CI "
                         "gate's budgets = measured + 3 %%), then stop")
    ap.add_argument("--samples", type=int, default=100000, help="host samples per case")
    ap.add_argument("--ticks", type=int, default=9000, help="emulated ticks per run")
    ap.add_argument("--qemu-ticks", type=int, default=300, help="ticks cross-checked in QEMU")
    ap.add_argument("--variants", default=",".join(VARIANTS),
                    help=f"comma-separated subset of {','.join(VARIANTS)}")
    ap.add_argument("--quick", action="store_true",
                    help="2000 emulated ticks, 20000 host samples (a smoke run)")
    ap.add_argument("--no-host", action="store_true")
    ap.add_argument("--no-m4", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = ap.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        if v not in VARIANTS:
            ap.error(f"unknown variant {v!r} (one of {', '.join(VARIANTS)})")
    if args.ticks < 20 or args.samples < 1 or args.qemu_ticks < 0:
        ap.error("--ticks must be >= 20, --samples >= 1, --qemu-ticks >= 0")
    if args.quick:
        args.samples, args.ticks = min(args.samples, 20000), min(args.ticks, 2000)
    progress = Progress(args.quiet)
    source = find_source(args.source)
    packaged = is_packaged(source)
    if args.firmware is not None:
        emulate = load_module(source / "tools" / "emu" / "emulate.py", "hgdo_emulate")
        missing = [f for f in emulate.STOCK_SOURCES if not (args.firmware / f).exists()]
        if missing:
            ap.error(f"--firmware {args.firmware}: not a crazyflie-firmware checkout "
                     f"(no {missing[0]})")
    if packaged and args.write_budget:
        ap.error("--write-budget rewrites bench/budget.json of a checkout: run it there")
    if packaged and not args.no_host:
        print("hgdo-bench: host C timings skipped: they build the whole source tree (run "
              "from a checkout or pass --source DIR); Cortex-M4 and Python parts run from "
              "the installed package", file=sys.stderr)
    tmp_build = None
    if args.build is None and packaged:
        import tempfile
        tmp_build = tempfile.TemporaryDirectory(prefix="hgdo-bench-")
    build = (args.build or (pathlib.Path(tmp_build.name) if tmp_build
                            else source / "build-bench")).resolve()
    if args.write_budget:
        return write_budget(source, build / "m4", source / "bench" / "budget.json", progress)
    out = args.json or (pathlib.Path("results") if packaged else source / "results") / "cost.json"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "a"):
            pass
    except OSError as exc:
        ap.error(f"--json {out}: cannot write ({exc.strerror})")
    meas_host, sps_host = read_stream(source, "lemniscate")
    meas, sps = read_stream(source, "manoeuvre")
    report: dict = {"environment": environment(source),
                    "inputs": f"Cortex-M4: {STREAM_FILES['manoeuvre']}, {len(meas)} ticks (yaw "
                              "sweep +-30 deg, lemniscate, steps into the tilt cone and mixer "
                              f"saturation); host: {STREAM_FILES['lemniscate']}, "
                              f"{len(meas_host)} ticks (9 s lemniscate); both: realistic plant, "
                              "100 Hz estimate, noise",
                    "variants": {k: VARIANTS[k] for k in variants}}
    if args.no_m4:
        pass
    elif _m4_missing():
        print(f"hgdo-bench: Cortex-M4 part skipped: missing {' '.join(_m4_missing())} "
              f"({M4_HOWTO})", file=sys.stderr)
        if args.firmware is not None:
            raise SystemExit("hgdo-bench: --firmware needs the Cortex-M4 part")
    else:
        m4r = m4(source, build / "m4", variants, args.ticks, meas, sps, args.qemu_ticks,
                 progress)
        m4r["stream"] = STREAM_FILES["manoeuvre"]
        report["m4"] = m4r
        report["as_flown"] = m4r["as_flown"]
        if "core" in m4r:
            report["core"] = m4r["core"]
        if args.firmware is not None:
            report["stock"] = stock_rows(source, args.firmware.resolve(), meas, sps,
                                         min(args.ticks, len(meas)), progress)
    if not args.no_host:
        if not packaged:
            progress("building the host benchmarks (cmake, cc)")
            build_host(source, build / "host")
            progress("timing the core on this PC (C, -O2 and -Os)")
            report["host_c"] = host_c(build / "host", variants, args.samples)
        progress("timing the Python bindings")
        report["host_python"] = host_python(meas_host, sps_host,
                                            200000 if not args.quick else 50000)
    text = format_report(report)
    print(text)
    out.write_text(json.dumps(report, indent=1, default=str))
    print(f"(figures written to {out})")
    if tmp_build is not None:
        tmp_build.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
