#!/usr/bin/env python3
"""Mutation run: apply named deliberate bugs to a temporary copy of the tree, rebuild, run the
fast tests, and print which mutants the tests kill (and by which test) and which survive.

    python tools/mutants.py                 # every mutant (9-26 s each measured, 10 min all)
    python tools/mutants.py --list          # names, files and what each one breaks
    python tools/mutants.py --only tilt_cone_removed uz_floor_removed
    python tools/mutants.py --keep          # keep the temporary tree (path printed)
    python tools/mutants.py --check         # only check every pattern still matches once

Run by hand from the project's virtual environment (pip install -e '.[test]'); needs cmake and
a C compiler. The working tree is never touched: its tracked and untracked (not ignored) files
are copied to a temporary directory, where each mutant is a search/replace on the source
text. Each pattern must match exactly once in the pristine copy, so a mutant gone stale after
a source change fails loudly instead of silently testing nothing. The unmutated copy is run
first and must pass, so every failure afterwards is the mutant's doing.

Per mutant: the C unit tests (tests/c, every test_*.c, rebuilt incrementally) and the pytest
subset FAST_TESTS against both cffi extensions rebuilt from the mutated sources (PYTHONPATH
puts the copy's python/ first; checked). A mutant may name extra tests it needs (the cost
gate for a pure-cost mutant). "guard" is the test expected to kill it; the run reports
whether it did. Exit status: 0 when every mutant is killed (or explained as equivalent).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence, Tuple

ROOT = pathlib.Path(__file__).resolve().parents[1]

# The fast pytest subset (17 s unmutated, with the C tests and the rebuild): units, bindings,
# the firmware adapter without its 40 s closed-loop flight (and its frame conversion), the
# input limits, the design math, the paper's claims and the lockstep case where the clamps
# engage.
FAST_TESTS = [
    "tests/test_reference.py", "tests/test_bindings.py", "tests/test_input_limits.py",
    "tests/test_design_math.py", "tests/test_paper_claims.py", "tests/test_adapter_frames.py",
    "tests/test_firmware_adapter.py", "-k", "not test_closed_loop_through_the_adapter",
]
FAST_LOCKSTEP = ("tests/test_lockstep.py::"
                 "test_position_clamps_engage_in_lockstep_with_large_position_errors")
COST_GATE = "tests/test_cost_budget.py"

SMC = "csrc/hgdo_smc.c"
CTRL = "csrc/hgdo_controller.c"
OBS = "csrc/hgdo_observer.c"
MIX = "csrc/hgdo_mixer.c"
INTERNAL = "csrc/hgdo_internal.h"
MODULES = "csrc/hgdo_modules.h"
HEADER = "csrc/hgdo.h"
ADAPTER = "firmware_patch/src/hgdo_adapter.c"
REFERENCE = "python/hgdo/controller/reference.py"


@dataclasses.dataclass
class Mutant:
    name: str
    what: str
    edits: List[Tuple[str, str, str]]      # (path, exact old text, new text)
    guard: str                             # the test (function) expected to kill it
    extra_tests: List[str] = dataclasses.field(default_factory=list)
    equivalent: str = ""                   # why it cannot be killed, if it cannot


def m(name, what, path, old, new, guard, **kw) -> Mutant:
    return Mutant(name, what, [(path, old, new)], guard, **kw)


MUTANTS: List[Mutant] = [
    # ---- the table (issue 11) ----
    m("tilt_cone_removed", "the tilt cone never scales the horizontal command",
      MODULES, "if (horizontal > horizontal_max) {", "if (horizontal > horizontal_max && 0) {",
      "tilt_cone_keeps_direction_and_angle_is_exact"),
    m("tilt_cone_scales_only_ux", "the cone scales u_x but not u_y (direction not kept)",
      MODULES, "        u[1] *= scale;\n", "",
      "tilt_cone_keeps_direction_and_angle_is_exact"),
    m("tilt_cone_angle_doubled", "the cone's half angle is 2 tilt_max",
      CTRL, "d->tan_tilt_max = tanf(p->tilt_max_rad);",
      "d->tan_tilt_max = tanf(2.0f * p->tilt_max_rad);",
      "tilt_cone_keeps_direction_and_angle_is_exact"),
    m("uz_floor_removed", "u_z is never raised to uz_min",
      MODULES, "if (u[2] < p->uz_min_mps2) {", "if (u[2] < p->uz_min_mps2 && 0) {",
      "uz_floor_raises_uz_to_exactly_uz_min"),
    m("thrust_clamp_removed", "the collective thrust command is never clamped",
      MODULES, "if (thrust > p->thrust_max_n || thrust < p->thrust_min_n) {",
      "if (0 && (thrust > p->thrust_max_n || thrust < p->thrust_min_n)) {",
      "thrust_clamp_gives_exactly_the_limits"),
    m("velocity_limit_1e6", "the velocity plausibility limit is 1e6 m/s instead of 1e3",
      CTRL, "#define HGDO_LIMIT_VELOCITY_MPS 1.0e3f", "#define HGDO_LIMIT_VELOCITY_MPS 1.0e6f",
      "test_c_input_limits_equal_the_reference_contract"),
    Mutant("eso_l2_changed_in_c_and_reference", "ESO gain l2 2 % high, in the C and in the "
           "reference model alike",
           [(OBS, "k->eso_l2 = 1.5f * q * q * (1.0f + p) / dt_s;",
             "k->eso_l2 = 1.53f * q * q * (1.0f + p) / dt_s;"),
            (REFERENCE, "1.5 * (1.0 - p) ** 2 * (1.0 + p) / dt",
             "1.53 * (1.0 - p) ** 2 * (1.0 + p) / dt")],
           "test_eso_gains_place_a_triple_pole_at_exp_minus_dt_over_eps"),
    Mutant("reciprocals_replaced_by_divisions", "the precomputed 1/mu, 1/(4a), 1/(4 kappa), "
           "1/fmax and 1/J replaced by divisions (same results to rounding, more cycles)",
           [(MODULES, "hgdo_satf(s * d->inv_mu1[i])", "hgdo_satf(s / p->mu1[i])"),
            (MODULES, "hgdo_satf_branch(s * d->inv_mu2[i])",
             "hgdo_satf_branch(((void)d, s / p->mu2[i]))"),  # d is then otherwise unused
            (MODULES, "float roll_part = torque_nm[0] * c->derived.inv_4arm;",
             "float roll_part = torque_nm[0] / (4.0f * c->derived.mix_arm);"),
            (MODULES, "float pitch_part = torque_nm[1] * c->derived.inv_4arm;",
             "float pitch_part = torque_nm[1] / (4.0f * c->derived.mix_arm);"),
            (MODULES, "float yaw_part = torque_nm[2] * c->derived.inv_4kappa;",
             "float yaw_part = torque_nm[2] / (4.0f * c->params.thrust_to_torque_m);"),
            (MODULES, "    const float inv_fmax = c->derived.inv_motor_thrust_max;\n", ""),
            (MODULES, "motor[i] = force[i] * inv_fmax;", "motor[i] = force[i] / fmax;"),
            (CTRL, "w2[i] -= c->applied_torque_nm[i] * d->inv_inertia[i];",
             "w2[i] -= c->applied_torque_nm[i] / p->inertia_kgm2[i];")],
           # the cost gate's cycle estimate (branch cost-measure) is what catches this one;
           # the instruction count alone moves by +0.4 %, inside its 3 % margin
           "test_cycle_estimate_budget", extra_tests=[COST_GATE]),
    # ---- hgdo_controller.c ----
    m("fault_hold_one_tick_short", "the last valid output is held fault_hold_ticks - 1 ticks",
      CTRL, "if (c->fault_ticks <= c->params.fault_hold_ticks) {",
      "if (c->fault_ticks < c->params.fault_hold_ticks) {",
      "test_bad_state_never_reaches_the_motors"),
    m("yaw_setpoint_checked_against_position_limit", "the setpoint yaw may reach 1e4 rad",
      CTRL, "hgdo_magnitude_bits(sp->yaw_rad) <= angle",
      "hgdo_magnitude_bits(sp->yaw_rad) <= position",
      "test_core_input_limit_rejects_above_and_accepts_below"),
    m("null_setpoint_keeps_state", "the null setpoint zeroes the motors but resets nothing",
      CTRL, "        hgdo_reset(c);\n        hgdo_write_cut_output(out, HGDO_OK);",
      "        hgdo_write_cut_output(out, HGDO_OK);", "null_setpoint_cuts_and_resets"),
    m("motor_model_mean_weight_wrong", "the motor model's interval mean is not divided by dt/tau",
      CTRL, "d->lag_mean = -expm1f(-ratio) / ratio;", "d->lag_mean = -expm1f(-ratio);",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    m("applied_accel_not_averaged", "w1's mean of b(eta) T/m divides by n + 1, not n",
      CTRL, "w1[i] -= c->accel_sum_mps2[i] / n;", "w1[i] -= c->accel_sum_mps2[i] / (n + 1.0f);",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    # ---- hgdo_observer.c ----
    m("hgdo_rate_gain_1pct_high", "HGDO rate-increment gain c = 1.01 b/dt",
      OBS, "k->c = k->b / dt_s;", "k->c = 1.01f * k->b / dt_s;",
      "test_hgdo_error_follows_the_closed_form"),
    m("ref_filter_phi21_1pct_high", "reference filter transition phi21 1 % high",
      OBS, "k->phi21 = -decay * wn_radps * wdt;", "k->phi21 = -1.01f * decay * wn_radps * wdt;",
      "test_reference_filter_equals_the_critically_damped_step_response"),
    m("eso_l3_2pct_high", "ESO gain l3 2 % high (C only)",
      OBS, "k->eso_l3 = q * q * q / (dt_s * dt_s);",
      "k->eso_l3 = 1.02f * q * q * q / (dt_s * dt_s);",
      "test_eso_gains_place_a_triple_pole_at_exp_minus_dt_over_eps"),
    m("ude_paper_start_is_consistent", "the UDE 'paper' start z(0) = 0 becomes z(0) = x(0)",
      OBS, "const int paper_start = k->kind == HGDO_OBSERVER_UDE_PAPER;",
      "const int paper_start = 0;",
      "paper_ude_starts_at_x0_over_tau"),
    m("ref_filter_yaw_not_wrapped", "the yaw reference goes the long way round across pi",
      MODULES, "offset = hgdo_wrap_pi(offset); /* yaw: follow the short way round */",
      "/* yaw offset not wrapped */",
      "ref_filter_yaw_takes_the_short_way"),
    # ---- hgdo_smc.c ----
    m("position_boundary_layer_ignored", "sat(s1) instead of sat(s1/mu1)",
      MODULES, "p->k1[i] * hgdo_satf(s * d->inv_mu1[i])", "p->k1[i] * hgdo_satf(s)",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    m("gyroscopic_term_sign", "f2 of the roll axis with the wrong sign",
      MODULES, "f2[0] = f2_coef[0] * eta_dot[1] * eta_dot[2];",
      "f2[0] = -f2_coef[0] * eta_dot[1] * eta_dot[2];",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    m("yaw_error_not_wrapped", "the attitude law's yaw error is not wrapped to [-pi, pi]",
      MODULES, "e = hgdo_wrap_pi(e); /* yaw error the short way round */",
      "/* yaw error not wrapped */", "attitude_yaw_error_takes_the_short_way"),
    # ---- hgdo_mixer.c ----
    m("mixer_yaw_sign_m2", "M2 takes -yaw instead of +yaw",
      MODULES, "mix[1] = rp[1] + yaw_part;", "mix[1] = rp[1] - yaw_part;",
      "motor_order_and_signs_follow_the_firmware"),
    m("mixer_collective_upper_bound_halved", "the collective's upper bound counts half the top "
      "motor's share (the final clip then eats the torque)",
      MODULES, "float collective_hi = fmax - mix_max;",
      "float collective_hi = fmax - 0.5f * mix_max;",
      "collective_gives_way_so_the_top_motor_is_exactly_at_fmax"),
    m("mixer_rp_desat_overscaled", "roll/pitch desaturation scales 10 % further than needed",
      MODULES, "float scale = fmax / rp_spread;", "float scale = 0.9f * fmax / rp_spread;",
      "rp_desaturation_uses_the_whole_motor_range"),
    m("plus_mixer_yaw_torque_sign", "the '+' mixer reports the applied yaw torque negated",
      MIX, "torque_applied_nm[2] = kq_over_kt * (force[0] - force[1] + force[2] - force[3]);",
      "torque_applied_nm[2] = kq_over_kt * (force[1] - force[0] + force[3] - force[2]);",
      "plus_mixer_round_trips"),
    # ---- hgdo_internal.h and hgdo.h ----
    m("thrust_direction_paper_typo", "b(eta) y-row with the paper's sign typo (SPEC 2)",
      INTERNAL, "b[1] = t->cphi * t->sth * t->spsi - t->sphi * t->cpsi;",
      "b[1] = t->cphi * t->sth * t->spsi + t->sphi * t->cpsi;",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    m("wrap_pi_rounds_down_negative", "hgdo_wrap_pi rounds negative turns the wrong way",
      INTERNAL, "(turns >= 0.0f) ? 0.5f : -0.5f", "0.5f",
      "ref_filter_yaw_takes_the_short_way"),
    m("wrap_pi_early_return_at_half_a_turn", "hgdo_wrap_pi's early return also taken at "
      "|turns| = 0.5 - 2^-25, where the general formula wraps",
      INTERNAL, "#define HGDO_WRAP_FAST_MAX_RAD_F 0x1.921fb4p+1f",
      "#define HGDO_WRAP_FAST_MAX_RAD_F 0x1.921fb6p+1f",
      "wrap_fast_path_equals_the_formula"),
    m("mixer_top_clip_skips_dead_zone", "a mix above fmax clips the top alone even with a "
      "motor below fmin (the dead zone's test left out)",
      MODULES, "    } else if (force_lo >= fmin) {", "    } else if (1) {",
      "saturated_mixes_keep_the_dead_zone"),
    m("sincos_fast_path_drops_a_term", "the k = 0 path of hgdo_sincosf leaves out the z^4 "
      "term of cos (C3)",
      "csrc/hgdo_fastmath.h", "*cos_x = fmaf(fmaf(fmaf(fmaf(HGDO_COS_C3_F, z,",
      "*cos_x = fmaf(fmaf(fmaf(fmaf(0.0f * HGDO_COS_C3_F, z,",
      "fast_path_within_one_step_of_the_general_path"),
    m("sincos_k0_entry_bound_too_high", "the inner tick's k = 0 entry on the bit pattern also "
      "taken for 0.78 < |x| <= 0.8, where hgdo_sincosf_in_domain reduces (k = 1 above pi/4)",
      INTERNAL, "#define HGDO_SINCOS_K0_MAX_RAD 0.78f", "#define HGDO_SINCOS_K0_MAX_RAD 0.8f",
      "k0_entry_equals_hgdo_sincosf_in_domain"),
    m("atan_kernel_uncompensated", "hgdo_atan_unit with its rounding-error terms zeroed (more "
      "than the stated 0.84 ulp)",
      "csrc/hgdo_fastmath.h", "float s = fmaf(t3, a, fmaf(t3, a_lo, t3_lo * a));",
      "float s = fmaf(t3, a, 0.0f * fmaf(t3, a_lo, t3_lo * a));", "atan_kernel_on_every_float"),
    m("atan2_pio2_in_one_part", "the |y| > x branch of atan2 without pi/2's low part (more "
      "than the stated whole-domain bound of 1.67 ulp)",
      "csrc/hgdo_fastmath.h", "return pio2_hi + (pio2_lo - hgdo_atan_unit(x / y));",
      "return pio2_hi + (0.0f * pio2_lo - hgdo_atan_unit(x / y));", "atan2_whole_domain_bound"),
    m("flag_bits_collide", "HGDO_FLAG_TILT_LIMIT shares its bit with UZ_FLOOR",
      HEADER, "HGDO_FLAG_TILT_LIMIT = 8,", "HGDO_FLAG_TILT_LIMIT = 4,",
      "uz_floor_raises_uz_to_exactly_uz_min"),
    # ---- firmware_patch/src/hgdo_adapter.c ----
    m("adapter_legacy_pitch_sign", "attitude setpoints' pitch taken without the legacy sign",
      ADAPTER, "sp->eta_rad[1] = -s->attitude.pitch * DEG_TO_RAD;",
      "sp->eta_rad[1] = s->attitude.pitch * DEG_TO_RAD;",
      "test_known_attitude_proves_pitch_sign_and_quaternion_order"),
    m("adapter_quaternion_pitch_components", "pitch from the quaternion's x and y swapped",
      ADAPTER, "float sin_pitch = 2.0f * (w * y - z * x);",
      "float sin_pitch = 2.0f * (w * x - z * y);",
      "test_quaternion_attitude_setpoint_gives_its_zyx_angles"),
    m("adapter_gyro_z_not_converted", "gyro z passed in deg/s (not converted to rad/s)",
      ADAPTER, "m->gyro_radps[2] = sensors->gyro.z * DEG_TO_RAD;",
      "m->gyro_radps[2] = sensors->gyro.z;",
      "test_firmware_input_limit_rejects_above_and_accepts_below"),
    m("adapter_body_velocity_rotation_sign", "body-frame velocity setpoints rotated by -yaw",
      ADAPTER, "vx = c * bx - sn * by;", "vx = c * bx + sn * by;",
      "test_body_frame_velocity_setpoint_is_rotated_by_the_measured_yaw"),
    m("adapter_legacy_thrust_scale", "legacy thrust scaled to 2 motors' worth instead of 4",
      ADAPTER, "s->thrust / LEGACY_THRUST_FULL_SCALE * 4.0f * self->stab.params.motor_thrust_max_n",
      "s->thrust / LEGACY_THRUST_FULL_SCALE * 2.0f * self->stab.params.motor_thrust_max_n",
      "test_firmware_input_limit_rejects_above_and_accepts_below"),
    # ---- each tick checks what it reads (issue 12, second round) ----
    m("inner_only_tick_skips_the_gyro_check", "an inner-only tick checks eta but not the gyro",
      CTRL, "    return hgdo_vec_within_bits(m->gyro_radps, hgdo_magnitude_bits(HGDO_LIMIT_RATE_RADPS));",
      "    (void)m;\n    return 1;", "recovery_after_a_hold_does_not_kick_the_observers"),
    m("inner_only_tick_skips_the_eta_check", "an inner-only tick checks the gyro but not eta "
      "(the check fused with sin/cos never set)",
      INTERNAL, "    *beyond |= hgdo_magnitude_bits(x) > limit_bits;\n",
      "    (void)limit_bits;\n    (void)beyond;\n",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    # ---- per-tick constants derived once (issue 12, fourth round) ----
    m("law_no_clamp_clamps_to_zero", "a dhat limit of 0 (no clamp) clamps the laws' "
      "estimates to 0 (the no-clamp operand of hgdo_law_needs_no_clamp dropped)",
      CTRL, """            hgdo_magnitude_bits(dhat[2]) <= limit_bits) ||
           !(limit > 0.0f);""",
      """            hgdo_magnitude_bits(dhat[2]) <= limit_bits) ||
           !(limit > 0.0f || 1);""",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    m("ref_two_wn_is_wn", "the reference filter's derived 2 wn is wn",
      CTRL, "d->ref_two_wn = 2.0f * d->ref.wn;", "d->ref_two_wn = d->ref.wn;",
      "test_lockstep_against_c_core_on_synthetic_flight"),
    m("adapter_keeps_what_the_core_did_not_read", "the adapter keeps a converted setpoint and "
      "state the core did not read (a position setpoint of new modes off the outer grid)",
      ADAPTER, "    if (reads != HGDO_READS_ALL) {\n        return;\n    }\n    st->meas = meas;",
      "    st->meas = meas;", "test_a_setpoint_the_core_does_not_read_is_not_kept",
      extra_tests=["tests/test_adapter_safety.py"]),
]


# ---- the temporary tree ---------------------------------------------------------------------

def tree_files(root: pathlib.Path) -> List[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=root, check=True, capture_output=True).stdout
    return sorted({p for p in out.decode().split("\0") if p})


def copy_tree(root: pathlib.Path, dest: pathlib.Path) -> None:
    for rel in tree_files(root):
        src, dst = root / rel, dest / rel
        if not (src.exists() or src.is_symlink()):
            continue  # deleted in the working tree
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst, follow_symlinks=False)


def check_patterns(tree: pathlib.Path, mutants: Sequence[Mutant]) -> List[str]:
    """Every edit's pattern occurs exactly once in the pristine copy."""
    problems = []
    for mut in mutants:
        texts: Dict[str, str] = {}
        for path, old, new in mut.edits:
            text = texts.get(path)
            if text is None:
                text = (tree / path).read_text()
            count = text.count(old)
            if count != 1:
                problems.append(f"{mut.name}: pattern found {count} times in {path} "
                                f"(expected once): {old!r}")
            else:
                texts[path] = text.replace(old, new)
    return problems


def apply(tree: pathlib.Path, mut: Mutant) -> Dict[str, str]:
    """Apply the mutant's edits; returns the pristine text of every touched file."""
    pristine: Dict[str, str] = {}
    for path, old, new in mut.edits:
        if path not in pristine:
            pristine[path] = (tree / path).read_text()
        text = (tree / path).read_text()
        (tree / path).write_text(text.replace(old, new, 1))
    return pristine


def restore(tree: pathlib.Path, pristine: Dict[str, str]) -> None:
    for path, text in pristine.items():
        (tree / path).write_text(text)


# ---- build and test -------------------------------------------------------------------------

@dataclasses.dataclass
class Result:
    killers: List[str]
    build_error: str = ""
    seconds: float = 0.0


def run(cmd, cwd, env=None, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


# Arguments of a C test binary per mutant run: test_fastmath sweeps [0.5, 128] rad only (its
# reduced paths, the k = 0 edge near pi/4 and hgdo_wrap_pi's edge near pi, in a few s;
# ctest sweeps the whole domain).
C_TEST_ARGS = {"test_fastmath": ["3f000000", "43000000"]}


def c_tests(tree: pathlib.Path) -> List[str]:
    return sorted(p.stem for p in (tree / "tests" / "c").glob("test_*.c"))


# cffi builds in its tmpdir with the build script's source paths taken relative to it, and
# writes the modules to tmpdir/hgdo/. The tmpdir is a folder of links to the copy's source
# folders (not the root: distutils there would read pyproject.toml); the modules are then
# moved next to the copy's package.
CFFI_DIR = "_mutants_cffi"
BUILD_CFFI = ("import pathlib, runpy\n"
              "ns = runpy.run_path('python/hgdo/controller/_build_cffi.py')\n"
              "for b in ('ffibuilder', 'fw_ffibuilder'):\n"
              f"    out = pathlib.Path(ns[b].compile(tmpdir='{CFFI_DIR}'))\n"
              "    out.replace(pathlib.Path('python/hgdo') / out.name)\n")


def prepare_cffi_dir(tree: pathlib.Path) -> None:
    folder = tree / CFFI_DIR
    folder.mkdir()
    for name in ("csrc", "firmware_patch", "sim", "python"):  # python: hgdo_many.c
        (folder / name).symlink_to(tree / name, target_is_directory=True)


def build(tree: pathlib.Path, build_dir: pathlib.Path) -> str:
    """Rebuild the C tests and both cffi extensions; returns '' or the error output."""
    targets = c_tests(tree)
    r = run(["cmake", "--build", str(build_dir), "-j2", "--target", *targets], tree)
    if r.returncode != 0:
        return (r.stdout + r.stderr)[-3000:]
    r = run([sys.executable, "-c", BUILD_CFFI], tree)
    if r.returncode != 0:
        return (r.stdout + r.stderr)[-3000:]
    return ""


def test_env(tree: pathlib.Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree / "python") + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def run_tests(tree: pathlib.Path, build_dir: pathlib.Path, extra: Sequence[str]) -> List[str]:
    """Names of the failing tests: C test functions (binary:function) and pytest node ids."""
    failed: List[str] = []
    for name in c_tests(tree):
        r = run([str(build_dir / name), *C_TEST_ARGS.get(name, [])], tree, timeout=120)
        names = re.findall(r"^FAIL (\w+)", r.stdout, re.M)
        if r.returncode != 0 and not names:
            names = [f"(exit {r.returncode})"]
        failed += [f"{name}:{fn}" for fn in names]
    args = [sys.executable, "-m", "pytest", "-q", "-rfE", "-p", "no:cacheprovider",
            FAST_LOCKSTEP, *extra, *FAST_TESTS]
    r = run(args, tree, env=test_env(tree))
    failed += re.findall(r"^(?:FAILED|ERROR) (\S+)", r.stdout, re.M)
    if r.returncode not in (0, 1):
        failed.append(f"pytest exit {r.returncode}: {r.stdout[-500:]}{r.stderr[-500:]}")
    return failed


def evaluate(tree, build_dir, extra) -> Result:
    start = time.monotonic()
    error = build(tree, build_dir)
    if error:
        return Result([], error, time.monotonic() - start)
    return Result(run_tests(tree, build_dir, extra), "", time.monotonic() - start)


def short(test_id: str) -> str:
    """tests/test_x.py::test_name[param] -> test_name[param]; test_c:fn -> fn."""
    return test_id.split("::")[-1].split(":")[-1]


def guarded(mut: Mutant, killers: Sequence[str]) -> bool:
    """The guard (a test function's name, or a test file) is among the failing tests."""
    return any(short(k).split("[")[0] == mut.guard or k.startswith(mut.guard + "::")
               for k in killers)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    ap.add_argument("--keep", action="store_true", help="keep the temporary tree")
    ap.add_argument("--check", action="store_true",
                    help="only check that every mutant's pattern matches exactly once")
    args = ap.parse_args(argv)
    mutants = MUTANTS
    if args.only:
        unknown = sorted(set(args.only) - {mu.name for mu in MUTANTS})
        if unknown:
            print(f"mutants.py: unknown mutant(s) {', '.join(unknown)} (see --list)")
            return 2
        mutants = [mu for mu in MUTANTS if mu.name in args.only]
    if args.list:
        for mu in mutants:
            files = ", ".join(sorted({p for p, _, _ in mu.edits}))
            print(f"{mu.name:<44s} {files}: {mu.what} (guard: {mu.guard})")
        return 0
    if shutil.which("cmake") is None:
        print("mutants.py: cmake is not installed")
        return 2

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="hgdo-mutants-"))
    tree, build_dir = tmp / "tree", tmp / "build"
    try:
        copy_tree(ROOT, tree)
        problems = check_patterns(tree, mutants)
        if problems:
            print("stale mutants (their pattern no longer matches exactly once):")
            print("\n".join("  " + p for p in problems))
            return 2
        if args.check:
            print(f"all {len(mutants)} mutants' patterns match exactly once")
            return 0
        prepare_cffi_dir(tree)
        r = run(["cmake", "-S", str(tree), "-B", str(build_dir)], tree)
        if r.returncode != 0:
            print("cmake configure failed:\n" + r.stdout + r.stderr)
            return 2
        print(f"temporary tree {tree} (from {ROOT})")
        extra_all = sorted({t for mu in mutants for t in mu.extra_tests})
        base = evaluate(tree, build_dir, extra_all)
        where = run([sys.executable, "-c", "import hgdo; print(hgdo.__file__)"], tmp,
                    env=test_env(tree))
        if base.build_error:
            print("the unmutated tree does not build:\n" + base.build_error)
            return 2
        if not where.stdout.startswith(str(tree)):
            print(f"the tests would import hgdo from {where.stdout.strip()!r}, not the copy")
            return 2
        if base.build_error or base.killers:
            print("the unmutated tree does not pass; fix that first:")
            print(base.build_error or "\n".join("  " + k for k in base.killers))
            return 2
        print(f"unmutated tree: build + fast tests pass ({base.seconds:.0f} s)\n")

        rows = []
        for mu in mutants:
            pristine = apply(tree, mu)
            try:
                res = evaluate(tree, build_dir, mu.extra_tests)
            finally:
                restore(tree, pristine)
            if res.build_error:
                status = "BUILD-FAIL"
            elif res.killers:
                status = "killed"
            elif mu.equivalent:
                status = "equivalent"
            else:
                status = "SURVIVED"
            rows.append((mu, status, res))
            shown = ", ".join(short(k) for k in res.killers[:3])
            more = f" (+{len(res.killers) - 3} more)" if len(res.killers) > 3 else ""
            guard = ""
            if status == "killed":
                guard = "  [guard ok]" if guarded(mu, res.killers) else \
                    f"  [guard {mu.guard} did NOT fail]"
            print(f"{status:<10s} {mu.name:<44s} {res.seconds:4.0f} s  {shown}{more}{guard}",
                  flush=True)
            if res.build_error:
                print("  " + res.build_error.strip().replace("\n", "\n  ")[-1500:])
        killed = sum(1 for _, s, _ in rows if s == "killed")
        equivalent = [mu for mu, s, _ in rows if s == "equivalent"]
        survived = [mu.name for mu, s, _ in rows if s in ("SURVIVED", "BUILD-FAIL")]
        unguarded = [mu.name for mu, s, r in rows if s == "killed" and not guarded(mu, r.killers)]
        print(f"\n{killed} of {len(rows)} mutants killed, {len(equivalent)} equivalent, "
              f"{len(survived)} survived" + (f": {', '.join(survived)}" if survived else ""))
        for mu in equivalent:
            print(f"  equivalent {mu.name}: {mu.equivalent}")
        if unguarded:
            print(f"killed, but not by their guard test: {', '.join(unguarded)}")
        return 0 if not survived else 1
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
