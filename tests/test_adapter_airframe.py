"""The airframe on the host path: an own adapter instance flies another airframe.

On the vehicle the airframe is the firmware's macros (read-only params hgdo.armLength,
thrustMax, thrustMin, thrust2Torque, cfMass); hgdo_adapter_set_airframe (host build only)
gives an instance another and re-applies its preset on it.
"""
import math

import numpy as np
import pytest

from hgdo import ParamError
from hgdo import firmware as fwm
from hgdo.core import Setpoint

DEFAULT_AIRFRAME = dict(arm_length_m=fwm.ARM_LENGTH_M, thrust_max_n=fwm.THRUST_MAX_N,
                        thrust_min_n=fwm.THRUST_MIN_N, thrust_to_torque_m=fwm.THRUST2TORQUE_M,
                        mass_kg=fwm.CF_MASS_KG)
UPGRADE = dict(DEFAULT_AIRFRAME, thrust_max_n=0.18)  # thrust-upgrade motors, same vehicle
HOVER = (0.0, 0.0, 0.5)
TICKS = 300


def hover(fw, ticks=TICKS, first=1):
    """At rest at the hover setpoint: the motors carry the weight only."""
    for k in range(first, first + ticks):
        fwm.fill_state(fw.state, fw.sensors, HOVER, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                       (0.0, 0.0, 0.0))
        fwm.fill_setpoint(fw.setpoint, Setpoint.hover(HOVER))
        fw.step(k)
    return fw.motor_commands()


def all_params(fw):
    return {name: fw.get_param(name) for name in fw.param_names()}


def test_an_upgraded_airframe_hovers_on_a_smaller_motor_command():
    default = fwm.FirmwareController("crazyflie", own_instance=True)
    upgraded = fwm.FirmwareController("crazyflie", own_instance=True, airframe=UPGRADE)
    static = fwm.FirmwareController("crazyflie")
    m_default, m_upgraded, m_static = hover(default), hover(upgraded), hover(static)
    # same weight in newtons, normalised by 0.18 N instead of 0.12 N; float32 rounding of the
    # two divisions only (1e-5 relative)
    assert m_default[0] > 0.3
    np.testing.assert_allclose(m_upgraded, m_default * fwm.THRUST_MAX_N / 0.18, rtol=1e-5)
    assert upgraded.applied_params().motor_thrust_max_n == np.float32(0.18)
    assert upgraded.applied_params().thrust_max_n == np.float32(4 * 0.18)
    assert upgraded.get_param("hgdo.thrustMax") == np.float32(0.18)
    # the firmware's static instance still flies the macros, exactly as a default instance
    assert static.airframe() == default.airframe() == pytest.approx(DEFAULT_AIRFRAME, rel=0,
                                                                     abs=0)
    assert static.applied_params().motor_thrust_max_n == np.float32(fwm.THRUST_MAX_N)
    np.testing.assert_array_equal(m_static, m_default)
    assert upgraded.nonfinite_count() == 0


def applied_bytes(fw):
    return bytes(fwm.ffi.buffer(fw.applied_params(), fwm.ffi.sizeof("hgdo_params_t")))


def test_set_airframe_mid_flight_reapplies_the_preset_next_step():
    fw = fwm.FirmwareController("crazyflie", own_instance=True)
    fw.set_param("hgdo.eps1", 0.09)
    hover(fw)
    heavier = dict(UPGRADE, mass_kg=0.035)
    fresh = fwm.FirmwareController("crazyflie", own_instance=True, airframe=heavier)
    fw.set_airframe(**heavier)
    assert fw.applied_params().motor_thrust_max_n == np.float32(fwm.THRUST_MAX_N)  # not yet
    hover(fw, 1, first=TICKS + 1)
    hover(fresh, 1)
    # the next step flies the preset on the new airframe: the same set as a fresh instance
    assert applied_bytes(fw) == applied_bytes(fresh)
    assert fw.get_param("hgdo.eps1") == np.float32(fwm.Params.preset("crazyflie").eps1)
    assert fw.get_param("hgdo.mass") == np.float32(0.035)  # the crazyflie preset takes it
    # after a controller switch (init) it flies exactly as the fresh one. (Held at rest with
    # no plant the observer's estimate is carried over the switch of mass, so only a restart
    # makes the two comparable tick by tick.)
    fw.init()
    fresh.init()
    np.testing.assert_array_equal(hover(fw), hover(fresh))


@pytest.mark.parametrize("change, field", [
    (dict(thrust_min_n=0.2), "thrust_min_n"),          # thrust_min >= thrust_max
    (dict(thrust_min_n=0.18), "thrust_min_n"),           # equal is rejected too
    (dict(arm_length_m=-0.046), "arm_length_m"),
    (dict(thrust_max_n=math.nan), "thrust_max_n"),
    (dict(mass_kg=math.inf), "mass_kg"),
])
def test_an_invalid_airframe_is_rejected_and_changes_nothing(change, field):
    fw = fwm.FirmwareController("crazyflie", own_instance=True, airframe=UPGRADE)
    twin = fwm.FirmwareController("crazyflie", own_instance=True, airframe=UPGRADE)
    hover(fw, 50)
    hover(twin, 50)
    params_before = all_params(fw)
    airframe_before = fw.airframe()
    with pytest.raises(ParamError) as err:
        fw.set_airframe(**dict(UPGRADE, **change))
    assert err.value.field == field, str(err.value)
    assert fw.airframe() == airframe_before
    assert all_params(fw) == params_before
    # what happens next: it flies on exactly as its untouched twin, nothing non-finite stored
    np.testing.assert_array_equal(hover(fw, 100, first=51), hover(twin, 100, first=51))
    assert fw.get_log("hgdo.nRejPar") == 0
    assert fw.nonfinite_count() == 0


def test_the_static_instance_keeps_the_firmware_macros():
    static = fwm.FirmwareController("crazyflie")
    with pytest.raises(ParamError) as err:
        static.set_airframe(**UPGRADE)
    assert err.value.field == "airframe"
    with pytest.raises(ParamError):
        fwm.FirmwareController("crazyflie", airframe=UPGRADE)
    with pytest.raises(ParamError):
        static.set_param("hgdo.thrustMax", 0.18)  # read-only, as on the vehicle
    assert static.get_param("hgdo.thrustMax") == fwm.THRUST_MAX_N
