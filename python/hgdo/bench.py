"""hgdo-bench: what the controller costs, on this PC and on the Crazyflie's Cortex-M4.

One command runs every figure of the README section "What it costs" and prints one table per part, with the machine,
the compilers, the flags and the git commit in the header, and writes all of it as JSON:

* host (C): ``bench_step`` (core at -O2) and ``bench_step_os`` (core at the firmware's -Os)
  replay the recorded flight (bench/flight_inputs.bin) and time full / inner-only / skipped
  ticks and each module alone, min / median / p99 ns over >= 1e5 samples each. Host timings
  are noisy (shared machine, frequency scaling) and are never gated.
* host (Python): one cffi call of hgdo_step, one ``Controller.step`` and the throughput of
  ``Controller.run_batch``.
* Cortex-M4 (emulated, exact): the firmware's objects in a bare-metal image under unicorn
  (tools/emu/emulate.py), instructions per full / inner-only / skipped tick and per 1 kHz tick
  averaged over the recorded flight, an *estimated* cycle range from the Cortex-M4 TRM timings,
  microseconds at 168 MHz, where the instructions go, soft-float check, sizes and stack; the
  count is cross-checked against QEMU (netduinoplus2) when qemu-system-arm is installed.

Each part is run for every variant the core offers (observers, mixers, rates).

The benchmarks need the source tree (C sources, CMake, the recorded stream): run from a
checkout, or pass ``--source``. Needs cmake and a C compiler; the Cortex-M4 part needs
arm-none-eabi-gcc + newlib and the Python packages unicorn, capstone, pyelftools.
"""
from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import pathlib
import platform
import re
import shutil
import subprocess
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
KINDS = ("full", "inner", "skipped")
KIND_TEXT = {"full": "full tick", "inner": "inner-only", "skipped": "skipped"}


# ---- environment ---------------------------------------------------------------------------

def find_source(explicit: Optional[pathlib.Path]) -> pathlib.Path:
    """The checkout: --source, else the current folder or a parent, else this package's."""
    def ok(p: pathlib.Path) -> bool:
        return (p / "csrc" / "hgdo.h").exists() and (p / "bench" / "bench_step.c").exists()
    if explicit is not None:
        if not ok(explicit):
            raise SystemExit(f"hgdo-bench: {explicit} is not an hgdo checkout")
        return explicit.resolve()
    for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents,
              pathlib.Path(__file__).resolve().parents[2]]:
        if ok(p):
            return p.resolve()
    raise SystemExit("hgdo-bench: run it from an hgdo checkout or pass --source DIR "
                     "(the benchmarks build the C sources and replay bench/flight_inputs.bin)")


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
    from hgdo.params import MIXERS, OBSERVERS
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
    from hgdo.core import ffi, lib, params_to_c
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

    raw_ns = best_of(raw, calls)
    loop_ns = best_of(loop_only, calls)
    wrapped_ns = best_of(wrapped, max(calls // 10, 1000))
    batch = hgdo.Controller(_params({}))
    reps = 5
    best = float("inf")
    for _ in range(reps):
        batch.reset()
        t0 = time.perf_counter_ns()
        batch.run_batch(meas, sps, first_tick=1)
        best = min(best, (time.perf_counter_ns() - t0) * 1e-9)
    return {"cffi_call_ns": raw_ns, "python_loop_ns": loop_ns,
            "controller_step_ns": wrapped_ns, "batch_ticks": len(meas),
            "batch_ticks_per_s": len(meas) / best, "batch_ns_per_tick": best * 1e9 / len(meas)}


# ---- Cortex-M4 -----------------------------------------------------------------------------

def load_module(path: pathlib.Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _kind_of(flags: np.ndarray) -> np.ndarray:
    ran = flags & 3
    kinds = np.full(len(flags), "", dtype=object)
    kinds[ran == 3] = "full"
    kinds[ran == 2] = "inner"
    kinds[ran == 0] = "skipped"
    return kinds  # ran == 1: the first position tick (outer loop alone, off the grid)


def m4_sizes(build: pathlib.Path) -> dict:
    lib_path = build / "libhgdo_m4.a"
    out = subprocess.run(["arm-none-eabi-size", "-t", str(lib_path)], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    per_object = {}
    for line in out[1:]:
        cols = line.split()
        if len(cols) >= 6:
            name = cols[5].split(".c.obj")[0] if ".c.obj" in cols[5] else cols[5]
            per_object[name] = {"text": int(cols[0]), "data": int(cols[1]), "bss": int(cols[2])}
    frames = {}
    for su in build.rglob("*.su"):
        if "hgdo_m4" not in str(su):
            continue
        for line in su.read_text().splitlines():
            where, nbytes, kind = line.rsplit(None, 2)
            frames[where.split(":")[-1]] = int(nbytes)
    return {"objects": per_object, "frames": frames}


def m4(source: pathlib.Path, build: pathlib.Path, variants: Sequence[str], ticks: int,
       meas: np.ndarray, sps: np.ndarray, qemu_ticks: int) -> dict:
    emulate = load_module(source / "tools" / "emu" / "emulate.py", "hgdo_emulate")
    from hgdo.core import OUTPUT_DTYPE, ffi, params_to_c
    elf = emulate.build_image(build, source)
    image = emulate.Image(elf)
    emu = emulate.Unicorn(image)
    expected, block, naive = emulate.verify_known_loop(emu, 10)
    result: dict = {"known_loop": {"n": 10, "expected": expected, "block_hook": block,
                                   "per_instruction_hook": naive},
                    "sizes": m4_sizes(build), "variants": {},
                    "double_routines_linked": sorted(f.name for f in image.double_funcs)}
    n = min(ticks, len(meas))
    mb, sb = meas[:n].tobytes(), sps[:n].tobytes()
    for name in variants:
        params = bytes(ffi.buffer(params_to_c(_params(VARIANTS[name]))))
        r = emu.run(params, mb, sb, n, out_size=OUTPUT_DTYPE.itemsize)
        if r.init_status != 0 or len(r.ticks) != n:
            raise RuntimeError(f"{name}: init {r.init_status}, {len(r.ticks)} of {n} ticks")
        outs = np.frombuffer(r.outputs, dtype=OUTPUT_DTYPE)
        kinds = _kind_of(outs["event_flags"])
        t = np.array(r.ticks)
        lo, hi = np.array(r.cycles_lo), np.array(r.cycles_hi)
        entry: dict = {"ticks": n, "failures": r.failures, "stack_bytes": r.stack_bytes,
                       "double_hits": r.double_hits, "kinds": {}}
        for kind in KINDS:
            sel = kinds == kind
            if not sel.any():
                continue
            entry["kinds"][kind] = {
                "count": int(sel.sum()), "min": int(t[sel].min()),
                "median": int(np.median(t[sel])), "max": int(t[sel].max()),
                "mean": float(t[sel].mean()),
                "cycles_lo": float(lo[sel].mean()), "cycles_hi": float(hi[sel].mean()),
                "cycles_hi_max": int(hi[sel].max())}
        # the 1 kHz average over whole 10-tick periods (the first, start-up, period excluded)
        steady = slice(10, n - (n - 10) % 10)
        entry["avg_1khz"] = {"mean": float(t[steady].mean()),
                             "cycles_lo": float(lo[steady].mean()),
                             "cycles_hi": float(hi[steady].mean())}
        entry["worst_tick"] = int(t.max())
        entry["per_function_per_tick"] = {k: v / n for k, v in sorted(
            r.per_function.items(), key=lambda kv: -kv[1])}
        entry["per_class"] = r.per_class
        # one full tick in detail: the difference of two runs, one tick apart
        full_ticks = np.nonzero(kinds == "full")[0]
        k = int(full_ticks[len(full_ticks) // 2]) + 1 if len(full_ticks) else 0
        if k:
            a = emu.run(params, meas[:k].tobytes(), sps[:k].tobytes(), k)
            b = emu.run(params, meas[:k - 1].tobytes(), sps[:k - 1].tobytes(), k - 1)
            entry["full_tick_breakdown"] = {"tick": k, "instructions": a.ticks[-1], "functions": {
                f: a.per_function.get(f, 0) - b.per_function.get(f, 0)
                for f in sorted(a.per_function, key=lambda f: -(a.per_function.get(f, 0) -
                                                                 b.per_function.get(f, 0)))
                if a.per_function.get(f, 0) - b.per_function.get(f, 0)}}
        result["variants"][name] = entry
    if qemu_ticks and emulate.qemu_available():
        q = min(qemu_ticks, n)
        params = bytes(ffi.buffer(params_to_c(_params(VARIANTS[variants[0]]))))
        qemu_counts = emulate.qemu_count(image, params, meas[:q].tobytes(), sps[:q].tobytes(), q)
        uni = emu.run(params, meas[:q].tobytes(), sps[:q].tobytes(), q).ticks
        diffs = sum(1 for a, b in zip(qemu_counts, uni) if a != b)
        result["qemu_cross_check"] = {
            "variant": variants[0], "ticks": q, "identical": qemu_counts == uni,
            "ticks_differing": diffs + abs(len(qemu_counts) - len(uni)),
            "qemu_total": sum(qemu_counts), "unicorn_total": sum(uni),
            "known_loop_qemu": emulate.qemu_known_loop(image, 10)}
    else:
        result["qemu_cross_check"] = None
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
                      [f"Controller.run_batch, {py['batch_ticks']} ticks",
                       f"{py['batch_ticks_per_s'] / 1e6:.2f} M ticks/s "
                       f"({py['batch_ns_per_tick']:.0f} ns/tick)"]]), ""]
    m4r = report.get("m4")
    if m4r:
        kl = m4r["known_loop"]
        lines.append("Cortex-M4 (emulated, exact instruction counts; cycles are an ESTIMATE from "
                     "the TRM's per-instruction timings, no wait states; us at 168 MHz)")
        lines.append(f"  counting check: emu_known_loop(10) = {kl['expected']} instructions, "
                     f"block hook {kl['block_hook']}, per-instruction hook "
                     f"{kl['per_instruction_hook']} (misses failed IT-block instructions)")
        q = m4r.get("qemu_cross_check")
        if q:
            lines.append(f"  QEMU cross-check ({q['variant']}, {q['ticks']} ticks): "
                         f"{'identical per tick' if q['identical'] else 'DIFFERENT'} "
                         f"({q['qemu_total']} vs {q['unicorn_total']} instructions); "
                         f"known loop under QEMU {q['known_loop_qemu']}")
        else:
            lines.append("  QEMU cross-check: skipped (qemu-system-arm not installed)")
        rows = []
        for name, v in m4r["variants"].items():
            def cell(k):
                if k not in v["kinds"]:
                    return "-"
                return f"{v['kinds'][k]['median']}"
            a = v["avg_1khz"]
            full = v["kinds"]["full"]
            cyc = (full["cycles_lo"] + full["cycles_hi"]) / 2
            acyc_lo, acyc_hi = a["cycles_lo"], a["cycles_hi"]
            rows.append([VARIANT_TEXT[name], cell("full"), cell("inner"), cell("skipped"),
                         f"{a['mean']:.0f}", v["worst_tick"],
                         f"{full['cycles_lo']:.0f}-{full['cycles_hi']:.0f}",
                         f"{cyc / CPU_HZ * 1e6:.1f}",
                         f"{acyc_lo:.0f}-{acyc_hi:.0f}",
                         f"{(acyc_lo + acyc_hi) / 2 / CPU_HZ * 1e6:.2f}",
                         "none" if not v["double_hits"] else ",".join(v["double_hits"]),
                         v["stack_bytes"]])
        lines += [_table(["variant (instructions, median)", "full", "inner", "skipped",
                          "1kHz avg", "worst", "full cyc est", "full us", "avg cyc est",
                          "avg us", "soft-float", "stack B"], rows), ""]
        d = m4r["variants"].get("hgdo")
        if d and "full_tick_breakdown" in d:
            b = d["full_tick_breakdown"]
            per = d["per_function_per_tick"]
            names = list(b["functions"])[:14]
            rows = [[f, b["functions"][f], f"{per.get(f, 0.0):.1f}"] for f in names]
            lines += [f"Where the instructions go (default variant): one full tick (tick "
                      f"{b['tick']}, {b['instructions']} instructions) and the 1 kHz average",
                      _table(["function (self)", "full tick", "per 1 kHz tick"], rows), ""]
        s = m4r["sizes"]
        objs = s["objects"]
        tot = objs.get("(TOTALS)", {})
        core = [f"{k} {v['text']}" for k, v in objs.items() if k != "(TOTALS)"]
        frames = s["frames"]
        lines += ["Cortex-M4 memory (the firmware's objects, libhgdo_m4.a)",
                  f"  .text {tot.get('text', '?')} B ({', '.join(core)}), .data "
                  f"{tot.get('data', '?')} B, .bss {tot.get('bss', '?')} B",
                  f"  stack: hgdo_step frame {frames.get('hgdo_step', '?')} B (-fstack-usage); "
                  f"measured worst case of the step with callees (libm included) "
                  f"{max(v['stack_bytes'] for v in m4r['variants'].values())} B",
                  f"  double-precision routines linked into the image: "
                  f"{', '.join(m4r['double_routines_linked']) or 'none'}", ""]
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="hgdo-bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", type=pathlib.Path, help="hgdo checkout (default: found)")
    ap.add_argument("--build", type=pathlib.Path,
                    help="build folder (default: <source>/build-bench)")
    ap.add_argument("--json", type=pathlib.Path, default=None,
                    help="write the figures here (default: <source>/results/cost.json)")
    ap.add_argument("--samples", type=int, default=100000, help="host samples per case")
    ap.add_argument("--ticks", type=int, default=9000, help="emulated ticks per variant")
    ap.add_argument("--qemu-ticks", type=int, default=300, help="ticks cross-checked in QEMU")
    ap.add_argument("--variants", default=",".join(VARIANTS),
                    help=f"comma-separated subset of {','.join(VARIANTS)}")
    ap.add_argument("--quick", action="store_true",
                    help="2000 emulated ticks, 20000 host samples (a smoke run)")
    ap.add_argument("--no-host", action="store_true")
    ap.add_argument("--no-m4", action="store_true")
    args = ap.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        if v not in VARIANTS:
            ap.error(f"unknown variant {v!r} (one of {', '.join(VARIANTS)})")
    if args.quick:
        args.samples, args.ticks = min(args.samples, 20000), min(args.ticks, 2000)
    source = find_source(args.source)
    build = (args.build or source / "build-bench").resolve()
    sys.path.insert(0, str(source / "bench"))
    inputs_mod = load_module(source / "bench" / "make_inputs.py", "hgdo_bench_inputs")
    meas, sps = inputs_mod.read(source / "bench" / "flight_inputs.bin")
    report: dict = {"environment": environment(source),
                    "inputs": f"bench/flight_inputs.bin, {len(meas)} ticks (9 s lemniscate, "
                              "realistic plant, 100 Hz estimate, noise)",
                    "variants": {k: VARIANTS[k] for k in variants}}
    if not args.no_host:
        print("hgdo-bench: host benchmarks ...", file=sys.stderr)
        build_host(source, build / "host")
        report["host_c"] = host_c(build / "host", variants, args.samples)
        report["host_python"] = host_python(meas, sps, 200000 if not args.quick else 50000)
    if not args.no_m4:
        missing = [t for t in ("arm-none-eabi-gcc", "cmake") if shutil.which(t) is None]
        mods = [m for m in ("unicorn", "capstone", "elftools")
                if importlib.util.find_spec(m) is None]
        if missing or mods:
            print(f"hgdo-bench: Cortex-M4 part skipped: missing {' '.join(missing + mods)} "
                  "(apt: gcc-arm-none-eabi libnewlib-arm-none-eabi; pip: unicorn capstone "
                  "pyelftools)", file=sys.stderr)
        else:
            print("hgdo-bench: Cortex-M4 emulation ...", file=sys.stderr)
            report["m4"] = m4(source, build / "m4", variants, args.ticks, meas, sps,
                              args.qemu_ticks)
    text = format_report(report)
    print(text)
    out = args.json or source / "results" / "cost.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1, default=str))
    print(f"(figures written to {out})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
