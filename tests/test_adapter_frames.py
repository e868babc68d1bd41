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
