"""The project's host mirror of the firmware types against the real ones (issue 9).

Given a firmware checkout in CRAZYFLIE_BASE, the adapter is compiled for the PC twice from the
same source: on the project's declarations (firmware_patch/host/include) and on the
firmware's own headers (stabilizer_types.h, controller.h, param.h/log.h in UNIT_TEST_MODE,
platform_defaults.h) with its power_distribution_quadrotor.c, the way the firmware's Python
bindings (cffirmware_setup.py) compile firmware modules for the host. Both replay the same
recorded closed-loop flight (lemniscate with noise, a NaN burst past the hold budget, a bad
quaternion, full-state setpoints) in both output modes; control_t and the motor commands must
be identical bit for bit.
"""
import math
import os
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

from hgdo import sim
from hgdo.crazyflie import firmware as fwm
from hgdo.simulation.plant import PlantParams

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASE = os.environ.get("CRAZYFLIE_BASE", "")
FIRMWARE = pathlib.Path(BASE) if BASE else None
HAVE_FIRMWARE = FIRMWARE is not None and (
    FIRMWARE / "src/modules/interface/stabilizer_types.h").is_file() and (
    FIRMWARE / "src/modules/src/power_distribution_quadrotor.c").is_file()
pytestmark = [
    pytest.mark.skipif(not HAVE_FIRMWARE,
                       reason="CRAZYFLIE_BASE is unset or not a crazyflie-firmware checkout"),
    pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]
lib, ffi = fwm.lib, fwm.ffi

REPLAY_COLUMNS = 51
NAN_BURST = range(1500, 1560)        # 60 ticks: past the 50-tick hold, cut, then recovery
BAD_QUATERNION = range(1800, 1803)
FULL_STATE = range(2000, 2600)
CORE_SOURCES = ["csrc/hgdo_controller.c", "csrc/hgdo_observer.c", "csrc/hgdo_smc.c",
                "csrc/hgdo_mixer.c"]
ADAPTER_SOURCES = ["firmware_patch/src/hgdo_adapter.c", "firmware_patch/host/hgdo_host_clock.c",
                   "firmware_patch/host/fidelity_replay.c"]
FLAGS = ["-std=gnu11", "-O2", "-ffp-contract=off", "-fno-math-errno", "-fno-strict-aliasing",
         "-lm"]
# Kconfig of the firmware's default CF2.1 build (written here: the bindings generate one)
AUTOCONF = """#define CONFIG_PLATFORM_CF2 1
#define CONFIG_ENABLE_THRUST_BAT_COMPENSATED 1
#define CONFIG_CRAZYFLIE_21_PLUS 1
"""
FIRMWARE_INCLUDES = ["src/modules/interface", "src/modules/interface/controller",
                     "src/utils/interface", "src/utils/interface/lighthouse", "src/config",
                     "src/platform/interface", "src/hal/interface", "src/drivers/interface",
                     "vendor/CMSIS/CMSIS/Core/Include", "vendor/CMSIS/CMSIS/DSP/Include"]


class RecordingDriver(sim.FirmwareDriver):
    """FirmwareDriver that injects faults and full-state setpoints and records every tick's
    firmware inputs as replay rows, and the control_t the host build produced."""

    def __init__(self, out_mode):
        super().__init__("crazyflie", {"hgdo.outMode": out_mode})
        self.rows, self.controls = [], []

    def step(self, position, velocity, eta, gyro, acceleration, sp, tick):
        fw = self.fw
        fwm.fill_state(fw.state, fw.sensors, position, velocity, eta, gyro, acceleration)
        fwm.fill_setpoint(fw.setpoint, sp)
        if tick in NAN_BURST:
            fw.state.position.x = float("nan")
        if tick in BAD_QUATERNION:
            fw.state.attitudeQuaternion.w = 0.0
        if tick in FULL_STATE and sp.mode == "position":
            m = fw.setpoint.mode
            m.yaw = lib.modeDisable
            m.quat = lib.modeAbs
            q = fw.setpoint.attitudeQuaternion
            q.x = q.y = 0.0
            q.z, q.w = math.sin(sp.yaw_rad / 2 + 0.1), math.cos(sp.yaw_rad / 2 + 0.1)
        self.rows.append(replay_row(fw, tick))
        fw.step(tick)
        self.controls.append(bytes(ffi.buffer(fw.control)))
        self.output = fw.core_output()
        return fw.motor_commands()


def replay_row(fw, tick):
    st, se, sp = fw.state, fw.sensors, fw.setpoint
    m = sp.mode
    q, sq = st.attitudeQuaternion, sp.attitudeQuaternion
    return [st.position.x, st.position.y, st.position.z, st.velocity.x, st.velocity.y,
            st.velocity.z, q.x, q.y, q.z, q.w, st.acc.x, st.acc.y, st.acc.z,
            se.gyro.x, se.gyro.y, se.gyro.z, se.acc.x, se.acc.y, se.acc.z,
            m.x, m.y, m.z, m.roll, m.pitch, m.yaw, m.quat, float(sp.velocity_body),
            sp.position.x, sp.position.y, sp.position.z, sp.velocity.x, sp.velocity.y,
            sp.velocity.z, sp.acceleration.x, sp.acceleration.y, sp.acceleration.z,
            sp.attitude.roll, sp.attitude.pitch, sp.attitude.yaw, sp.attitudeRate.roll,
            sp.attitudeRate.pitch, sp.attitudeRate.yaw, sq.x, sq.y, sq.z, sq.w, sp.thrust,
            float(tick), st.attitude.roll, st.attitude.pitch, st.attitude.yaw]


def build(tmp, name, out_mode, firmware):
    exe = tmp / name
    args = ["gcc", *[str(ROOT / s) for s in CORE_SOURCES + ADAPTER_SOURCES],
            f"-DHGDO_OUT_MODE_DEFAULT={out_mode}", "-I", str(ROOT / "csrc"),
            "-I", str(ROOT / "firmware_patch/src")]
    if firmware:
        gen = tmp / "generated"
        gen.mkdir(exist_ok=True)
        (gen / "autoconf.h").write_text(AUTOCONF)
        clock = tmp / "clock"  # only the project's host clock, none of its firmware mirrors
        clock.mkdir(exist_ok=True)
        shutil.copy(ROOT / "firmware_patch/host/include/hgdo_host_clock.h", clock)
        args += [str(FIRMWARE / "src/modules/src/power_distribution_quadrotor.c"),
                 "-DUNIT_TEST_MODE", "-DHGDO_REPLAY_FIRMWARE", "-I", str(gen), "-I", str(clock)]
        args += [arg for inc in FIRMWARE_INCLUDES for arg in ("-I", str(FIRMWARE / inc))]
    else:
        args += ["-I", str(ROOT / "firmware_patch/host/include")]
    subprocess.run(args + FLAGS + ["-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


def replay(exe, rows):
    out = subprocess.run([str(exe)], input=rows.tobytes(), capture_output=True, check=True)
    records = np.frombuffer(out.stdout, dtype=np.int32).reshape(-1, 9)
    assert len(records) == len(rows)
    return records


@pytest.mark.parametrize("out_mode", [lib.HGDO_OUT_FORCE, lib.HGDO_OUT_FORCE_TORQUE])
def test_adapter_on_the_firmware_headers_is_bit_identical(tmp_path, out_mode):
    pp = PlantParams.crazyflie()
    driver = RecordingDriver(out_mode)
    sim.fly(None, pp, 3.0, sim.lemniscate, force_fn=sim.sinusoidal_force(pp.mass),
            state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=5, driver=driver)
    rows = np.asarray(driver.rows, dtype=np.float32)
    assert rows.shape[1] == REPLAY_COLUMNS
    host = replay(build(tmp_path, "replay_host", out_mode, firmware=False), rows)
    firmware = replay(build(tmp_path, "replay_firmware", out_mode, firmware=True), rows)
    mode = lib.controlModeForce if out_mode == lib.HGDO_OUT_FORCE else lib.controlModeForceTorque
    assert np.all(host[:, 0] == mode)
    # control_t and the motor commands: bit for bit, every tick
    mismatched = np.flatnonzero(np.any(host != firmware, axis=1))
    assert mismatched.size == 0, f"{mismatched.size} ticks differ, first {mismatched[:5]}"
    # and the replay equals what the Python harness's build produced in closed loop
    python = np.frombuffer(b"".join(c[:20] for c in driver.controls), dtype=np.int32)
    python = python.reshape(-1, 5)
    np.testing.assert_array_equal(host[:, [1, 2, 3, 4, 0]], python)
    # the flight exercised what it should: flying, cut in the burst, motors back after it
    row = lambda tick: host[tick - 1]  # noqa: E731 - ticks start at 1
    assert row(NAN_BURST.start - 1)[5:].min() > 10000
    assert np.all(row(NAN_BURST.stop - 1)[5:] == 0)
    assert row(NAN_BURST.stop + 2)[5:].min() > 0
    print(f"out_mode {out_mode}: {len(rows)} ticks, 0 of {host.size} words differ")
