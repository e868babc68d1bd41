"""The firmware adapter's frame conversion of body-frame velocity setpoints (the client's
hover mode, setpoint.velocity_body): world = Rz(psi) body with psi the measured yaw, for both
components at once (a single-component check cannot tell the sign of the cross term)."""
import math

import numpy as np
import pytest

from hgdo import Setpoint
from hgdo.crazyflie import firmware as fwm

lib = fwm.lib


@pytest.mark.parametrize("yaw", [0.4, math.pi / 2, -2.5])
def test_body_frame_velocity_setpoint_is_rotated_by_the_measured_yaw(yaw):
    fw = fwm.FirmwareController("crazyflie")
    fwm.fill_state(fw.state, fw.sensors, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, yaw),
                   (0.0, 0.0, 0.0))
    sp = fw.setpoint
    fwm.fill_setpoint(sp, Setpoint.hover((0.0, 0.0, 0.5)))
    sp.mode.x = sp.mode.y = lib.modeVelocity
    sp.velocity_body = True
    body = (0.3, -0.2)
    sp.velocity.x, sp.velocity.y = body
    fw.step(1)
    assert fw.setpoint_kind() == "position"
    world = fw.core_setpoint()["velocity_mps"]
    c, s = math.cos(yaw), math.sin(yaw)
    expected = (c * body[0] - s * body[1], s * body[0] + c * body[1])
    # float32 sin/cos of the yaw recovered from the quaternion: a few ulp of 0.3 m/s
    np.testing.assert_allclose(world[:2], expected, atol=1e-6)
    # velocity mode on x/y: the position target follows the vehicle (no position error)
    np.testing.assert_allclose(fw.core_setpoint()["position_m"][:2], [0.0, 0.0], atol=1e-7)


def _quaternion_xyzw(roll, pitch, yaw):
    """ZYX Euler angles to the firmware's body-to-world quaternion, stored x, y, z, w."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


@pytest.mark.parametrize("eta", [(0.2, -0.3, 0.5), (-0.4, 0.25, -2.0)])
def test_quaternion_attitude_setpoint_gives_its_zyx_angles(eta):
    # The adapter flies the estimator's angles, so the quaternion-to-Euler conversion is used
    # only for setpoints (attitude as a quaternion, full-state): with roll, pitch and yaw all
    # non-zero a swapped component or sign in any of the three formulas shows.
    fw = fwm.FirmwareController("crazyflie")
    fwm.fill_state(fw.state, fw.sensors, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                   (0.0, 0.0, 0.0))
    sp = fw.setpoint
    fwm.fill_setpoint(sp, Setpoint("attitude", thrust_n=0.3))
    sp.mode.roll = sp.mode.pitch = lib.modeDisable
    sp.mode.quat = lib.modeAbs
    q = sp.attitudeQuaternion
    q.x, q.y, q.z, q.w = _quaternion_xyzw(*eta)
    fw.step(1)
    assert fw.setpoint_kind() == "attitude"
    # float32 atan2f/asinf of a float32 unit quaternion: a few ulp of 2 rad
    np.testing.assert_allclose(fw.core_setpoint()["eta_rad"], eta, atol=2e-6)
