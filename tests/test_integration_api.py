"""The README's "Drive it from your own simulator": its examples run verbatim and do what
they say; the geometry constants the README and its figure use agree with the C mixer; the
firmware state filled from a quaternion is the one filled from the same Euler angles."""
import math
import pathlib
import re

import numpy as np
import pytest

import hgdo
from hgdo.crazyflie import firmware as fwm
from hgdo.controller.geometry import motor_forces_n, wrench_from_forces

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def section_blocks():
    text = README.read_text()
    start = text.index("## Drive it from your own simulator")
    end = text.index("\n## ", start + 10)
    return re.findall(r"```python\n(.*?)```", text[start:end], re.S)


def test_the_readme_examples_run_verbatim(capsys):
    blocks = section_blocks()
    assert len(blocks) == 2
    scope = {}
    exec(compile(blocks[0], "README example", "exec"), scope)   # asserts the hover inside
    assert "after 3 s: z = 0.5" in capsys.readouterr().out
    exec(compile(blocks[1], "README arrays example", "exec"), scope)
    assert scope["status"] == 0 and scope["not_ok"] == 0
    assert np.all(scope["out2"]["status"] == 0)


def test_geometry_constants_agree_with_the_wrench_the_c_mixer_applied():
    params = hgdo.Params.preset("crazyflie")
    ctrl = hgdo.Controller(params)
    rng = np.random.default_rng(5)
    seen = 0
    for tick in range(1, 401):
        meas = hgdo.Measurement(position_m=(0.0, 0.0, 0.45),
                                eta_rad=tuple(rng.normal(0.0, 0.1, 3)),
                                gyro_radps=tuple(rng.normal(0.0, 0.5, 3)))
        out = ctrl.step(meas, hgdo.Setpoint.hover((0.1, -0.1, 0.5), yaw_rad=0.3), tick)
        if not out.event_flags & hgdo.FLAGS["inner_ran"]:
            continue
        thrust, torque = wrench_from_forces(motor_forces_n(out.motor, params), params)
        # float32 mixer vs float64 here: relative 1e-5 of the thrust scale
        assert thrust == pytest.approx(float(out.thrust_n), rel=1e-5, abs=1e-6)
        np.testing.assert_allclose(torque, out.torque_nm, rtol=1e-4, atol=1e-8)
        seen += np.count_nonzero(np.abs(out.torque_nm) > 1e-6)
    assert seen > 300        # all three torque axes were exercised, not just zeros


def snapshot(fw):
    s = fw.state
    return (np.array([s.attitude.roll, s.attitude.pitch, s.attitude.yaw]),
            np.array([fw.sensors.acc.x, fw.sensors.acc.y, fw.sensors.acc.z]),
            (s.attitudeQuaternion.x, s.attitudeQuaternion.y, s.attitudeQuaternion.z,
             s.attitudeQuaternion.w))


def test_fill_state_from_a_quaternion_equals_fill_state_from_euler_angles():
    fw = fwm.FirmwareController(preset="crazyflie")
    args = ((0, 0, 0.5), (0.1, 0, 0))
    for eta in [(0.1, -0.2, 0.7), (-0.5, 0.4, -2.9), (0.0, 0.0, 0.0)]:
        fwm.fill_state(fw.state, fw.sensors, *args, eta, (0.1, 0.2, 0.3), (0.0, 0.5, 0.0))
        att_e, acc_e, quat_e = snapshot(fw)
        w, x, y, z = fwm.quaternion_from_eta(eta)
        fwm.fill_state(fw.state, fw.sensors, *args, gyro=(0.1, 0.2, 0.3),
                       acceleration=(0.0, 0.5, 0.0), quaternion=(x, y, z, w))
        att_q, acc_q, quat_q = snapshot(fw)
        assert quat_q == quat_e                      # stored as given, x, y, z, w
        # the Euler fields and the body specific force derived from the quaternion: the same
        # within the float32 rounding of degrees (4e-6 deg at 180 deg) and of g
        np.testing.assert_allclose(att_q, att_e, rtol=0, atol=2e-5)
        np.testing.assert_allclose(acc_q, acc_e, rtol=0, atol=1e-6)
    roll, pitch, yaw = fwm.eta_from_quaternion((0.0, 0.0, math.sin(0.5), math.cos(0.5)))
    assert (roll, pitch) == (0.0, 0.0) and yaw == pytest.approx(1.0, abs=1e-12)


def test_fill_state_attitude_mistakes_get_a_clear_error():
    fw = fwm.FirmwareController(preset="crazyflie")
    with pytest.raises(ValueError, match="exactly one of them"):
        fwm.fill_state(fw.state, fw.sensors, (0, 0, 0.5), (0, 0, 0), (0, 0, 0), (0, 0, 0),
                       quaternion=(0, 0, 0, 1))
    with pytest.raises(ValueError, match="exactly one of them"):
        fwm.fill_state(fw.state, fw.sensors, (0, 0, 0.5), (0, 0, 0), gyro=(0, 0, 0))
    with pytest.raises(ValueError, match="4 numbers"):
        fwm.fill_state(fw.state, fw.sensors, (0, 0, 0.5), (0, 0, 0), gyro=(0, 0, 0),
                       quaternion=(0, 0, 1))
    with pytest.raises(TypeError, match="gyro"):
        fwm.fill_state(fw.state, fw.sensors, (0, 0, 0.5), (0, 0, 0), (0, 0, 0))


def test_a_bad_quaternion_is_rejected_by_the_adapter_which_holds_the_last_motors():
    fw = fwm.FirmwareController(preset="crazyflie")
    sp = hgdo.Setpoint.hover((0.0, 0.0, 0.5))
    motors = []
    for tick in range(1, 21):
        fwm.fill_state(fw.state, fw.sensors, (0, 0, 0.45), (0, 0, 0), gyro=(0, 0, 0),
                       quaternion=(0.0, 0.0, 0.0, 1.0) if tick <= 10 else (0.0, 0.0, 0.0, 2.0))
        fwm.fill_setpoint(fw.setpoint, sp)
        fw.step(tick)
        motors.append([fw.control.normalizedForces[i] for i in range(4)])
    motors = np.array(motors)
    assert np.all(motors[9] > 0.0)
    # ticks 11..20 (|q| = 2) are within the 50-tick hold: the last valid command, unchanged
    assert np.array_equal(motors[10:], np.repeat(motors[9:10], 10, axis=0))
