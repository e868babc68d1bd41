"""Property tests of the adapter's param table (issue 9): any sequence of writes, valid or not,
leaves a valid controller that flies; an invalid write is rejected, counted in hgdo.nRejPar
and reads back as the value in use; an accepted write reads back as written."""
import math

import numpy as np
import pytest

from hgdo import Setpoint
from hgdo.crazyflie import firmware as fwm

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

lib, ffi = fwm.lib, fwm.ffi
DEG = math.pi / 180.0

# param name -> (hgdo_params_t field, axis or None for all three / a scalar)
FLOAT_FIELDS = {"eps1": ("eps1", None), "eps2": ("eps2", None), "mu1": ("mu1", "all"),
                "mu2": ("mu2", "all"), "refWn": ("ref_wn_radps", None),
                "mass": ("mass_kg", None), "motorTau": ("motor_tau_s", None),
                "tiltMax": ("tilt_max_rad", None), "dhat1Max": ("dhat1_limit_mps2", None),
                "dhat2Max": ("dhat2_limit_radps2", None)}
for prefix, field in (("lam1", "lambda1"), ("k1", "k1"), ("L1", "gain_l1"),
                      ("lam2", "lambda2"), ("k2", "k2"), ("L2", "gain_l2")):
    for i, axis in enumerate("xyz" if prefix.endswith("1") else "rpy"):
        FLOAT_FIELDS[f"{prefix}{axis}"] = (field, i)


def candidate(name, value):
    """The applied parameters with this one write, as the adapter would build them."""
    p = ffi.new("hgdo_params_t *")
    ffi.memmove(p, lib.hgdo_adapter_params(), ffi.sizeof("hgdo_params_t"))
    if name in FLOAT_FIELDS:
        field, axis = FLOAT_FIELDS[name]
        v = float(np.float32(value))
        if name == "tiltMax":
            v = float(np.float32(np.float32(v) * np.float32(0.0174532925199433)))
        if axis is None:
            setattr(p, field, v)
        else:
            arr = getattr(p, field)
            for i in (range(3) if axis == "all" else (axis,)):
                arr[i] = v
    elif name == "observer":
        p.observer = value
    elif name == "pos500":
        if value > 1:
            return None
        p.outer_rate_hz = p.inner_rate_hz if value else 100
    return p


def expected_accept(name, value):
    if name == "outMode":
        return value <= lib.HGDO_OUT_FORCE_TORQUE
    if name == "preset":
        return value in (0, 1)
    p = candidate(name, value)
    if p is None:
        return False
    return lib.hgdo_params_check(p, ffi.NULL, 0) == lib.HGDO_OK


FLOAT_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(min_value=0.0009765625, max_value=50.0, width=32),  # plausible magnitudes
    st.sampled_from([0.0, -0.0, 1e-40, -1.0, 1e20, 3.4e38]))
WRITES = st.lists(st.one_of(
    st.tuples(st.sampled_from(sorted(FLOAT_FIELDS)), FLOAT_VALUES),
    st.tuples(st.sampled_from(["observer", "pos500", "outMode", "preset"]),
              st.integers(0, 255))), min_size=1, max_size=12)


def hover(fw):
    fwm.fill_state(fw.state, fw.sensors, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                   (0.0, 0.0, 0.0))
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))


def off(fw):
    ffi.memmove(fw.setpoint, b"\0" * ffi.sizeof("setpoint_t"), ffi.sizeof("setpoint_t"))


def check_write(fw, name, value, tick):
    full = f"hgdo.{name}"
    before = fw.get_param(full)
    rejected = fw.get_log("hgdo.nRejPar")
    accept = expected_accept(name, value)
    hypothesis.event("accepted" if accept else "rejected")
    fw.set_param(full, value)
    fw.step(tick)
    after = fw.get_param(full)
    if accept:
        assert fw.get_log("hgdo.nRejPar") == rejected, (name, value)
        if name == "tiltMax":  # degrees -> radians -> degrees in float32: 2 ulp
            assert after == pytest.approx(float(np.float32(value)), rel=3e-7), (name, value)
        else:
            assert after == float(np.float32(value)) or (after == 0.0 and value == 0.0), \
                (name, value, after)
    else:
        assert fw.get_log("hgdo.nRejPar") == rejected + 1, (name, value)
        assert after == before or (math.isnan(after) and math.isnan(before)), (name, value)
    # whatever happened: the applied set is valid, every piece of state finite
    assert lib.hgdo_params_check(lib.hgdo_adapter_params(), ffi.NULL, 0) == lib.HGDO_OK
    assert lib.hgdo_adapter_nonfinite_count() == 0
    for reported in (fw.get_param(f"hgdo.{n}") for n in FLOAT_FIELDS):
        assert math.isfinite(reported)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(writes=WRITES, flying=st.booleans())
def test_any_param_writes_leave_a_valid_controller(writes, flying):
    fw = fwm.FirmwareController("crazyflie")
    (hover if flying else off)(fw)
    tick = 1
    for _ in range(20):
        fw.step(tick)
        tick += 1
    for name, value in writes:
        check_write(fw, name, value, tick)
        tick += 1
    # and it still flies: hover for 0.2 s with every tick OK, motors in [0, 1]
    hover(fw)
    for _ in range(200):
        fw.step(tick)
        tick += 1
        assert fw.get_log("hgdo.status") == lib.HGDO_OK
        motors = fw.motor_commands()
        assert np.all(np.isfinite(motors)) and np.all((motors >= 0) & (motors <= 1))
    assert lib.hgdo_adapter_nonfinite_count() == 0
