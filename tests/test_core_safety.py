"""Issue 9's core defects, reproduced through the Python API (each failed before the fix).

The C side (tests/c/test_safety.c, tests/fuzz/fuzz_core.c) checks the same behaviour on the
core directly; these are the repros the issue gives, in the form a user would hit them.
"""
import math

import numpy as np
import pytest

import hgdo
from hgdo import Controller, Measurement, Params, Setpoint, sim
from hgdo.controller.params import ParamError
from hgdo.simulation.plant import PlantParams

HOVER = Setpoint.hover((0.0, 0.0, 0.5))


def _run(ctrl, n, measurement, setpoint, first_tick):
    return [ctrl.step(measurement(k), setpoint, first_tick + k, check=False) for k in range(n)]


def _wrench(out):
    return np.array([out.thrust_n, out.thrust_cmd_n, *out.torque_nm, *out.torque_cmd_nm])


def test_wrench_is_held_then_cut_with_the_motors():
    # defect 1 (core part): 2 s of NaN position from an outer tick (the position is read there
    # first); before, thrust_n stayed at 0.18 N
    ctrl = Controller(Params.preset("crazyflie"))
    last = _run(ctrl, 499, lambda k: Measurement(position_m=(0, 0, 0.5)), HOVER, 1)[-1]
    outs = _run(ctrl, 2000, lambda k: Measurement(position_m=(math.nan, 0, 0.5)), HOVER, 500)
    for k, out in enumerate(outs, start=1):
        assert np.all(np.isfinite(_wrench(out)))
        if k <= 50:  # fault_hold_ticks: the last valid wrench and motors, exactly
            np.testing.assert_array_equal(_wrench(out), _wrench(last))
            np.testing.assert_array_equal(out.motor, last.motor)
        else:
            assert not np.any(_wrench(out)) and not np.any(out.motor)


def test_set_params_with_a_huge_ref_wn_is_rejected_and_nothing_breaks():
    # defect 3 repro: ref_wn 1e20 for 20 ticks then back; before, 750 of 3000 ticks failed
    p = Params.preset("crazyflie")
    ctrl = Controller(p)
    level = lambda k: Measurement(position_m=(0, 0, 0.5))  # noqa: E731
    _run(ctrl, 500, level, HOVER, 1)
    with pytest.raises(ParamError) as info:
        ctrl.set_params(p.replace(ref_wn_radps=1e20))
    assert info.value.field == "ref_wn_radps"
    ctrl.set_params(p.replace(ref_wn_radps=1e4))  # the largest accepted value
    _run(ctrl, 20, level, HOVER, 501)
    ctrl.set_params(p)
    outs = _run(ctrl, 3000, level, HOVER, 521)
    assert sum(o.status != 0 for o in outs) == 0
    assert hgdo.core.lib.hgdo_state_finite(ctrl._c) == 1


@pytest.mark.parametrize("observer", ["ude", "ude_paper", "eso"])
def test_switching_the_observer_at_speed_does_not_kick(observer):
    # defect 6: HGDO -> UDE at 0.5 m/s; before, dhat1x jumped to 7 m/s^2 and the pitch command
    # went to the 30 deg tilt cone
    p = Params.preset("crazyflie")
    ctrl = Controller(p)

    def moving(k0):
        return lambda k: Measurement(position_m=(0.5e-3 * (k0 + k), 0, 0.5),
                                     velocity_mps=(0.5, 0, 0))

    def tracking(k):
        return Setpoint("position", position_m=(0.5e-3 * k, 0, 0.5), velocity_mps=(0.5, 0, 0))

    outs = [ctrl.step(moving(0)(k), tracking(k), k, check=False) for k in range(1, 2001)]
    before = outs[-1]
    ctrl.set_params(p.replace(observer=observer))
    after = [ctrl.step(moving(0)(k), tracking(k), k) for k in range(2001, 2201)]
    jump = max(abs(o.dhat1_mps2[0] - before.dhat1_mps2[0]) for o in after)
    pitch = max(abs(o.eta_cmd_rad[1]) for o in after)
    # steady synthetic flight: the estimate may only drift by its settling residue
    assert jump < 0.01, jump
    assert pitch < math.radians(5.0), math.degrees(pitch)


@pytest.mark.parametrize("preset", ["crazyflie", "paper"])
def test_recovery_after_a_long_outage_has_no_stale_spike(preset):
    # defect 7: 2 s of NaN, valid input returns with the vehicle falling at 19.62 m/s; before,
    # max |dhat1| was 298 m/s^2 (crazyflie) / 1240 m/s^2 (paper)
    p = Params.preset(preset)
    ctrl = Controller(p)
    _run(ctrl, 1000, lambda k: Measurement(position_m=(0, 0, 0.5)), HOVER, 1)
    _run(ctrl, 2000, lambda k: Measurement(position_m=(math.nan, 0, 0.5)), HOVER, 1001)
    falling = lambda k: Measurement(position_m=(0, 0, 0.3), velocity_mps=(0, 0, -19.62))  # noqa
    outs = _run(ctrl, 200, falling, HOVER, 3001)
    fresh = Controller(p)
    fresh_outs = _run(fresh, 200, falling, HOVER, 3001)
    # recovery is a fresh start: the same motors and wrench bit for bit
    for a, b in zip(outs, fresh_outs):
        np.testing.assert_array_equal(a.motor, b.motor)
        np.testing.assert_array_equal(_wrench(a), _wrench(b))
    # what is left is the consistent estimate of this input, |g - T/m| <= max(g, Tmax/m - g)
    bound = max(p.gravity_mps2, p.thrust_max_n / p.mass_kg - p.gravity_mps2)
    assert max(np.abs(o.dhat1_mps2).max() for o in outs) <= bound * 1.0001


@pytest.mark.parametrize("motor_tau_s", [0.03, 0.05, 0.07])
def test_no_start_up_dip_when_started_airborne_at_hover(motor_tau_s):
    # defect 8: before, the observer's motor model started at 0 N and the vehicle dipped
    # 59 / 60 / 63 mm in the first second (crazyflie preset, this plant lag)
    flight = sim.fly(Params.preset("crazyflie"), PlantParams.crazyflie(motor_tau=motor_tau_s),
                     1.0, sim.hover((0.0, 0.0, 0.5)))
    dip = 0.5 - flight.position[:, 2].min()
    # measured 0.7-0.8 mm after; 5 mm leaves room for retuned gains, 12x under the old dip
    assert dip < 0.005, dip


def test_input_error_message_names_the_field_and_the_limit():
    ctrl = Controller(Params.preset("crazyflie"))
    with pytest.raises(hgdo.InputError, match=r"measurement\.position_m\[0\]: \|1\.00e\+30\| "
                                              r"> 1e4 limit"):
        ctrl.step(Measurement(position_m=(1e30, 0, 0)), HOVER, 1)


def test_a_force_of_at_most_fmax_never_gives_a_motor_command_above_one():
    # the mixers' construction argument in hgdo_commit_inner's comment (csrc/hgdo_controller.c):
    # motor = force * float32(1/fmax) with force in [0, fmax] is at most 1 for every float32
    # fmax the parameter check accepts, so a valid tick never trips the step's own [0, 1]
    # motor check (which stays as the last line before the motors)
    from hgdo.controller.params import PARAM_RANGES
    lo, hi, _ = PARAM_RANGES["motor_thrust_max_n"]
    first = int(np.float32(lo).view(np.uint32))
    last = int(np.float32(hi).view(np.uint32))
    assert first < last  # the C check accepts float32(lo) .. float32(hi), both included
    above = 0
    for start in range(first, last + 1, 1 << 24):
        fmax = np.arange(start, min(start + (1 << 24), last + 1), dtype=np.uint32).view(
            np.float32)
        inv = np.float32(1.0) / fmax
        assert inv.dtype == np.float32
        above += int(np.count_nonzero(fmax * inv > np.float32(1.0)))
    assert above == 0


def test_steady_inner_entry_is_hgdo_step_on_the_ticks_it_is_for():
    # hgdo_step_steady_inner on every tick where hgdo_step_reads says steady inner-only (what
    # the firmware adapter checks before it), hgdo_step elsewhere: the same status, output and
    # controller bytes as hgdo_step throughout, across a bad gyro, a bad angle and attitude mode
    from hgdo.controller.core import ffi, lib, params_to_c
    for preset in ("crazyflie", "paper"):
        a, b = ffi.new("hgdo_controller_t *"), ffi.new("hgdo_controller_t *")
        for c in (a, b):
            assert lib.hgdo_init(c, params_to_c(Params.preset(preset))) == 0
        m, sp = ffi.new("hgdo_measurement_t *"), ffi.new("hgdo_setpoint_t *")
        out_a, out_b = ffi.new("hgdo_output_t *"), ffi.new("hgdo_output_t *")
        sp.position_m[2] = 0.5
        sp.thrust_n = 0.28
        sp.eta_rad[0] = 0.05
        used, faults = 0, 0
        for tick in range(1, 3000):
            t = tick * 1e-3
            sp.mode = lib.HGDO_MODE_ATTITUDE if 1500 <= tick < 1700 else lib.HGDO_MODE_POSITION
            m.position_m[0] = 0.05 * math.sin(3 * t)
            m.position_m[2] = 0.5 - 0.02 * math.cos(2 * t)
            m.velocity_mps[0] = 0.15 * math.cos(3 * t)
            for i in range(3):
                m.eta_rad[i] = 0.1 * math.sin((i + 2) * t)
                m.gyro_radps[i] = 0.3 * math.cos((i + 5) * t)
            if 702 <= tick < 720:  # from an inner-only tick on
                m.gyro_radps[1] = math.nan
            if 904 <= tick < 909:
                m.eta_rad[0] = 200.0
            status_a = lib.hgdo_step(a, m, sp, tick, out_a)
            if lib.hgdo_step_reads(b, sp.mode, tick) == lib.HGDO_READS_ATTITUDE:
                status_b = lib.hgdo_step_steady_inner(b, m, out_b)
                used += 1
                faults += status_b != lib.HGDO_OK
            else:
                status_b = lib.hgdo_step(b, m, sp, tick, out_b)
            assert status_a == status_b, tick
            assert bytes(ffi.buffer(out_a)) == bytes(ffi.buffer(out_b)), tick
            assert bytes(ffi.buffer(a)) == bytes(ffi.buffer(b)), tick
        assert used > 1000 and faults == 2  # the first tick of the bad gyro, of the bad angle
