"""Issue 9, firmware-adapter side: fault containment in controllerOutOfTree (the wrench in
ForceTorque mode, the yaw target, quaternion checks), full-state setpoints, the airframe
constants from the firmware's macros, the parameter snapshot and the cycle logs."""
import math
import subprocess
import sys

import numpy as np
import pytest

from hgdo import Params, Setpoint
from hgdo.crazyflie import firmware as fwm

lib, ffi = fwm.lib, fwm.ffi

HOLD_TICKS = 50        # the core's fault_hold_ticks of both presets
RECOVERY_TICKS = 2     # stated in firmware_patch/README.md: motors back by the next inner tick


@pytest.fixture
def fw():
    return fwm.FirmwareController("crazyflie")


def hover_state(fw, position=(0.0, 0.0, 0.5), eta=(0.0, 0.0, 0.0)):
    fwm.fill_state(fw.state, fw.sensors, position, (0.0, 0.0, 0.0), eta, (0.0, 0.0, 0.0))


def hover_stream_setpoint(fw, yaw_rate_degps=0.0):
    """The client's hover setpoint (generic type 5): x/y body velocity, z absolute, yaw rate."""
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    sp = fw.setpoint
    sp.mode.x = sp.mode.y = lib.modeVelocity
    sp.velocity_body = True
    sp.velocity.x = sp.velocity.y = 0.0
    sp.mode.yaw = lib.modeVelocity
    sp.attitudeRate.yaw = yaw_rate_degps


def assert_adapter_state_finite():
    # every float of the adapter's state (controller, applied and pending parameters,
    # tunables, converted inputs, output, yaw target, logs) is finite
    assert lib.hgdo_adapter_nonfinite_count() == 0


def test_force_torque_wrench_follows_the_cut_schedule(fw):
    fw.set_param("hgdo.outMode", lib.HGDO_OUT_FORCE_TORQUE)
    hover_state(fw)
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    for tick in range(1, 500):
        fw.step(tick)
    assert fw.control.controlMode == lib.controlModeForceTorque
    held = (fw.control.thrustSi, fw.control.torqueX, fw.control.torqueY, fw.control.torqueZ)
    assert held[0] > 0.05  # flying (the static test state makes the observer lower it)
    fw.state.position.x = float("nan")  # from outer tick 500, which reads the position
    for k in range(2000):
        fw.step(500 + k)
        wrench = (fw.control.thrustSi, fw.control.torqueX, fw.control.torqueY,
                  fw.control.torqueZ)
        assert all(math.isfinite(v) for v in wrench), k
        # the core's schedule: the last valid wrench for fault_hold_ticks, then zero
        assert wrench == (held if k < HOLD_TICKS else (0.0, 0.0, 0.0, 0.0)), k
    assert np.all(fw.motor_commands() == 0.0)
    assert fw.get_log("hgdo.thrust") == 0.0
    assert_adapter_state_finite()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf"), 1e30])
def test_one_bad_yaw_rate_setpoint_faults_only_its_own_ticks(fw, bad):
    hover_state(fw)
    hover_stream_setpoint(fw)
    tick = 1
    for _ in range(299):
        fw.step(tick)
        tick += 1
    yaw_before = fw.core_setpoint()["yaw_rad"]
    held = list(fw.control.normalizedForces)
    # one setpoint at 100 Hz: the commander hands it to 10 consecutive 1 kHz steps, here from
    # outer tick 300 (the ticks that read the setpoint: outer ticks, and every tick of a fault)
    fw.setpoint.attitudeRate.yaw = bad
    for k in range(10):
        fw.step(tick)
        tick += 1
        assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT
        assert list(fw.control.normalizedForces) == held  # held, within the 50 ms budget
        assert_adapter_state_finite()
    hover_stream_setpoint(fw)
    back = None
    for k in range(1000):
        fw.step(tick)
        tick += 1
        assert fw.get_log("hgdo.status") == lib.HGDO_OK, k
        if back is None and min(fw.control.normalizedForces) > 0.1:
            back = k + 1
    assert back is not None and back <= RECOVERY_TICKS, back
    assert fw.get_log("hgdo.nBadIn") == 10
    # the bad rate was never integrated into the yaw target
    assert fw.core_setpoint()["yaw_rad"] == yaw_before
    assert min(fw.control.normalizedForces) > 0.1
    assert_adapter_state_finite()


def test_nan_quaternion_on_the_first_tick_after_off_is_not_latched(fw):
    hover_state(fw, eta=(0.0, 0.0, 0.3))
    hover_stream_setpoint(fw)
    for tick in range(1, 101):
        fw.step(tick)
    ffi.memmove(fw.setpoint, b"\0" * ffi.sizeof("setpoint_t"), ffi.sizeof("setpoint_t"))
    fw.step(101)
    assert fw.setpoint_kind() == "off"
    hover_stream_setpoint(fw)
    fw.state.attitudeQuaternion.w = float("nan")
    fw.step(102)
    assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT
    assert_adapter_state_finite()
    hover_state(fw, eta=(0.0, 0.0, 0.3))
    for tick in range(103, 400):
        fw.step(tick)
        assert fw.get_log("hgdo.status") == lib.HGDO_OK
    # the yaw target came from the first valid measurement, not the NaN one
    assert fw.core_setpoint()["yaw_rad"] == pytest.approx(0.3, abs=1e-6)
    assert min(fw.control.normalizedForces) > 0.1


@pytest.mark.parametrize("xyzw", [(0.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, float("inf")),
                                  (0.5, 0.5, 0.5, float("nan")), (0.0, 0.0, 0.0, 1.05),
                                  (0.0, 0.0, 0.0, 0.95), (1e30, 0.0, 0.0, 0.0)])
def test_bad_state_quaternion_is_bad_input(fw, xyzw):
    hover_state(fw)
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    for tick in range(1, 100):
        fw.step(tick)
    held = list(fw.control.normalizedForces)
    q = fw.state.attitudeQuaternion
    q.x, q.y, q.z, q.w = xyzw
    for k in range(HOLD_TICKS + 5):  # from outer tick 100
        fw.step(100 + k)
        assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT
        assert list(fw.control.normalizedForces) == (held if k < HOLD_TICKS else [0.0] * 4)
    assert_adapter_state_finite()


@pytest.mark.parametrize("field,value", [("roll", float("nan")), ("pitch", float("inf")),
                                         ("yaw", -float("inf")), ("roll", 180.02),
                                         ("pitch", 90.02), ("yaw", -1e30)])
def test_bad_estimator_angle_is_bad_input(fw, field, value):
    # the adapter flies the estimator's state->attitude: a value no estimator writes (beyond
    # atan2's +-180 deg, asin's +-90 deg, or non-finite) is held then cut like any bad input,
    # and recovers when valid angles return
    hover_state(fw)
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    for tick in range(1, 100):
        fw.step(tick)
    held = list(fw.control.normalizedForces)
    setattr(fw.state.attitude, field, value)
    for k in range(HOLD_TICKS + 5):  # from outer tick 100
        fw.step(100 + k)
        assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT
        assert list(fw.control.normalizedForces) == (held if k < HOLD_TICKS else [0.0] * 4)
    assert_adapter_state_finite()
    hover_state(fw)
    for tick in range(200, 400):
        fw.step(tick)
        assert fw.get_log("hgdo.status") == lib.HGDO_OK
    assert min(fw.control.normalizedForces) > 0.1


def test_quaternion_within_the_norm_tolerance_is_accepted_and_normalised(fw):
    # |q| within 1 % of 1 is accepted (estimators renormalise every update; 1 % covers any
    # float32 drift); the angles are the estimator's (state->attitude: 1e-6 rad)
    eta = (0.1, -0.2, 0.3)
    hover_state(fw, eta=eta)
    q = fw.state.attitudeQuaternion
    q.x, q.y, q.z, q.w = (1.009 * v for v in (q.x, q.y, q.z, q.w))
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    fw.step(2)
    assert fw.get_log("hgdo.status") == lib.HGDO_OK
    np.testing.assert_allclose(fw.core_measurement()["eta_rad"], eta, atol=1e-6)


@pytest.mark.parametrize("xyzw", [(0.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, float("inf")),
                                  (0.0, 0.0, 0.0, 2.0)])
def test_bad_setpoint_quaternion_is_bad_input(fw, xyzw):
    hover_state(fw)
    fwm.fill_setpoint(fw.setpoint, Setpoint("attitude", thrust_n=0.3))
    sp = fw.setpoint
    sp.mode.roll = sp.mode.pitch = lib.modeDisable
    sp.mode.quat = lib.modeAbs
    sp.attitudeQuaternion.x, sp.attitudeQuaternion.y = 0.0, 0.0
    sp.attitudeQuaternion.z, sp.attitudeQuaternion.w = 0.0, 1.0
    fw.step(2)
    assert fw.get_log("hgdo.status") == lib.HGDO_OK and fw.setpoint_kind() == "attitude"
    q = sp.attitudeQuaternion
    q.x, q.y, q.z, q.w = xyzw
    fw.step(4)
    assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT
    assert_adapter_state_finite()


def full_state_setpoint(sp, position, velocity, acceleration, yaw_rad):
    """What crtp_commander_generic.c's fullStateDecoder writes (cflib's
    send_full_state_setpoint, crazyswarm's cmdFullState)."""
    ffi.memmove(sp, b"\0" * ffi.sizeof("setpoint_t"), ffi.sizeof("setpoint_t"))
    m = sp.mode
    m.x = m.y = m.z = lib.modeAbs
    m.quat = lib.modeAbs
    m.roll = m.pitch = m.yaw = lib.modeDisable
    sp.position.x, sp.position.y, sp.position.z = position
    sp.velocity.x, sp.velocity.y, sp.velocity.z = velocity
    sp.acceleration.x, sp.acceleration.y, sp.acceleration.z = acceleration
    sp.attitudeRate.roll, sp.attitudeRate.pitch, sp.attitudeRate.yaw = 1.0, 2.0, 3.0
    sp.attitudeQuaternion.x = sp.attitudeQuaternion.y = 0.0
    sp.attitudeQuaternion.z = math.sin(yaw_rad / 2)
    sp.attitudeQuaternion.w = math.cos(yaw_rad / 2)


def test_full_state_setpoint_flies_as_position_with_feed_forward_and_yaw(fw):
    hover_state(fw)
    full_state_setpoint(fw.setpoint, (0.2, -0.1, 0.6), (0.3, 0.1, -0.2), (1.0, -0.5, 0.25),
                        math.radians(40.0))
    fw.step(10)
    assert fw.setpoint_kind() == "position"
    assert fw.get_log("hgdo.nUnsup") == 0
    sp = fw.core_setpoint()
    assert sp["mode"] == lib.HGDO_MODE_POSITION
    # float32 of the firmware's values: exact conversions
    np.testing.assert_array_equal(sp["position_m"], np.float32([0.2, -0.1, 0.6]))
    np.testing.assert_array_equal(sp["velocity_mps"], np.float32([0.3, 0.1, -0.2]))
    np.testing.assert_array_equal(sp["acceleration_mps2"], np.float32([1.0, -0.5, 0.25]))
    # yaw from the quaternion (float32 atan2: 1e-6 rad)
    assert sp["yaw_rad"] == pytest.approx(math.radians(40.0), abs=1e-6)
    # a quaternion with roll/pitch: only its yaw is used (the position loop sets the tilt)
    eta = (0.2, -0.1, -1.0)
    qw, qx, qy, qz = fwm.quaternion_from_eta(eta)
    q = fw.setpoint.attitudeQuaternion
    q.x, q.y, q.z, q.w = qx, qy, qz, qw
    fw.step(20)
    assert fw.core_setpoint()["yaw_rad"] == pytest.approx(-1.0, abs=1e-6)


def test_airframe_constants_are_the_firmware_macros_and_read_only(fw):
    # host build: firmware_patch/host/include/platform_defaults.h, the firmware's defaults
    # for a CF2.1 with 2.1+ propellers (platform_defaults_cf2.h)
    expected = {"hgdo.armLength": 0.046, "hgdo.thrustMax": 0.12,
                "hgdo.thrustMin": 0.012817578393224994, "hgdo.thrust2Torque": 0.0069928948992470565,
                "hgdo.cfMass": 0.029}
    for name, value in expected.items():
        assert fw.param_info(name)["read_only"], name
        assert fw.get_param(name) == np.float32(value), name
        with pytest.raises(Exception, match="read-only"):
            fw.set_param(name, 1.0)
    p = lib.hgdo_adapter_params()
    assert p.arm_length_m == np.float32(0.046)
    assert p.thrust_to_torque_m == np.float32(0.0069928948992470565)
    assert p.motor_thrust_max_n == np.float32(0.12)
    assert p.thrust_max_n == np.float32(4 * np.float32(0.12))
    assert p.mass_kg == np.float32(0.029)
    assert p.motor_thrust_min_n == np.float32(0.012817578393224994)  # the motors' dead zone
    # the paper preset keeps the airframe (the vehicle is what it is) and its own mass
    fw.set_param("hgdo.preset", 0)
    fw.step(1)
    p = lib.hgdo_adapter_params()
    assert p.thrust_to_torque_m == np.float32(0.0069928948992470565)
    assert p.mass_kg == np.float32(0.028)
    assert p.motor_thrust_min_n == np.float32(0.012817578393224994)


DEFAULTS_SCRIPT = r"""
import json
from hgdo.crazyflie import firmware as fwm
fw = fwm.FirmwareController.__new__(fwm.FirmwareController)
fw._params = fwm._table(fwm.lib.hgdo_host_param_table_hgdo(), "hgdo")
print(json.dumps({n: fw.get_param(n) for n in fw._params}))
"""


def test_defaults_as_cflib_reads_them_are_the_preset_values():
    # the firmware reports a parameter's default from the .data image, i.e. the static
    # initialiser: read the tables in a fresh process before anything ran
    out = subprocess.run([sys.executable, "-c", DEFAULTS_SCRIPT], check=True,
                         capture_output=True, text=True).stdout
    import json
    values = json.loads(out)
    p = Params.preset("crazyflie")
    assert values["hgdo.preset"] == 1 and values["hgdo.outMode"] == 0
    assert values["hgdo.observer"] == lib.HGDO_OBSERVER_HGDO and values["hgdo.pos500"] == 0
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    checks = {"eps1": p.eps1, "eps2": p.eps2, "lam1x": p.lambda1[0], "lam1z": p.lambda1[2],
              "k1y": p.k1[1], "L1z": p.gain_l1[2], "mu1": p.mu1[0], "lam2y": p.lambda2[2],
              "k2r": p.k2[0], "L2p": p.gain_l2[1], "mu2": p.mu2[0], "refWn": p.ref_wn_radps,
              "mass": 0.029, "motorTau": p.motor_tau_s, "dhat1Max": p.dhat1_limit_mps2,
              "dhat2Max": p.dhat2_limit_radps2}
    for name, value in checks.items():
        assert values[f"hgdo.{name}"] == f32(value), name
    assert values["hgdo.tiltMax"] == pytest.approx(30.0, abs=1e-5)
    for name, value in values.items():
        assert math.isfinite(value), name


BOOT_SCRIPT = r"""
import json, sys
from hgdo.crazyflie import firmware as fwm
fw = fwm.FirmwareController.__new__(fwm.FirmwareController)
fw._params = fwm._table(fwm.lib.hgdo_host_param_table_hgdo(), "hgdo")
fw._logs = fwm._table(fwm.lib.hgdo_host_log_table_hgdo(), "hgdo")
stored = json.loads(sys.argv[1])
for name, value in stored.items():   # paramInit: stored values written, no callback
    entry = fw._params[name]
    ctype = "float" if (entry.type & 0x0F) == 0x06 else "uint8_t"
    fwm.ffi.cast(ctype + " *", entry.address)[0] = value
fwm.lib.controllerOutOfTreeInit()    # the first init after boot
p = fwm.lib.hgdo_adapter_params()
print(json.dumps({"eps1": p.eps1, "eps2": p.eps2, "k2p": p.k2[1], "mass": p.mass_kg,
                  "rejected": fw.get_log("hgdo.nRejPar"),
                  "read_eps2": fw.get_param("hgdo.eps2"), "read_k2p": fw.get_param("hgdo.k2p")}))
"""


def boot_with_stored(stored):
    import json
    out = subprocess.run([sys.executable, "-c", BOOT_SCRIPT, json.dumps(stored)], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out)


def test_boot_with_stored_values_over_the_defaults():
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    cf, paper = Params.preset("crazyflie"), Params.preset("paper")
    # a stored tunable over the crazyflie defaults
    got = boot_with_stored({"hgdo.eps2": 0.02})
    assert got["eps2"] == f32(0.02) and got["eps1"] == f32(cf.eps1) and got["rejected"] == 0
    # a stored paper preset supplies every tunable not stored; the stored one is kept
    got = boot_with_stored({"hgdo.preset": 0, "hgdo.eps2": 0.02})
    assert got["eps2"] == f32(0.02) and got["read_eps2"] == f32(0.02)
    assert got["k2p"] == f32(paper.k2[1]) and got["read_k2p"] == f32(paper.k2[1])
    assert got["mass"] == f32(paper.mass_kg) and got["rejected"] == 0
    # an invalid stored set falls back to the preset alone, counted
    got = boot_with_stored({"hgdo.eps2": -1.0})
    assert got["eps2"] == f32(cf.eps2) and got["read_eps2"] == f32(cf.eps2)
    assert got["rejected"] == 1


def param_bytes(fw, name):
    entry = fw._param_entry(name)[1]
    return ffi.cast("unsigned char *", entry.address)


def test_torn_parameter_write_is_never_applied(fw):
    hover_state(fw)
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    fw.step(1)
    before = lib.hgdo_adapter_params().eps1
    # a complete write (its callback ran) is pending when the next one starts
    fw.set_param("hgdo.lam1x", 2.5)
    new = np.float32(0.08).tobytes()
    raw = param_bytes(fw, "hgdo.eps1")
    # set-by-name copies byte by byte; the stabilizer task preempts it half way
    raw[0], raw[1] = new[0], new[1]
    for tick in range(2, 30):
        fw.step(tick)
        assert lib.hgdo_adapter_params().eps1 == before
        assert lib.hgdo_adapter_params().lambda1[0] == np.float32(2.5)
    raw[2], raw[3] = new[2], new[3]
    fw.step(30)
    assert lib.hgdo_adapter_params().eps1 == before  # no callback yet: not applied
    fw._param_entry("hgdo.eps1")[1].callback()
    fw.step(31)
    assert lib.hgdo_adapter_params().eps1 == np.float32(0.08)


@pytest.mark.parametrize("name, value", [("observer", lib.HGDO_OBSERVER_UDE),
                                         ("observer", lib.HGDO_OBSERVER_ESO),
                                         ("observer", lib.HGDO_OBSERVER_OFF), ("pos500", 1),
                                         ("preset", lib.HGDO_PRESET_PAPER)])
def test_structural_change_in_flight_is_applied_without_a_kick(fw, name, value):
    # cruising at 0.5 m/s along x (issue 9, defect 6: HGDO -> UDE gave dhat1x = 7 m/s^2 and
    # a pitch command at the tilt cone, the UDE's state starting at 0)
    def cruise(tick):
        fwm.fill_state(fw.state, fw.sensors, (0.0005 * tick, 0.0, 0.5), (0.5, 0.0, 0.0),
                       (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0005 * tick, 0.0, 0.5)))
        fw.setpoint.velocity.x = 0.5
        fw.step(tick)

    for tick in range(1, 301):
        cruise(tick)
    fw.set_param(f"hgdo.{name}", value)
    worst_dhat, worst_tilt = 0.0, 0.0
    for tick in range(301, 501):
        cruise(tick)
        out = fw.core_output()
        assert out["status"] == lib.HGDO_OK
        worst_dhat = max(worst_dhat, float(np.max(np.abs(out["dhat1_mps2"][:2]))))
        worst_tilt = max(worst_tilt, float(np.max(np.abs(out["eta_cmd_rad"][:2]))))
    assert fw.get_param(f"hgdo.{name}") == value and fw.get_log("hgdo.nRejPar") == 0
    if name == "observer":
        assert lib.hgdo_adapter_params().observer == value
    elif name == "pos500":
        assert lib.hgdo_adapter_params().outer_rate_hz == 500
    # the state is steady: the carried-over estimate stays ~0 horizontally (0.1 m/s^2 covers
    # the float32 differencing of the ramp); the command stays far inside the 30 deg cone
    assert worst_dhat < 0.1, worst_dhat
    assert worst_tilt < math.radians(3.0), worst_tilt
    assert_adapter_state_finite()


def test_cycle_mean_is_exact_over_each_one_second_window(fw):
    hover_state(fw)
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))
    cycles = []
    for tick in range(1, 2001):
        fw.step(tick)
        cycles.append(fw.get_log("hgdo.cyc"))
        if tick in (1000, 2000):
            window = cycles[-1000:]
            # exact integer sum over the window's 1000 calls, one float32 division
            assert fw.get_log("hgdo.cycMean") == np.float32(np.float32(sum(window)) /
                                                            np.float32(1000.0))
    assert fw.get_log("hgdo.cycMax") == max(cycles)


def test_a_setpoint_the_core_does_not_read_is_not_kept(fw):
    # steady hover, then the client switches setpoint style off the outer grid (absolute x/y:
    # still position mode, other modes) with a NaN velocity: the core reads only the mode on
    # that tick, so the tick is accepted, and the adapter keeps nothing it converted; the next
    # outer tick reads the setpoint and faults
    hover_state(fw)
    hover_stream_setpoint(fw)
    for tick in range(1, 102):
        fw.step(tick)
    kept = fw.core_setpoint()
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.5)))  # x/y/z modeAbs
    fw.setpoint.velocity.x = float("nan")
    for tick in range(102, 110):       # inner-only and skipped ticks: nothing of it is read
        fw.step(tick)
        assert fw.get_log("hgdo.status") == lib.HGDO_OK, tick
        assert fw.core_setpoint() == kept, tick
        assert_adapter_state_finite()
    fw.step(110)                       # the outer tick reads it
    assert fw.get_log("hgdo.status") == lib.HGDO_ERR_INPUT
    assert_adapter_state_finite()
