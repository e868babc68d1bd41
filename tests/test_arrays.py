"""The array steps (hgdo.controller.arrays) give bit for bit what the per-call path gives:
bind_step and step_into against Controller.step_arrays, ControllerArray (one C loop over the
vehicles, per-vehicle parameters) against one Controller per vehicle; a rejected vehicle
leaves the others untouched. Exact equality: the same C function on the same float32 inputs."""
import numpy as np
import pytest

import hgdo
from hgdo import ControllerArray, bind_step, step_into

TICKS = 300   # 3 outer (100 Hz) and 150 inner (500 Hz) updates per vehicle at 1 kHz


def inputs(rng, n):
    pos = rng.normal(0.0, 0.3, (n, 3))
    meas = hgdo.measurement_array(pos, rng.normal(0.0, 0.2, (n, 3)),
                                  rng.normal(0.0, 0.05, (n, 3)), rng.normal(0.0, 0.3, (n, 3)))
    sps = hgdo.setpoint_array(n, position_m=np.tile([0.0, 0.0, 0.5], (n, 1)))
    return meas, sps


def per_call(params, meas_by_tick, sps_by_tick):
    ctrl = hgdo.Controller(params)
    return np.array([ctrl.step_arrays(m, s, tick, check=False)
                     for tick, (m, s) in enumerate(zip(meas_by_tick, sps_by_tick), 1)],
                    dtype=hgdo.OUTPUT_DTYPE)


def test_bound_step_and_step_into_equal_the_per_call_path_bit_for_bit():
    rng = np.random.default_rng(1)
    meas, sps = inputs(rng, TICKS)
    params = hgdo.Params.preset("crazyflie")
    expected = per_call(params, meas, sps)
    m = np.zeros(1, hgdo.MEASUREMENT_DTYPE)
    s = np.zeros(1, hgdo.SETPOINT_DTYPE)
    o = np.zeros(1, hgdo.OUTPUT_DTYPE)
    step = bind_step(hgdo.Controller(params), m, s, o)
    into = hgdo.Controller(params)
    o2 = np.zeros(1, hgdo.OUTPUT_DTYPE)
    for tick in range(1, TICKS + 1):
        m[0], s[0] = meas[tick - 1], sps[tick - 1]
        assert step(tick) == expected[tick - 1]["status"]
        assert step_into(into, meas[tick - 1:tick], sps[tick - 1:tick], tick, o2) == 0
        assert o.tobytes() == expected[tick - 1].tobytes(), tick
        assert o2.tobytes() == expected[tick - 1].tobytes(), tick
    assert np.any(expected["motor"] != 0.0)   # the comparison saw real outputs


def test_many_vehicles_with_their_own_parameters_equal_one_controller_each():
    rng = np.random.default_rng(2)
    n = 6
    base = hgdo.Params.preset("crazyflie")
    params = [base.replace(eps1=0.01 * (i + 1), eps2=0.01 * (i + 1), mass_kg=base.mass_kg
                           * (1.0 + 0.05 * i)) for i in range(n)]
    meas_t, sps_t = zip(*(inputs(rng, n) for _ in range(TICKS)))
    meas_t, sps_t = np.stack(meas_t), np.stack(sps_t)       # ticks x vehicles
    meas_t[99, 3]["position_m"][0] = np.nan                 # vehicle 3 rejects outer tick 100
    fleet = ControllerArray(params)
    out = fleet.outputs()
    got = np.zeros((TICKS, n), hgdo.OUTPUT_DTYPE)
    for tick in range(1, TICKS + 1):
        not_ok = fleet.step(meas_t[tick - 1], sps_t[tick - 1], tick, out)
        assert not_ok == (1 if tick == 100 else 0)
        got[tick - 1] = out
    for i in range(n):
        expected = per_call(params[i], meas_t[:, i], sps_t[:, i])
        assert got[:, i].tobytes() == expected.tobytes(), f"vehicle {i}"
    assert got[99, 3]["status"] == hgdo.controller.clib.lib.HGDO_ERR_INPUT
    assert np.all(np.isfinite(got["motor"]))                 # the NaN reached no motor
    # the vehicles differ (per-vehicle parameters took effect)
    assert not np.array_equal(got[:, 0]["motor"], got[:, n - 1]["motor"])


def test_reset_gives_the_start_state_back():
    rng = np.random.default_rng(3)
    meas, sps = inputs(rng, 2)
    fleet = ControllerArray(hgdo.Params.preset("paper"), n=2)
    first = fleet.outputs()
    fleet.step(meas, sps, 1, first)
    for tick in range(2, 50):
        fleet.step(meas, sps, tick, fleet.outputs())
    fleet.reset()
    again = fleet.outputs()
    fleet.step(meas, sps, 1, again)
    assert again.tobytes() == first.tobytes()


def test_bad_arrays_get_a_clear_error_and_step_nothing():
    fleet = ControllerArray(n=3)
    meas, sps = inputs(np.random.default_rng(4), 3)
    out = fleet.outputs()
    with pytest.raises(ValueError, match="measurements: expected 3 records"):
        fleet.step(meas[:2], sps, 1, out)
    with pytest.raises(TypeError, match="setpoints"):
        fleet.step(meas, np.zeros((3, 12), np.float32), 1, out)
    with pytest.raises(ValueError, match="C-contiguous"):
        fleet.step(meas, sps, 1, np.zeros(6, hgdo.OUTPUT_DTYPE)[::2])
    with pytest.raises(ValueError, match="tick"):
        fleet.step(meas, sps, -1, out)
    assert out.tobytes() == fleet.outputs().tobytes()      # nothing was written
    with pytest.raises(hgdo.ParamError, match="eps1"):
        ControllerArray([hgdo.Params.preset("crazyflie").replace(eps1=-1.0)])
    with pytest.raises(ValueError, match="n:"):
        ControllerArray(n=0)
    with pytest.raises(OverflowError):
        bind_step(hgdo.Controller(), np.zeros(1, hgdo.MEASUREMENT_DTYPE),
                  np.zeros(1, hgdo.SETPOINT_DTYPE), np.zeros(1, hgdo.OUTPUT_DTYPE))(2 ** 32)
