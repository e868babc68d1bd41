"""CI gate on the controller's cost on the Crazyflie's Cortex-M4 (README, "What it costs").

Deterministic figures only, no timing: the firmware's objects (the Cortex-M4 CMake build,
firmware flags, newlib-nano libm) are linked into the bare-metal image of tools/emu and run in
unicorn over the first 2 s of the recorded flight (bench/flight_inputs.bin, crazyflie preset).
The emulated instruction count of every full tick and the 1 kHz average must stay within the
committed budget (bench/budget.json: the measured figures plus a small margin, see its note),
and no double-precision routine may execute. The figures are printed (pytest -s shows them).

Needs cmake, arm-none-eabi-gcc + newlib (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)
and the Python packages unicorn, capstone, pyelftools; skipped with the reason when missing.
"""
import importlib.util
import json
import pathlib
import shutil

import numpy as np
import pytest

from hgdo.bench import load_module as _load  # the bench's own module loader

ROOT = pathlib.Path(__file__).resolve().parents[1]
BUDGET = json.loads((ROOT / "bench" / "budget.json").read_text())
MISSING = [t for t in ("cmake", "arm-none-eabi-gcc") if shutil.which(t) is None] + \
          [m for m in ("unicorn", "capstone", "elftools") if importlib.util.find_spec(m) is None]
pytestmark = pytest.mark.skipif(bool(MISSING), reason="cost gate needs " + ", ".join(MISSING))




@pytest.fixture(scope="module")
def emulation(tmp_path_factory):
    emulate = _load(ROOT / "tools" / "emu" / "emulate.py", "hgdo_emulate_gate")
    inputs = _load(ROOT / "bench" / "make_inputs.py", "hgdo_inputs_gate")
    from hgdo import Params
    from hgdo.core import OUTPUT_DTYPE, ffi, params_to_c
    elf = emulate.build_image(tmp_path_factory.mktemp("m4"), ROOT)
    image = emulate.Image(elf)
    emu = emulate.Unicorn(image)
    meas, sps = inputs.read(ROOT / "bench" / "flight_inputs.bin")
    n = BUDGET["ticks"]
    params = bytes(ffi.buffer(params_to_c(Params.preset(BUDGET["preset"]))))
    run = emu.run(params, meas[:n].tobytes(), sps[:n].tobytes(), n,
                  out_size=OUTPUT_DTYPE.itemsize)
    flags = np.frombuffer(run.outputs, dtype=OUTPUT_DTYPE)["event_flags"] & 3
    return emulate, emu, image, run, np.array(run.ticks), flags


def test_counting_is_exact_on_a_known_loop(emulation):
    emulate, emu, *_ = emulation
    expected, block, naive = emulate.verify_known_loop(emu, 10)
    print(f"\nemu_known_loop(10): expected {expected}, block-hook count {block}, "
          f"per-instruction hook {naive} (undercounts failed IT-block instructions)")
    assert block == expected


def test_instruction_budget(emulation):
    _, _, _, run, ticks, flags = emulation
    assert run.init_status == 0 and run.failures == 0 and len(ticks) == BUDGET["ticks"]
    full = ticks[flags == 3]
    inner = ticks[flags == 2]
    skipped = ticks[flags == 0]
    steady = ticks[10:len(ticks) - (len(ticks) - 10) % 10]   # whole 10-tick periods
    avg = float(steady.mean())
    print(f"\nCortex-M4 instructions per hgdo_step ({BUDGET['ticks']} ticks, "
          f"{BUDGET['preset']} preset): full tick max {full.max()} (median "
          f"{int(np.median(full))}), inner-only max {inner.max()}, skipped max "
          f"{skipped.max()}, 1 kHz average {avg:.1f}; budget: full <= "
          f"{BUDGET['full_tick_max']}, average <= {BUDGET['avg_1khz']}; stack "
          f"{run.stack_bytes} B")
    assert full.max() <= BUDGET["full_tick_max"], "a full tick went over the budget"
    assert avg <= BUDGET["avg_1khz"], "the 1 kHz average went over the budget"


def test_no_soft_float_executed(emulation):
    emulate, _, image, run, *_ = emulation
    assert emulate.is_double_routine("__aeabi_dmul") and emulate.is_double_routine("sin")
    assert not emulate.is_double_routine("sinf") and not emulate.is_double_routine("__aeabi_fmul")
    print(f"\ndouble-precision routines linked: "
          f"{[f.name for f in image.double_funcs] or 'none'}; executed: "
          f"{run.double_hits or 'none'}")
    assert run.double_hits == {}


def test_stack_fits_the_stabilizer_task(emulation):
    run = emulation[3]
    # the firmware's stabilizer task has an 1800-byte stack shared with the estimator's calls
    assert 0 < run.stack_bytes <= BUDGET["stack_bytes_max"]
