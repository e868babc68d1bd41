"""The core's plausibility limits on its inputs (HGDO_LIMIT_* in csrc/hgdo_controller.c),
probed at their edges: every component of every field of the measurement and the setpoint is
rejected at 1.01x its limit (either sign) and accepted at 0.99x, through the cffi bindings and
through the firmware adapter (hgdo.firmware.FirmwareController) in firmware units.

The limit values are read from the #defines in the C source (one place), and the test asserts
that every define is mapped to a field and every float field to a define, so neither a new
limit nor a new input field can go unprobed.

The adapter converts units (gyro deg/s, setpoint angles deg, the legacy 0..65535 thrust
scale) and the core checks the converted values, so the firmware-side limits are the core's
after that conversion. Its attitude comes from the state quaternion through atan2/asin,
bounded by pi, far inside the 100 rad angle limit: the angle limit is reachable only through
the setpoint (roll/pitch/yaw in degrees). Limits the adapter defines itself (a #define named
*_LIMIT_* or *_TOLERANCE in hgdo_adapter.c: a quaternion norm tolerance, a yaw-rate limit) are
probed the same way when present; an unknown one fails the coverage test.
"""
import math
import pathlib
import re

import numpy as np
import pytest

from hgdo import Controller, Measurement, Params, Setpoint
from hgdo.crazyflie import firmware as fwm
from hgdo.controller import reference
from hgdo.controller.core import MEASUREMENT_DTYPE, SETPOINT_DTYPE, ffi, lib

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFINE = re.compile(r"^#define\s+(HGDO_LIMIT_\w+)\s+([0-9.eE+-]+)f\s*$", re.M)
LIMITS = {name: float(np.float32(value)) for name, value in
          DEFINE.findall((ROOT / "csrc" / "hgdo_controller.c").read_text())}

# Which limit bounds which input field (the core compares |x| <= limit per component).
FIELD_LIMIT = {
    ("measurement", "position_m"): "HGDO_LIMIT_POSITION_M",
    ("measurement", "velocity_mps"): "HGDO_LIMIT_VELOCITY_MPS",
    ("measurement", "eta_rad"): "HGDO_LIMIT_ANGLE_RAD",
    ("measurement", "gyro_radps"): "HGDO_LIMIT_RATE_RADPS",
    ("setpoint", "position_m"): "HGDO_LIMIT_POSITION_M",
    ("setpoint", "velocity_mps"): "HGDO_LIMIT_VELOCITY_MPS",
    ("setpoint", "acceleration_mps2"): "HGDO_LIMIT_ACCEL_MPS2",
    ("setpoint", "yaw_rad"): "HGDO_LIMIT_ANGLE_RAD",
    ("setpoint", "eta_rad"): "HGDO_LIMIT_ANGLE_RAD",
    ("setpoint", "thrust_n"): "HGDO_LIMIT_THRUST_N",
}
DTYPES = {"measurement": MEASUREMENT_DTYPE, "setpoint": SETPOINT_DTYPE}
# 1.01x / 0.99x: far outside float32 rounding of the limit (6e-8 relative) and of the
# adapter's unit conversions (a few ulp), close enough to pin the limit to 1 %.
OUTSIDE, INSIDE = 1.01, 0.99


def test_every_limit_define_is_read_and_mapped_to_a_field():
    assert len(LIMITS) >= 6, f"parsed only {sorted(LIMITS)} from csrc/hgdo_controller.c"
    assert set(FIELD_LIMIT.values()) == set(LIMITS)
    for kind, dtype in DTYPES.items():
        floats = {name for name in dtype.names if dtype[name].base.kind == "f"}
        assert floats == {f for k, f in FIELD_LIMIT if k == kind}, kind


# The same contract as declared by the float64 reference model (hgdo.reference): a second,
# independent statement of the values, so a limit changed in the C alone is caught.
REFERENCE_LIMIT = {
    "HGDO_LIMIT_POSITION_M": reference.LIMIT_POSITION_M,
    "HGDO_LIMIT_VELOCITY_MPS": reference.LIMIT_VELOCITY_MPS,
    "HGDO_LIMIT_ACCEL_MPS2": reference.LIMIT_ACCEL_MPS2,
    "HGDO_LIMIT_ANGLE_RAD": reference.LIMIT_ANGLE_RAD,
    "HGDO_LIMIT_RATE_RADPS": reference.LIMIT_GYRO_RADPS,
    "HGDO_LIMIT_THRUST_N": reference.LIMIT_THRUST_N,
}


def test_c_input_limits_equal_the_reference_contract():
    assert set(REFERENCE_LIMIT) == set(LIMITS)
    for name, value in LIMITS.items():
        # the C value is the float32 of the contract's: equal to float32 rounding
        assert value == pytest.approx(REFERENCE_LIMIT[name], rel=1e-7), name


def _components():
    for (kind, field), limit_name in sorted(FIELD_LIMIT.items()):
        shape = DTYPES[kind][field].shape
        for index in range(shape[0] if shape else 1):
            yield kind, field, index if shape else None, limit_name


COMPONENTS = list(_components())


def _inputs(mode, kind, field, index, value):
    m = Measurement(position_m=(0.0, 0.0, 0.5))
    sp = Setpoint(mode, position_m=(0.0, 0.0, 0.5), thrust_n=0.3)
    target = m if kind == "measurement" else sp
    if index is None:
        setattr(target, field, value)
    else:
        vec = list(getattr(target, field))
        vec[index] = value
        setattr(target, field, tuple(vec))
    return m, sp


def _label(component):
    kind, field, index, _ = component
    return f"{kind}.{field}" + ("" if index is None else f"[{index}]")


@pytest.mark.parametrize("mode", ["position", "attitude"])
@pytest.mark.parametrize("component", COMPONENTS, ids=[_label(c) for c in COMPONENTS])
def test_core_input_limit_rejects_above_and_accepts_below(component, mode):
    kind, field, index, limit_name = component
    limit = LIMITS[limit_name]
    for sign in (1.0, -1.0):
        ctrl = Controller(Params.preset("crazyflie"))
        m, sp = _inputs(mode, kind, field, index, sign * INSIDE * limit)
        out = ctrl.step(m, sp, tick=0, check=False)
        assert out.status == lib.HGDO_OK, (sign * INSIDE, limit_name)
        assert np.all((out.motor >= 0.0) & (out.motor <= 1.0))

        # a rejected tick: error, hold flag, and the observers/filter left exactly as they were
        state_before = [bytes(ffi.buffer(ffi.addressof(ctrl._c, part)))
                        for part in ("obs1", "obs2", "ref")]
        m, sp = _inputs(mode, kind, field, index, sign * OUTSIDE * limit)
        out = ctrl.step(m, sp, tick=10, check=False)
        assert out.status == lib.HGDO_ERR_INPUT, (sign * OUTSIDE, limit_name)
        assert out.event_flags & lib.HGDO_FLAG_HOLD
        state_after = [bytes(ffi.buffer(ffi.addressof(ctrl._c, part)))
                       for part in ("obs1", "obs2", "ref")]
        assert state_after == state_before


@pytest.mark.parametrize("component", COMPONENTS, ids=[_label(c) for c in COMPONENTS])
def test_reference_input_limit_rejects_above_and_accepts_below(component):
    """The reference model's checks sit at the same edges (lockstep compares statuses only on
    flights far inside them)."""
    kind, field, index, limit_name = component
    limit = LIMITS[limit_name]
    for sign in (1.0, -1.0):
        for factor, status in ((INSIDE, lib.HGDO_OK), (OUTSIDE, lib.HGDO_ERR_INPUT)):
            ref = reference.ReferenceController(Params.preset("crazyflie"))
            m, sp = _inputs("position", kind, field, index, sign * factor * limit)
            assert ref.step(m, sp, tick=0)["status"] == status, (sign * factor, limit_name)


# ---- the firmware adapter, in firmware units -------------------------------------------------

DEG_PER_RAD = 180.0 / math.pi
LEGACY_PER_NEWTON = fwm.LEGACY_THRUST_FULL_SCALE / (4.0 * fwm.THRUST_MAX_N)

# (struct, member path, component or None, core limit, firmware units per core unit, setpoint
# mode that carries the member, both signs?)
FIRMWARE_FIELDS = (
    [("state", "position", c, "HGDO_LIMIT_POSITION_M", 1.0, "position", True) for c in "xyz"]
    + [("state", "velocity", c, "HGDO_LIMIT_VELOCITY_MPS", 1.0, "position", True) for c in "xyz"]
    + [("sensors", "gyro", c, "HGDO_LIMIT_RATE_RADPS", DEG_PER_RAD, "position", True)
       for c in "xyz"]
    + [("setpoint", "position", c, "HGDO_LIMIT_POSITION_M", 1.0, "position", True) for c in "xyz"]
    + [("setpoint", "velocity", c, "HGDO_LIMIT_VELOCITY_MPS", 1.0, "position", True)
       for c in "xyz"]
    + [("setpoint", "acceleration", c, "HGDO_LIMIT_ACCEL_MPS2", 1.0, "position", True)
       for c in "xyz"]
    + [("setpoint", "attitude", "yaw", "HGDO_LIMIT_ANGLE_RAD", DEG_PER_RAD, "position", True)]
    + [("setpoint", "attitude", c, "HGDO_LIMIT_ANGLE_RAD", DEG_PER_RAD, "attitude", True)
       for c in ("roll", "pitch", "yaw")]
    # legacy thrust below 1 is the null setpoint (motors off), so only the positive side
    + [("setpoint", "thrust", None, "HGDO_LIMIT_THRUST_N", LEGACY_PER_NEWTON, "attitude", False)]
)


def test_firmware_fields_cover_every_core_limit():
    assert {f[3] for f in FIRMWARE_FIELDS} == set(LIMITS)


def _firmware_label(f):
    return f"{f[0]}.{f[1]}" + ("" if f[2] is None else f".{f[2]}") + f"-{f[5]}"


def _firmware_status(member, mode, value):
    fw = fwm.FirmwareController("crazyflie")
    fwm.fill_state(fw.state, fw.sensors, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                   (0.0, 0.0, 0.0))
    sp = Setpoint("position", position_m=(0.0, 0.0, 0.5)) if mode == "position" else \
        Setpoint("attitude", thrust_n=0.3)
    fwm.fill_setpoint(fw.setpoint, sp)
    struct_name, path, component = member
    target = getattr(getattr(fw, struct_name), path) if component is not None else \
        getattr(fw, struct_name)
    setattr(target, component if component is not None else path, value)
    fw.step(1)
    return int(fw.core_output()["status"]), fw.setpoint_kind()


@pytest.mark.parametrize("field", FIRMWARE_FIELDS,
                         ids=[_firmware_label(f) for f in FIRMWARE_FIELDS])
def test_firmware_input_limit_rejects_above_and_accepts_below(field):
    struct_name, path, component, limit_name, scale, mode, both_signs = field
    limit_fw = LIMITS[limit_name] * scale
    for sign in ((1.0, -1.0) if both_signs else (1.0,)):
        status, kind = _firmware_status((struct_name, path, component), mode,
                                        sign * INSIDE * limit_fw)
        assert kind == mode  # the field really reached the core in that mode
        assert status == lib.HGDO_OK, (field, sign * INSIDE)
        status, kind = _firmware_status((struct_name, path, component), mode,
                                        sign * OUTSIDE * limit_fw)
        assert kind == mode
        assert status == lib.HGDO_ERR_INPUT, (field, sign * OUTSIDE)


# ---- limits of the adapter's own -------------------------------------------------------------

ADAPTER_SOURCE = (ROOT / "firmware_patch" / "src" / "hgdo_adapter.c").read_text()
ADAPTER_DEFINE = re.compile(r"^#define\s+(\w*(?:LIMIT|TOLERANCE)\w*)\s+([0-9.eE+-]+)f?\s", re.M)
ADAPTER_LIMITS = {name: float(value) for name, value in ADAPTER_DEFINE.findall(ADAPTER_SOURCE)}


def _scaled_quaternion(target, norm_sq_minus_one):
    """Identity-ish unit quaternion (a 0.3 rad roll) scaled so |q|^2 - 1 = norm_sq_minus_one."""
    half = 0.15
    k = math.sqrt(1.0 + norm_sq_minus_one)
    target.x, target.y, target.z, target.w = k * math.sin(half), 0.0, 0.0, k * math.cos(half)


def _probe_state_quaternion(fw, value):
    _scaled_quaternion(fw.state.attitudeQuaternion, value)


def _probe_setpoint_quaternion(fw, value):
    fwm.fill_setpoint(fw.setpoint, Setpoint("attitude", thrust_n=0.3))
    fw.setpoint.mode.quat = fwm.lib.modeAbs
    _scaled_quaternion(fw.setpoint.attitudeQuaternion, value)


def _probe_yaw_rate(fw, value):
    fw.setpoint.mode.yaw = fwm.lib.modeVelocity
    fw.setpoint.attitudeRate.yaw = value


def _probe_estimator_roll(fw, value):
    fw.state.attitude.roll = value


def _probe_estimator_yaw(fw, value):
    fw.state.attitude.yaw = value


def _probe_estimator_pitch(fw, value):
    fw.state.attitude.pitch = value


# define -> probes (each sets one firmware field to a signed multiple of the limit)
ADAPTER_PROBES = {
    "QUATERNION_NORM_SQ_TOLERANCE": [_probe_state_quaternion, _probe_setpoint_quaternion],
    "YAW_RATE_LIMIT_DEGPS": [_probe_yaw_rate],
    # the estimator's angles, which the adapter flies (state->attitude, degrees)
    "ATTITUDE_ROLL_YAW_LIMIT_DEG": [_probe_estimator_roll, _probe_estimator_yaw],
    "ATTITUDE_PITCH_LIMIT_DEG": [_probe_estimator_pitch],
}


def test_every_adapter_limit_define_has_a_probe():
    unprobed = sorted(set(ADAPTER_LIMITS) - set(ADAPTER_PROBES))
    assert not unprobed, f"adapter limits without a probe: {unprobed}"


@pytest.mark.parametrize("name,probe", [(n, p) for n, ps in ADAPTER_PROBES.items() for p in ps],
                         ids=[f"{n}-{p.__name__[7:]}" for n, ps in ADAPTER_PROBES.items()
                              for p in ps])
def test_adapter_own_limit_rejects_above_and_accepts_below(name, probe):
    if name not in ADAPTER_LIMITS:
        pytest.skip(f"{name} is not defined by this adapter")
    limit = ADAPTER_LIMITS[name]
    for sign in (1.0, -1.0):
        for factor, status in ((INSIDE, lib.HGDO_OK), (OUTSIDE, lib.HGDO_ERR_INPUT)):
            fw = fwm.FirmwareController("crazyflie")
            fwm.fill_state(fw.state, fw.sensors, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0),
                           (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            fwm.fill_setpoint(fw.setpoint, Setpoint("position", position_m=(0.0, 0.0, 0.5)))
            probe(fw, sign * factor * limit)
            fw.step(1)
            assert int(fw.core_output()["status"]) == status, (name, sign * factor)
