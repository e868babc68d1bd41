"""Property tests (Hypothesis) of the parameter validation and of the controller (issue 9).

Params: every float field has the documented range of ``hgdo.params.PARAM_RANGES`` (the C
core's table); any value outside it, NaN/Inf/denormals included, is rejected with a ParamError
naming that field; random valid sets are accepted and round-trip through the C struct.
Controller: on random valid parameters and random (valid or garbage) inputs, a step either
returns or raises InputError/ParamError, and the motors are always finite and in [0, 1], the
wrench finite, and every float of the C state finite.
"""
import dataclasses
import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import hgdo  # noqa: E402
from hgdo.controller import core  # noqa: E402
from hgdo.controller.params import PARAM_RANGES, ParamError, Params  # noqa: E402

BASE = Params.preset("crazyflie")
VECTOR_FIELDS = {f.name for f in dataclasses.fields(Params) if f.type == "Vec3"}
FLT_MIN = 1.17549435e-38  # smallest normal float32
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _with(params: Params, name: str, value: float, index: int = 0) -> Params:
    if name in VECTOR_FIELDS:
        vec = list(getattr(params, name))
        vec[index] = value
        return params.replace(**{name: tuple(vec)})
    return params.replace(**{name: value})


def _outside(lo: float, hi: float, zero_ok: bool):
    """Values that no float32 rounding brings back into [lo, hi] (or to 0 when zero_ok)."""
    below = st.floats(min_value=-3e38, max_value=lo * (1 - 1e-5) if lo > 0 else -FLT_MIN,
                      allow_nan=False, allow_infinity=False)
    if zero_ok or lo == 0.0:
        # below lo but not 0 (0 is valid there): negative, or positive under lo
        below = st.one_of(
            st.floats(min_value=-3e38, max_value=-FLT_MIN),
            st.floats(min_value=FLT_MIN * 2, max_value=max(lo * (1 - 1e-5), FLT_MIN * 2))
            .filter(lambda x: x < lo) if lo > 0 else st.nothing())
    above = st.floats(min_value=hi * (1 + 1e-5), max_value=3e38)
    special = st.sampled_from([math.nan, math.inf, -math.inf, 1e-40, -1e-40, 1e-45])
    return st.one_of(below, above, special)


@st.composite
def invalid_field(draw):
    name = draw(st.sampled_from(sorted(PARAM_RANGES)))
    lo, hi, zero_ok = PARAM_RANGES[name]
    value = draw(_outside(lo, hi, zero_ok))
    index = draw(st.integers(0, 2))
    return name, value, index


@SETTINGS
@given(invalid_field())
def test_every_value_outside_its_range_is_rejected_naming_the_field(case):
    name, value, index = case
    params = _with(BASE, name, value, index)
    with pytest.raises(ParamError) as info:
        core.validate(params)
    assert info.value.field == name, str(info.value)
    with pytest.raises(ParamError):
        hgdo.Controller(params)


def test_the_table_matches_the_c_core_at_every_bound():
    # lo and hi themselves are accepted (float32 of them), just outside is rejected
    for name, (lo, hi, zero_ok) in PARAM_RANGES.items():
        for value, ok in ((lo, True), (hi, True), (hi * 1.001, False),
                          (lo * 0.999 if lo > 0 else -1e-3, False), (0.0, zero_ok or lo == 0)):
            params = _with(BASE, name, value)
            # keep the relations between fields satisfied so only the range decides
            if name == "motor_thrust_max_n":
                params = params.replace(motor_thrust_min_n=0.0,
                                        thrust_max_n=min(BASE.thrust_max_n, 4 * value))
            if name == "motor_thrust_min_n":
                params = params.replace(motor_thrust_max_n=20.0, thrust_max_n=0.48)
            if name == "thrust_min_n":
                params = params.replace(motor_thrust_max_n=20.0, thrust_max_n=80.0)
            if name == "thrust_max_n":
                params = params.replace(motor_thrust_max_n=20.0, thrust_min_n=0.0)
            if (name == "thrust_min_n" and value >= params.thrust_max_n) or \
                    (name == "motor_thrust_min_n" and value >= params.motor_thrust_max_n):
                continue  # the relation between the two fields, not the range, rejects it
            if ok:
                core.validate(params)
            else:
                with pytest.raises(ParamError) as info:
                    core.validate(params)
                assert info.value.field == name


def _log_uniform(lo, hi):
    if lo == 0.0:
        return st.one_of(st.just(0.0), st.floats(min_value=1e-6 * hi, max_value=hi))
    # log-uniform strictly inside, so float32 rounding stays in range
    return st.floats(min_value=math.log(lo) + 1e-6, max_value=math.log(hi) - 1e-6).map(math.exp)


@st.composite
def valid_params(draw):
    values = {}
    for name, (lo, hi, zero_ok) in PARAM_RANGES.items():
        strategy = _log_uniform(lo, hi)
        if zero_ok:
            strategy = st.one_of(st.just(0.0), strategy)
        if name in VECTOR_FIELDS:
            values[name] = tuple(draw(strategy) for _ in range(3))
        else:
            values[name] = draw(strategy)
    # relations between fields
    fraction = st.one_of(st.just(0.0), st.floats(1e-3, 0.5))  # no denormal products
    values["motor_thrust_min_n"] = draw(fraction) * values["motor_thrust_max_n"]
    cap = min(80.0, 4.0 * values["motor_thrust_max_n"])
    values["thrust_max_n"] = draw(st.floats(0.3, 1.0)) * cap  # cap >= 0.04: >= 0.012
    values["thrust_min_n"] = draw(fraction) * values["thrust_max_n"]
    values["observer"] = draw(st.sampled_from(["off", "hgdo", "ude", "ude_paper", "eso"]))
    values["mixer"] = draw(st.sampled_from(["x", "plus_paper"]))
    values["discretisation"] = "exact"
    values["fault_hold_ticks"] = draw(st.integers(0, 1000))
    return BASE.replace(**values)


@SETTINGS
@given(valid_params())
def test_valid_sets_are_accepted_and_round_trip_through_c(params):
    core.validate(params)
    back = core.params_from_c(core.params_to_c(params))
    for f in dataclasses.fields(Params):
        a, b = getattr(params, f.name), getattr(back, f.name)
        if isinstance(a, tuple):
            np.testing.assert_array_equal(np.float32(a), np.float32(b))
        elif isinstance(a, float):
            assert np.float32(a) == np.float32(b), f.name
        else:
            assert a == b, f.name


# ---------------------------------------------------------------- controller

GARBAGE = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                    st.floats(-2.0, 2.0))
VEC = st.tuples(GARBAGE, GARBAGE, GARBAGE)


@st.composite
def inputs(draw):
    meas = hgdo.Measurement(position_m=draw(VEC), velocity_mps=draw(VEC), eta_rad=draw(VEC),
                            gyro_radps=draw(VEC))
    mode = draw(st.sampled_from(["position", "position", "attitude", "off"]))
    sp = hgdo.Setpoint(mode, position_m=draw(VEC), velocity_mps=draw(VEC),
                       acceleration_mps2=draw(VEC), yaw_rad=draw(GARBAGE), eta_rad=draw(VEC),
                       thrust_n=draw(GARBAGE))
    return meas, sp


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_params(), st.lists(inputs(), min_size=1, max_size=40), st.integers(0, 2**32 - 100))
def test_controller_never_outputs_a_bad_value_whatever_the_input(params, ticks, first_tick):
    ctrl = hgdo.Controller(params)
    for k, (meas, sp) in enumerate(ticks):
        try:
            out = ctrl.step(meas, sp, first_tick + k)
        except hgdo.InputError as err:
            out = err.output
            assert err.field is None or err.field.startswith(("measurement.", "setpoint."))
        motor = np.asarray(out.motor)
        assert np.all(np.isfinite(motor)) and np.all((motor >= 0.0) & (motor <= 1.0))
        wrench = [out.thrust_n, out.thrust_cmd_n, *out.torque_nm, *out.torque_cmd_nm]
        assert np.all(np.isfinite(wrench))
        assert core.lib.hgdo_state_finite(ctrl._c) == 1
    # an invalid write mid-flight raises ParamError and changes nothing
    with pytest.raises(ParamError):
        ctrl.set_params(params.replace(ref_wn_radps=1e20))
    assert ctrl.params is params
