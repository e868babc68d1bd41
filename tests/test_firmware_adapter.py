"""The firmware adapter (firmware_patch/src/hgdo_adapter.c) on the host: controllerOutOfTree
driven tick by tick at 1 kHz with firmware units, as stabilizer.c drives it."""
import math

import numpy as np
import pytest

from hgdo import Controller, Measurement, Params, Setpoint, sim
from hgdo.crazyflie import firmware as fwm
from hgdo.simulation.plant import PlantParams

lib, ffi = fwm.lib, fwm.ffi


AIRFRAME_FIELDS = ("arm_length_m", "thrust_to_torque_m", "motor_thrust_max_n", "thrust_max_n",
                   "motor_thrust_min_n", "mass_kg")


@pytest.fixture
def fw():
    return fwm.FirmwareController("crazyflie")


def hover_state(fw, z=0.5, eta=(0.0, 0.0, 0.0), gyro=(0.0, 0.0, 0.0)):
    fwm.fill_state(fw.state, fw.sensors, (0.0, 0.0, z), (0.0, 0.0, 0.0), eta, gyro)


def run(fw, sp, ticks, start=1):
    fwm.fill_setpoint(fw.setpoint, sp)
    for tick in range(start, start + ticks):
        fw.step(tick)
    return start + ticks


def test_host_types_have_the_firmware_host_layout():
    # the firmware's own stabilizer_types.h compiled for x86-64 gives these (4-byte enums);
    # on the Cortex-M4 setpoint_t is 128 bytes (1-byte enums): nothing here depends on that
    assert ffi.sizeof("setpoint_t") == 152
    assert ffi.sizeof("state_t") == 80
    assert ffi.sizeof("sensorData_t") == 56
    assert ffi.sizeof("control_t") == 20
    assert ffi.offsetof("control_t", "controlMode") == 16
    assert ffi.offsetof("setpoint_t", "mode") == 124
    assert ffi.offsetof("state_t", "position") == 32
    q = ffi.new("quaternion_t *")
    q.q0 = 1.0  # the union stores x, y, z, w: q0 aliases x
    assert q.x == 1.0 and q.w == 0.0


def test_every_param_and_log_name_fits_the_firmware_limit(fw):
    # the firmware's elf check: "group.name" at most 25 characters
    for name in fw.param_names() + fw.log_names():
        assert len(name) <= 25, name
    assert "hgdo.eps1" in fw.param_names() and "hgdo.cycMean" in fw.log_names()
    assert fw.param_info("hgdo.eps1")["persistent"]


def test_known_attitude_proves_pitch_sign_and_quaternion_order(fw):
    roll, pitch_nose_up, yaw = 20.0, 10.0, 30.0  # degrees, as a pilot reads them
    eta = (math.radians(roll), -math.radians(pitch_nose_up), math.radians(yaw))
    hover_state(fw, eta=eta, gyro=(0.1, -0.2, 0.3))
    # the adapter reads the estimator's angles (degrees, legacy pitch sign); the quaternion
    # of the same attitude (x, y, z, w order) is only checked
    assert (fw.state.attitude.roll, fw.state.attitude.pitch, fw.state.attitude.yaw) == \
        pytest.approx((roll, pitch_nose_up, yaw), abs=1e-5)
    qw, qx, qy, qz = fwm.quaternion_from_eta(eta)
    q = fw.state.attitudeQuaternion
    assert (q.x, q.y, q.z, q.w) == pytest.approx((qx, qy, qz, qw), abs=1e-7)
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover())
    fw.step(2)
    m = fw.core_measurement()
    # nose up is negative theta in the right-handed ZYX convention; float32 degrees times the
    # float32 DEG_TO_RAD: a few ulp of 0.5 rad, 1e-6 rad
    np.testing.assert_allclose(m["eta_rad"], eta, atol=1e-6)
    np.testing.assert_allclose(m["gyro_radps"], (0.1, -0.2, 0.3), rtol=1e-6)
    # the legacy sign on the way in: a manual setpoint with +10 deg pitch (nose up)
    fw.setpoint.mode.x = fw.setpoint.mode.y = fw.setpoint.mode.z = lib.modeDisable
    fw.setpoint.mode.roll = fw.setpoint.mode.pitch = fw.setpoint.mode.yaw = lib.modeAbs
    fw.setpoint.attitude.roll, fw.setpoint.attitude.pitch = 0.0, 10.0
    fw.setpoint.thrust = 30000.0
    fw.step(4)
    sp = fw.core_setpoint()
    assert fw.setpoint_kind() == "attitude"
    assert sp["eta_rad"][1] == pytest.approx(-math.radians(10.0), abs=1e-7)
    # legacy thrust scale: 65535 is four motors at THRUST_MAX (0.48 N)
    assert sp["thrust_n"] == pytest.approx(30000.0 / 65535.0 * 0.48, rel=1e-6)


def test_adapter_matches_the_core_in_lockstep():
    """Same conversions, same C: the adapter's output equals a core fed the adapter's
    converted inputs, bit for bit, through a closed-loop flight with noise."""
    pp = PlantParams.crazyflie()
    flight = sim.fly(None, pp, 4.0, sim.lemniscate, force_fn=sim.sinusoidal_force(pp.mass),
                     state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=3,
                     record_inputs=True, driver=sim.FirmwareDriver("crazyflie"))
    applied = lib.hgdo_adapter_params()  # the crazyflie preset on the firmware's airframe
    params = Params.preset("crazyflie").replace(
        **{name: float(getattr(applied, name)) for name in AIRFRAME_FIELDS})
    core = Controller(params).run_batch(flight.measurements, flight.setpoints, 1)
    np.testing.assert_array_equal(core["motor"], flight.motor.astype(np.float32))
    np.testing.assert_array_equal(core["dhat1_mps2"], flight.dhat1.astype(np.float32))
    # and the conversions are the SI values to float32 rounding (angles via the quaternion)
    np.testing.assert_allclose(flight.measurements["position_m"][-1],
                               flight.position[-2], atol=0.02)  # noise + 10 ms hold


def test_skipped_ticks_keep_the_previous_output(fw):
    hover_state(fw, z=0.45)
    next_tick = run(fw, Setpoint.hover((0.0, 0.0, 0.5)), 20)
    before = list(fw.control.normalizedForces)
    fw.sensors.gyro.x = 30.0  # would change the torque if the attitude loop ran
    fw.step(next_tick)  # odd tick: no loop runs at 500 Hz / 100 Hz
    assert list(fw.control.normalizedForces) == before
    assert fw.control.controlMode == lib.controlModeForce
    fw.step(next_tick + 1)  # even tick: the attitude loop reacts
    assert list(fw.control.normalizedForces) != before


def test_null_setpoint_cuts_thrust_and_resets(fw):
    hover_state(fw, z=0.3)
    tick = run(fw, Setpoint.hover((0.0, 0.0, 0.5)), 50)
    assert min(fw.control.normalizedForces) > 0.1
    assert fw.core_output()["dhat1_mps2"][2] != 0.0
    ffi.memmove(fw.setpoint, b"\0" * ffi.sizeof("setpoint_t"), ffi.sizeof("setpoint_t"))
    fw.step(tick)
    assert fw.setpoint_kind() == "off"
    assert list(fw.control.normalizedForces) == [0.0, 0.0, 0.0, 0.0]
    out = fw.core_output()
    assert out["event_flags"] & lib.HGDO_FLAG_CUT
    # integrating state restarted: the next position tick starts the observer from zero
    run(fw, Setpoint.hover((0.0, 0.0, 0.5)), 1, start=tick + 9)
    assert np.all(fw.core_output()["dhat1_mps2"] == 0.0)


def test_param_write_mid_flight_applies_on_the_next_step(fw):
    hover_state(fw)
    tick = run(fw, Setpoint.hover((0.0, 0.0, 0.5)), 30)
    preset_eps1 = Params.preset("crazyflie").eps1
    fw.set_param("hgdo.eps1", 0.07)
    # the callback only raised a flag: the running controller is unchanged until it steps
    assert lib.hgdo_adapter_params().eps1 == pytest.approx(preset_eps1)
    fw.step(tick)
    assert lib.hgdo_adapter_params().eps1 == pytest.approx(0.07)
    assert fw.get_log("hgdo.nRejPar") == 0
    # an invalid value is rejected at that step, the previous one restored and counted
    fw.set_param("hgdo.eps1", -1.0)
    fw.step(tick + 1)
    assert lib.hgdo_adapter_params().eps1 == pytest.approx(0.07)
    assert fw.get_param("hgdo.eps1") == pytest.approx(0.07)
    assert fw.get_log("hgdo.nRejPar") == 1
    fw.set_param("hgdo.outMode", 9)
    fw.step(tick + 2)
    assert fw.get_param("hgdo.outMode") == 0 and fw.get_log("hgdo.nRejPar") == 2
    with pytest.raises(Exception, match="does not fit"):
        fw.set_param("hgdo.observer", 300)  # not even representable in the uint8


def test_preset_write_reloads_every_tunable(fw):
    fw.set_param("hgdo.lam1x", 3.0)
    fw.step(1)
    assert fw.get_param("hgdo.lam1x") == pytest.approx(3.0)
    fw.set_param("hgdo.preset", 0)  # paper
    fw.step(2)
    assert fw.get_param("hgdo.lam1x") == pytest.approx(0.358)
    assert fw.get_param("hgdo.mass") == pytest.approx(0.028)
    assert lib.hgdo_adapter_params().k2[1] == pytest.approx(13.6547)


def test_force_torque_mode_gives_the_same_motors_through_the_firmware_mixer(fw):
    hover_state(fw, z=0.45, eta=(0.05, -0.03, 0.2), gyro=(0.2, 0.1, -0.1))
    run(fw, Setpoint.hover((0.1, 0.0, 0.5)), 20)
    force_mode = fw.motor_commands()
    fw.set_param("hgdo.outMode", lib.HGDO_OUT_FORCE_TORQUE)
    fw.step(21)
    fw.step(22)
    assert fw.control.controlMode == lib.controlModeForceTorque
    # the firmware's X allocation of our applied wrench reproduces our motor forces (float32
    # rounding through thrust/torque and back: 1e-5 of full scale)
    np.testing.assert_allclose(fw.motor_commands(), fw.core_output()["motor"], atol=1e-5)
    assert np.all(np.abs(force_mode - fw.motor_commands()) < 0.05)


def test_setpoint_modes(fw):
    hover_state(fw, z=0.5, eta=(0.0, 0.0, 0.4))
    # velocity mode on x: no position error, the velocity is the reference
    sp = fw.setpoint
    fwm.fill_setpoint(sp, Setpoint.hover((5.0, 0.0, 0.5)))
    sp.mode.x = lib.modeVelocity
    sp.velocity.x = 0.3
    fw.step(10)
    core_sp = fw.core_setpoint()
    assert fw.setpoint_kind() == "position"
    assert core_sp["position_m"][0] == pytest.approx(0.0) and core_sp["velocity_mps"][0] == \
        pytest.approx(0.3)
    # body-frame velocity (the client's hover mode) is turned into the world frame by yaw
    sp.mode.y = lib.modeVelocity
    sp.velocity_body = True
    sp.velocity.x, sp.velocity.y = 0.3, 0.0
    fw.step(20)
    v = fw.core_setpoint()["velocity_mps"]
    assert v[0] == pytest.approx(0.3 * math.cos(0.4), abs=1e-6)
    assert v[1] == pytest.approx(0.3 * math.sin(0.4), abs=1e-6)
    # yaw rate is integrated at the 1 kHz tick, from the measured yaw after a restart (before
    # it, the modeAbs yaw of 0 above was the target)
    fw.init()
    sp.velocity_body = False
    sp.mode.yaw = lib.modeVelocity
    sp.attitudeRate.yaw = 90.0  # deg/s
    for tick in range(21, 121):
        fw.step(tick)
    assert fw.core_setpoint()["yaw_rad"] == pytest.approx(0.4 + math.radians(9.0), abs=1e-5)
    # manual thrust 0 means motors off, as the PID controller treats it
    fwm.fill_setpoint(sp, Setpoint("attitude", thrust_n=0.0))
    fw.step(122)
    assert fw.setpoint_kind() == "off"
    assert list(fw.control.normalizedForces) == [0.0] * 4
    # rate mode on roll/pitch is not supported: flown level on the given thrust, counted
    fwm.fill_setpoint(sp, Setpoint("attitude", thrust_n=0.2))
    sp.mode.roll = sp.mode.pitch = lib.modeVelocity
    fw.step(124)
    assert fw.setpoint_kind() == "unsupported"
    assert fw.get_log("hgdo.nUnsup") == 1
    np.testing.assert_array_equal(fw.core_setpoint()["eta_rad"][:2], [0.0, 0.0])
    assert fw.core_setpoint()["thrust_n"] == pytest.approx(0.2, rel=1e-4)


def test_bad_state_never_reaches_the_motors(fw):
    hover_state(fw, z=0.45)
    tick = run(fw, Setpoint.hover((0.0, 0.0, 0.5)), 39)
    held = list(fw.control.normalizedForces)
    fw.state.velocity.y = float("nan")  # from outer tick 40, which reads the velocity
    for k in range(60):
        fw.step(tick + k)
        forces = list(fw.control.normalizedForces)
        # the last valid output for fault_hold_ticks (50), then zero
        assert forces == (held if k < 50 else [0.0] * 4), k
    assert fw.get_log("hgdo.nBadIn") == 60
    assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT


def test_init_restarts_state_and_keeps_tuning(fw):
    fw.set_param("hgdo.eps2", 0.02)
    hover_state(fw, z=0.3)
    run(fw, Setpoint.hover((0.0, 0.0, 0.5)), 30)
    fw.init()  # a controller switch
    assert fw.get_log("hgdo.cycMax") == 0
    assert lib.hgdo_adapter_params().eps2 == pytest.approx(0.02)
    assert fw.test()


@pytest.mark.parametrize("scenario", ["hover", "lemniscate"])
def test_closed_loop_through_the_adapter(scenario):
    pp = PlantParams.crazyflie()
    if scenario == "hover":
        f = sim.fly(None, pp, 10.0, sim.hover((0.5, 0.5, 0.5)),
                    force_fn=sim.constant_force((pp.mass * 0.3, 0.0, 0.0)),
                    start_position=(0.5, 0.5, 0.5), state_rate_hz=100,
                    noise=sim.SensorNoise.crazyflie(), driver=sim.FirmwareDriver())
        # HGDO removes the constant push: over the last 3 s the mean offset is within the
        # position noise (1 mm) filtered by the loop; seen < 0.5 mm
        offset = (f.position - f.setpoint_position)[-3000:].mean(axis=0)
        assert np.all(np.abs(offset) < 2e-3), offset
    else:
        f = sim.fly(None, pp, 40.0, sim.lemniscate, force_fn=sim.sinusoidal_force(pp.mass),
                    state_rate_hz=100, noise=sim.SensorNoise.crazyflie(),
                    driver=sim.FirmwareDriver())
        # with the realistic plant (motor lag, drag, 100 Hz estimate, noise) the flight through
        # the adapter tracks within a few mm RMS; SMC alone is ~50 mm (test_closed_loop)
        assert np.all(f.rms_position_error(start_s=2.0) < 6e-3), f.rms_position_error(2.0)
    assert np.all(f.status == 0)
