"""CI gate on the controller's cost on the Crazyflie's Cortex-M4 (README, "What it costs").

Deterministic figures only, no timing. Two bare-metal images of tools/emu run in unicorn over
the manoeuvre stream (bench/manoeuvre_inputs.bin: yaw sweep +-30 deg, tilt cone, mixer
saturation): hgdo as flown (controllerOutOfTree: the adapter and the core with the firmware's
flags, on the ARM layout of the firmware types) and hgdo_step alone. For each, the worst full
tick, the worst skipped tick, the mean per 1 kHz tick, and the emulator's high cycle estimate of
the worst full tick and of the mean tick must stay within bench/budget.json (measured + the
stated margin; re-baseline with `hgdo-bench --write-budget`). The estimate catches a change
that keeps the instruction count but costs cycles (a division for a multiplication). No
double-precision routine may execute. The figures are printed (pytest -s shows them).

With a crazyflie-firmware checkout (CRAZYFLIE_BASE, or ../crazyflie-firmware next to this
checkout), `hgdo-bench --firmware` is run and its stock-controller rows checked; skipped
otherwise (CI has none). Cost in CI: about 25 s (two image builds, 2 x 9000 emulated ticks).

Needs cmake, arm-none-eabi-gcc + newlib (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)
and the Python packages unicorn, capstone, pyelftools; skipped with the reason when missing.
"""
import json
import math
import os
import pathlib

import pytest

from hgdo import bench

ROOT = pathlib.Path(__file__).resolve().parents[1]
BUDGET = json.loads((ROOT / "bench" / "budget.json").read_text())
MISSING = bench._m4_missing()
pytestmark = pytest.mark.skipif(bool(MISSING), reason="cost gate needs " + ", ".join(MISSING))

# The issue-12 targets (as flown), printed with the distance to go; a target joins the gate
# once met (REACHED_TARGETS): the skipped tick since the third round (52), the mean and the
# full tick since the fifth (386 and 1186 on this stream).
TARGETS = {"mean_insns_per_tick": 400, "full_tick_insns": 1200, "skipped_tick_insns": 60}
REACHED_TARGETS = ("mean_insns_per_tick", "full_tick_insns", "skipped_tick_insns")


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    build = tmp_path_factory.mktemp("m4")
    return bench.gate_figures(ROOT, build, BUDGET["ticks"])


def _report(name: str, row: dict, budget: dict) -> str:
    return "\n".join(f"  {name}.{k}: {row[k]:.1f} (budget {budget[k]})"
                     for k in bench.BUDGET_KEYS + ("stack_bytes",))


def test_counting_is_exact_on_a_known_loop(figures):
    expected, block, naive = figures["known_loop"]
    print(f"\nemu_known_loop(10): expected {expected}, block-hook count {block}, "
          f"per-instruction hook {naive} (undercounts failed IT-block instructions)")
    assert block == expected


def test_the_gate_replays_the_budgeted_stream(figures):
    assert figures["stream"] == BUDGET["stream"] and figures["ticks"] == BUDGET["ticks"]
    # every tick kind occurs (a stream or rate change that removed one would blind the gate)
    for row in ("as_flown", "core"):
        for kind in bench.KINDS:
            assert figures[row][f"{kind}_tick_count"] > 0, (row, kind)


@pytest.mark.parametrize("row", ["as_flown", "core"])
def test_instruction_budget(figures, row):
    v, b = figures[row], BUDGET[row]
    print(f"\n{row} (emulated Cortex-M4, {figures['ticks']} ticks of {figures['stream']}):\n"
          + _report(row, v, b))
    if row == "as_flown":
        print("  issue-12 targets: " + ", ".join(
            f"{k} <= {t} (now {v[k]:.0f}, {'reached' if v[k] <= t else 'not yet reached'})"
            for k, t in TARGETS.items()))
    if row == "as_flown":
        for k in REACHED_TARGETS:
            assert v[k] <= TARGETS[k], f"{k}: the reached issue-12 target was lost"
    assert v["full_tick_insns"] <= b["full_tick_insns"], "the worst full tick went over"
    assert v["skipped_tick_insns"] <= b["skipped_tick_insns"], "the worst skipped tick went over"
    assert v["mean_insns_per_tick"] <= b["mean_insns_per_tick"], "the 1 kHz mean went over"


@pytest.mark.parametrize("row", ["as_flown", "core"])
def test_cycle_estimate_budget(figures, row):
    v, b = figures[row], BUDGET[row]
    assert v["full_tick_cycles_hi"] <= b["full_tick_cycles_hi"], \
        "the estimated cycles of the worst full tick went over"
    assert v["mean_cycles_per_tick_hi"] <= b["mean_cycles_per_tick_hi"], \
        "the estimated cycles per 1 kHz tick went over"


def test_budget_is_the_measurement_plus_the_stated_margin():
    # budget.json is written by `hgdo-bench --write-budget`; a hand-loosened figure fails here
    assert BUDGET["margin"] == bench.BUDGET_MARGIN
    for row in ("as_flown", "core"):
        m = BUDGET["measured"][row]
        for k in bench.BUDGET_KEYS:
            assert BUDGET[row][k] == math.ceil(m[k] * (1 + bench.BUDGET_MARGIN)), (row, k)
        assert BUDGET[row]["stack_bytes"] == m["stack_bytes"] + bench.STACK_MARGIN_BYTES


def test_no_soft_float_executed(figures):
    print(f"\ndouble-precision routines linked: {figures['double_routines_linked'] or 'none'}; "
          f"executed: as flown {figures['as_flown']['double_routines_executed'] or 'none'}, "
          f"core {figures['core']['double_routines_executed'] or 'none'}")
    assert figures["as_flown"]["double_routines_executed"] == {}
    assert figures["core"]["double_routines_executed"] == {}


def test_stack_fits_the_stabilizer_task(figures):
    # the firmware's stabilizer task has an 1800-byte stack shared with the estimator's calls
    for row in ("as_flown", "core"):
        assert 0 < figures[row]["stack_bytes"] <= BUDGET[row]["stack_bytes"], row


def _firmware_tree():
    base = os.environ.get("CRAZYFLIE_BASE")
    for p in ([pathlib.Path(base)] if base else []) + [ROOT.parent / "crazyflie-firmware"]:
        if (p / "src" / "modules" / "src" / "controller" / "controller_pid.c").exists():
            return p
    return None


@pytest.mark.skipif(_firmware_tree() is None,
                    reason="no crazyflie-firmware checkout (CRAZYFLIE_BASE or ../crazyflie-firmware)")
def test_bench_counts_the_stock_controllers_beside_hgdo(tmp_path, capsys):
    out = tmp_path / "cost.json"
    assert bench.main(["--no-host", "--variants", "hgdo", "--qemu-ticks", "0", "--ticks",
                       "2000", "--quiet", "--build", str(tmp_path / "build"), "--json", str(out),
                       "--firmware", str(_firmware_tree())]) == 0
    text = capsys.readouterr().out
    report = json.loads(out.read_text())
    stock = report["stock"]["controllers"]
    assert sorted(stock) == sorted(["PID", "Mellinger", "INDI", "Brescianini", "Lee"])
    for name, row in stock.items():
        assert f"{name} (stock)" in text
        # each ran on every tick and did its loops on the full ticks (more than when skipping)
        assert row["ticks"] == 2000 and row["full_tick_insns"] > row["skipped_tick_insns"] > 0
        # it flew the stream: a control mode the power distribution takes, and thrust on
        # (almost) every tick after start-up; a controller left idle (a wrong setpoint mode,
        # a failed init) would count few instructions and ask for no thrust
        assert set(row["control_modes"]) <= {0, 1, 2}
        assert row["thrust_on_fraction"] > 0.99, name
    for row in ("as_flown", "core"):
        for key in ("full_tick_insns", "inner_tick_insns", "skipped_tick_insns",
                    "mean_insns_per_tick", "stack_bytes", "full_tick_cycles_hi",
                    "mean_cycles_per_tick_hi"):
            assert key in report[row], (row, key)
    # as flown includes the core: more than hgdo_step alone on every tick that runs a loop
    # (a skipped tick is the exception: the adapter holds it inline without calling
    # hgdo_step, hgdo_hold_unread_tick, so it may cost less than the core's own skipped tick)
    for key in ("full_tick_insns", "inner_tick_insns", "mean_insns_per_tick"):
        assert report["as_flown"][key] > report["core"][key], key
    assert report["as_flown"]["skipped_tick_insns"] > 0
    assert report["stock"]["firmware_commit"] != "unknown"
