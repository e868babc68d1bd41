"""``hgdo-sitl``: a simulated Crazyflie that unmodified cflib can connect to.

A UDP server on ``udp://HOST:PORT`` (one CRTP packet per datagram, as cflib's UDP driver
sends them: header byte + up to 30 data bytes, no checksum) that answers as the Crazyflie
firmware 2026.08 does on the ports cflib uses, and behind it runs *our controller through the
firmware adapter* (``controllerOutOfTree`` in ``hgdo._hgdo_fw_cffi``) at 1 kHz against the
reference plant (``hgdo.plant.Plant``, RK4) in real time.

What is simulated, each read from the firmware's sources and written here anew (the firmware is
GPL-3.0; nothing of it is copied):

* link service (port 15): echo, source ("Bitcraze Crazyflie"), sink; the 0xFF null packet is
  answered (cflib's UDP scan);
* platform service (port 13): protocol version 12, firmware version, device type name, the
  deprecated arming request;
* parameters (port 2, TOC v2): TOC info and items, read, write (the firmware's echo), set by
  name, extended types, persistent store/get state/clear, default values. The ``hgdo`` group is
  the adapter's real table, read and written at the addresses the host build exposes, with the
  adapter's own write callback; a few stock groups (``stabilizer``, ``commander``,
  ``hlCommander``, ``kalman``, ``supervisor``, ``pm``, ``powerDist``, ``crtpsrv``) carry the
  firmware's names, types and flags;
* logging (port 5, TOC v2): create/append block v2, start (v1 and v2 period), stop, delete,
  reset, at most 16 blocks, 128 variables, 26 bytes per block; data packets with the 24-bit
  millisecond timestamp; the ``hgdo`` log group plus ``stateEstimate``, ``ctrltarget``,
  ``stabilizer``, ``acc``, ``gyro``, ``motor``, ``pm``, ``sys``, ``supervisor``, ``kalman``
  (variances only), ``crtp``;
* memory (port 4): one trajectory memory (type 0x12, 4096 bytes), read and write;
* high-level commander (port 8): see ``hgdo.crtp_planner``;
* generic commander (port 7) setpoints: stop, velocity world, z distance, hover, full state
  (position, velocity, acceleration, compressed quaternion, rates), position, manual, their legacy forms, and the notify-setpoint-stop meta command; the legacy RPYT
  setpoint (port 3, what cflib's ``close_link`` sends); setpoint priorities (streamed setpoints
  stop the high-level commander until notify-setpoint-stop);
* supervisor (port 9): the firmware's state machine (pre-flight checks, arming, ready to fly,
  flying, landed, reset, level-out warning, free fall, locked, crashed) with the commander
  watchdog (level out after 0.5 s without setpoints, motors off after 2 s), the
  emergency-stop watchdog (1 s), the tumble check, auto-arming unless ``--require-arming``,
  arming requests, crash recovery, emergency stop and the state bitfield.

The stabilizer loop is the firmware's order: state estimate, high-level commander at 100 Hz,
commander, supervisor at 25 Hz, supervisor override, controller, motors (only in the states
that allow them). The state estimate is the plant's state, sampled at ``--state-rate`` Hz with
``--noise`` (the gyro fresh every tick), as ``hgdo.sim.fly`` gives it. The plant stands on a
ground plane at z = 0 (inelastic contact, no sliding).

Malformed packets (empty, longer than 31 bytes, too short for their command, unknown ports)
are dropped or answered as the firmware would; where the firmware would read stale bytes of its
packet buffer or assert, the SITL drops the packet instead and counts it. Nothing a client
sends can stop the server.

Deliberate differences from the firmware, besides those drops: high-level commands with
non-finite or float32-denormal arguments, a non-positive duration or a plan longer than 1e6 s
answer EINVAL (the firmware would plan with them); an exception in our high-level handler
answers EIO and is printed; compressed trajectories and spirals answer ENOEXEC; the CPPM and
altitude-hold setpoints are not decoded and act as the stop setpoint (every unknown type
does, as in the firmware); log variables given by memory address read 0; a memory-info
request for an unknown memory gets a short answer (the firmware asserts); the TOC CRCs are
our own; there is one memory (the trajectory memory), no console output, a constant 4.0 V
battery, ``crtp.rxRate``/``txRate`` read 0, and the Kalman variances only decay after
``kalman.resetEstimation``. Any controller other than the out-of-tree one (``stabilizer.
controller`` 1..5) is not simulated: the motors stay off while it is selected. The link is
always "connected" once a client has sent a packet (the newest client address gets the
answers); localhost UDP neither loses nor delays packets unless ``--fault-link-drop-after``
(or ``--fault-downlink-drop-after``) says so.

Run ``python -m hgdo.sitl --help``. In tests, ``Sitl(...).start()`` runs it in a thread.
"""
from __future__ import annotations

import argparse
import errno
import json
import math
import pathlib
import select
import signal
import socket
import struct
import sys
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from . import crtp_planner
from .crtp_toc import (LOG_FLOAT, LOG_INT8, LOG_INT32, LOG_TYPES, LOG_UINT8,
                       LOG_UINT16, PARAM_CORE, PARAM_EXTENDED, PARAM_FLOAT,
                       PARAM_PERSISTENT, PARAM_RONLY, PARAM_TYPES, PARAM_UINT8, PARAM_UINT16,
                       PARAM_UINT32, Toc, log_convert, type_size)
from .plant import Plant, PlantParams

# ---- CRTP ------------------------------------------------------------------------------------
PORT_CONSOLE, PORT_PARAM, PORT_SETPOINT, PORT_MEM, PORT_LOG = 0, 2, 3, 4, 5
PORT_LOCALIZATION, PORT_SETPOINT_GENERIC, PORT_SETPOINT_HL, PORT_SUPERVISOR = 6, 7, 8, 9
PORT_PLATFORM, PORT_LINK = 13, 15
CRTP_MAX_DATA = 30
CRTP_PROTOCOL_VERSION = 12
FIRMWARE_VERSION = "2026.08"
DEVICE_TYPE_NAME = "CF21 SITL"
PARAM_NOT_FOUND = 2

# ---- stabilizer, commander, supervisor constants (firmware 2026.08) -----------------------
CONTROLLER_OOT = 6
CONTROLLER_COUNT = 7
CONTROLLER_NAMES = {0: "auto", 1: "PID", 2: "Mellinger", 3: "INDI", 4: "Brescianini", 5: "Lee",
                    6: "out-of-tree (hgdo)"}
PRIORITY_DISABLE, PRIORITY_HIGHLEVEL, PRIORITY_CRTP = 0, 1, 2
WDT_STABILIZE_MS, WDT_SHUTDOWN_MS = 500, 2000
EMERGENCY_STOP_WATCHDOG_MS = 1000
IS_FLYING_HYSTERESIS_MS = 2000
TUMBLE_TILT_ACCZ, TUMBLE_TILT_MS = 0.5, 1000
TUMBLE_UPSIDE_DOWN_ACCZ, TUMBLE_UPSIDE_DOWN_MS = -0.2, 100
RPYT_MIN_THRUST, RPYT_MAX_THRUST = 1000, 60000

(S_NOT_INITIALIZED, S_PREFLIGHT_NOT_PASSED, S_PREFLIGHT_PASSED, S_ARMING, S_READY, S_FLYING,
 S_LANDED, S_RESET, S_WARNING_LEVEL_OUT, S_FREE_FALL, S_LOCKED, S_CRASHED) = range(12)
STATE_NAMES = ["Not initialized", "Pre-flight checks not passed", "Pre-flight checks passed",
               "Arming", "Ready to fly", "Flying", "Landed", "Reset", "Warning, level out",
               "Exception, free fall", "Locked", "Crashed"]

GRAVITY = 9.81
OVERRUN_REPORT_MS = 20       # a loop this far behind real time is reported as it happens


def crtp_header(port: int, channel: int) -> int:
    return ((port & 0x0F) << 4) | (channel & 0x03)


class Supervisor:
    """supervisor.c + supervisor_state_machine.c, on the SITL's millisecond tick."""

    def __init__(self, auto_arm: bool, emit: Callable[[str], None]):
        self.auto_arm = auto_arm
        self.emit = emit
        self.state = S_NOT_INITIALIZED
        self.armed = False
        self.crashed = False
        self.can_fly_flag = False
        self.is_flying = False
        self.is_tumbled = False
        self.latest_thrust_tick = 0
        self.initial_tumble_tick = 0
        self.latest_arming_tick = 0
        self.latest_landing_tick = 0
        self.emergency_requested = False
        self.watchdog_tick = 0
        self.param_emergency_stop = 0        # stabilizer.stop
        self.preflight_timeout_ms = 30000    # supervisor.prefltTimeout
        self.landed_timeout_ms = 3000        # supervisor.landedTimeout
        self.tumble_check = 1                # supervisor.tmblChckEn
        self.reason = ""

    # ---- queries -------------------------------------------------------------------------
    def can_arm(self) -> bool:
        return self.state == S_PREFLIGHT_PASSED

    def can_fly(self) -> bool:
        self.can_fly_flag = self.state in (S_READY, S_FLYING, S_WARNING_LEVEL_OUT, S_LANDED)
        return self.can_fly_flag

    def motors_allowed(self) -> bool:
        return self.state in (S_ARMING, S_READY, S_FLYING, S_WARNING_LEVEL_OUT, S_LANDED)

    def bitfield(self, hl_state: int, hl_finished: bool) -> int:
        bits = 0
        if self.can_arm():
            bits |= 0x0001
        if self.armed:
            bits |= 0x0002
        if self.auto_arm:
            bits |= 0x0004
        if self.can_fly():
            bits |= 0x0008
        if self.is_flying:
            bits |= 0x0010
        if self.is_tumbled:
            bits |= 0x0020
        if self.state == S_LOCKED:
            bits |= 0x0040
        if self.crashed:
            bits |= 0x0080
        if hl_state & crtp_planner.STATE_FLYING:
            bits |= 0x0100
        if hl_finished:
            bits |= 0x0200
        if hl_state == crtp_planner.STATE_DISABLED:
            bits |= 0x0400
        return bits

    # ---- requests ------------------------------------------------------------------------
    def request_arming(self, do_arm: bool) -> bool:
        if do_arm == self.armed:
            return True
        if do_arm and not self.can_arm():
            return False
        self.armed = do_arm
        return True

    def request_crash_recovery(self, do_recover: bool) -> bool:
        if not do_recover:
            self.crashed = True
            return True
        if self.is_tumbled:
            return False
        self.crashed = False
        return True

    # ---- the 25 Hz update ----------------------------------------------------------------
    def update(self, tick: int, acc_g, motors, setpoint_timestamp: int) -> None:
        if any(m > 0.0 for m in motors):          # idle thrust 0 (no arming required)
            self.latest_thrust_tick = tick
        flying = self.latest_thrust_tick != 0 and \
            (tick - self.latest_thrust_tick) < IS_FLYING_HYSTERESIS_MS
        tumbled = self._tumbled(tick, acc_g) and bool(self.tumble_check)
        age = tick - setpoint_timestamp
        wdt_warning = age > WDT_STABILIZE_MS
        wdt_timeout = age > WDT_SHUTDOWN_MS
        emergency = (self.emergency_requested or bool(self.param_emergency_stop)
                     or (self.watchdog_tick > 0
                         and tick >= self.watchdog_tick + EMERGENCY_STOP_WATCHDOG_MS))
        preflight_timeout = (self.latest_arming_tick != 0
                             and tick - self.latest_arming_tick > self.preflight_timeout_ms)
        landing_timeout = (self.latest_landing_tick != 0
                           and tick - self.latest_landing_tick > self.landed_timeout_ms)
        s = self.state
        new = s
        why = ""
        if s == S_NOT_INITIALIZED:
            new = S_PREFLIGHT_NOT_PASSED
        elif s == S_PREFLIGHT_NOT_PASSED:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif not tumbled:
                new = S_PREFLIGHT_PASSED
        elif s == S_PREFLIGHT_PASSED:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif tumbled:
                new, why = S_PREFLIGHT_NOT_PASSED, "tumbled"
            elif self.armed:
                new = S_ARMING
        elif s == S_ARMING:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif tumbled or not self.armed:
                new, why = S_PREFLIGHT_NOT_PASSED, "tumbled" if tumbled else "disarmed"
            else:
                new = S_READY                      # no DSHOT: RPM check always passes
        elif s == S_READY:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif tumbled or preflight_timeout or not self.armed:
                new, why = S_PREFLIGHT_NOT_PASSED, ("tumbled" if tumbled else
                                                    "pre-flight timeout" if preflight_timeout
                                                    else "disarmed")
            elif flying:
                new = S_FLYING
        elif s == S_FLYING:
            if wdt_timeout or emergency:
                new, why = S_FREE_FALL, ("commander watchdog: no setpoint for 2 s"
                                         if wdt_timeout else "emergency stop")
            elif tumbled:
                new, why = S_CRASHED, "tumbled"
            elif not self.armed:
                new, why = S_RESET, "disarmed"
            elif wdt_warning:
                new, why = S_WARNING_LEVEL_OUT, "commander watchdog: no setpoint for 0.5 s"
            elif not flying:
                new = S_LANDED
        elif s == S_LANDED:
            if landing_timeout or not self.armed:
                new, why = S_RESET, "landed timeout" if landing_timeout else "disarmed"
            elif flying:
                new = S_FLYING
        elif s == S_RESET:
            new = S_PREFLIGHT_NOT_PASSED
        elif s == S_WARNING_LEVEL_OUT:
            if wdt_timeout or tumbled or emergency:
                new, why = S_FREE_FALL, ("commander watchdog: no setpoint for 2 s"
                                         if wdt_timeout else "tumbled" if tumbled
                                         else "emergency stop")
            elif not wdt_warning:
                new = S_FLYING
        elif s == S_FREE_FALL:
            new = S_LOCKED
        elif s == S_CRASHED:
            if emergency:
                new, why = S_LOCKED, "emergency stop"
            elif not self.crashed and not tumbled:
                new = S_PREFLIGHT_NOT_PASSED
        if new != s:
            self.state = new
            self.reason = why
            self.emit(f"supervisor: {STATE_NAMES[s]} -> {STATE_NAMES[new]}"
                      + (f" ({why})" if why else ""))
            self._post_transition(s, new, tick)
        self.is_flying = self.state in (S_FLYING, S_WARNING_LEVEL_OUT)
        self.is_tumbled = tumbled
        self.can_fly()

    def _post_transition(self, old: int, new: int, tick: int) -> None:
        if new == S_READY:
            self.latest_arming_tick = tick
        if new == S_LANDED:
            self.latest_landing_tick = tick
        if new == S_CRASHED:
            self.request_crash_recovery(False)
        if new not in (S_ARMING, S_READY, S_FLYING, S_WARNING_LEVEL_OUT, S_LANDED):
            self.armed = False
        if self.auto_arm and new == S_PREFLIGHT_PASSED:
            self.request_arming(True)

    def _tumbled(self, tick: int, acc) -> bool:
        ax, ay, az = acc
        if abs(ax) < 0.1 and abs(ay) < 0.1 and abs(az) < 0.1:      # free fall is fine
            self.initial_tumble_tick = 0
        if az < TUMBLE_TILT_ACCZ:
            if self.initial_tumble_tick == 0:
                self.initial_tumble_tick = tick
            elapsed = tick - self.initial_tumble_tick
            if az < TUMBLE_UPSIDE_DOWN_ACCZ and elapsed > TUMBLE_UPSIDE_DOWN_MS:
                return True
            return elapsed > TUMBLE_TILT_MS
        self.initial_tumble_tick = 0
        return False

    def override(self, setpoint, lib, ffi, null_bytes: bytes) -> None:
        """supervisorOverrideSetpoint."""
        if self.state in (S_ARMING, S_READY, S_LANDED, S_FLYING):
            return
        if self.state == S_WARNING_LEVEL_OUT:
            m = setpoint.mode
            m.x = m.y = lib.modeDisable
            m.roll = m.pitch = lib.modeAbs
            m.yaw = lib.modeVelocity
            setpoint.attitude.roll = 0.0
            setpoint.attitude.pitch = 0.0
            setpoint.attitudeRate.yaw = 0.0
            return
        ffi.memmove(setpoint, null_bytes, len(null_bytes))


class LogBlock:
    def __init__(self, block_id: int):
        self.id = block_id
        self.ops: List[Tuple[Callable, int, int]] = []   # (getter, storage type, fetch type)
        self.period_ms = 0
        self.next_tick: Optional[int] = None              # None: stopped
        self.run_once = False

    def length(self) -> int:
        return sum(type_size(LOG_TYPES[fetch][1]) for _, _, fetch in self.ops)


class Vehicle:
    """Everything behind the radio: the firmware services, the stabilizer loop, the plant."""

    def __init__(self, plant_params: Optional[PlantParams] = None, noise=None,
                 state_rate_hz: float = 100.0, seed: int = 0, auto_arm: bool = True,
                 force_fn=None, storage_path: Optional[pathlib.Path] = None,
                 start_position=(0.0, 0.0, 0.0), emit: Callable[[str], None] = print,
                 verbose: bool = False, hgdo_tables: bool = True):
        from . import firmware            # loads the adapter extension
        self.firmware = firmware
        self.ffi, self.lib = firmware.ffi, firmware.lib
        self.emit_raw = emit
        self.verbose = verbose
        self.hgdo_tables = hgdo_tables
        self.tick = 1                     # stabilizerStep starts at 1
        self.plant_params = plant_params or PlantParams.crazyflie()
        self.plant = Plant(self.plant_params, dt=1e-3)
        self.plant.reset(p=start_position, rotor_forces=(0.0, 0.0, 0.0, 0.0))
        self.on_ground = start_position[2] <= 0.0
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.hold_ticks = max(1, int(round(1000.0 / state_rate_hz)))
        self.force_fn = force_fn
        self.motors = np.zeros(4)
        self.motors_on = False
        self.supervisor = Supervisor(auto_arm, self.emit)
        self.hl = crtp_planner.HighLevelCommander()
        self.storage_path = storage_path
        self.storage: Dict[str, str] = {}
        if storage_path is not None and storage_path.exists():
            try:
                self.storage = {str(k): str(v) for k, v in
                                json.loads(storage_path.read_text()).items()}
            except (OSError, ValueError) as exc:
                self.emit(f"storage: cannot read {storage_path} ({exc}); starting empty")
        # the host tables of the adapter (declaration order); stored values are written
        # before the controller's first init, as the firmware loads them at boot
        self._hgdo_params = self._host_table(self.lib.hgdo_host_param_table_hgdo(), "param")
        self._hgdo_logs = self._host_table(self.lib.hgdo_host_log_table_hgdo(), "log")
        self.param_toc = Toc("param")
        self.log_toc = Toc("log")
        self._build_param_toc()
        self._load_storage()
        self.fw = firmware.FirmwareController(preset=None)      # boot: controllerInit
        self.controller_type = CONTROLLER_OOT
        self._build_log_toc()
        self.setpoint_size = self.ffi.sizeof("setpoint_t")
        self.null_bytes = bytes(self.setpoint_size)
        self.commander_sp = self.ffi.new("setpoint_t *")        # the commander's queue slot
        self.commander_priority = PRIORITY_DISABLE
        self.hl_sp = self.ffi.new("setpoint_t *")
        self.rpyt_thrust_locked = True
        self.last_state = (np.zeros(3), np.zeros(3), 0.0)
        self.position = self.velocity = self.eta = None
        self.kalman_var = 1e-6
        self.kalman_reset_tick = None
        self.rejected_seen = 0
        self.unsupported_controller_warned = False
        self.max_altitude = 0.0
        self.flight_ticks = 0

    def emit(self, message: str) -> None:
        self.emit_raw(f"[t={self.tick / 1000.0:9.3f}] {message}")

    # ---- tables ----------------------------------------------------------------------------
    def _host_table(self, first, kind: str) -> list:
        ffi = self.ffi
        group = ffi.string(first[0].group).decode()
        entries = []
        i = 1
        while first[i].type != self.firmware.TABLE_END:
            entries.append((group, ffi.string(first[i].name).decode(), first[i]))
            i += 1
        return entries

    def _hgdo_param_accessors(self, entry):
        ffi = self.ffi
        ctype = PARAM_TYPES[entry.type & 0x0F][0]
        pointer = ffi.cast(f"{ctype} *", entry.address)
        callback = entry.callback

        def get(pointer=pointer):
            return pointer[0]

        def set_(value, pointer=pointer, callback=callback, ctype=ctype):
            # paramWriteProcess: copy the bytes, then notify (the adapter's callback)
            pointer[0] = float(value) if ctype == "float" else int(value)
            if callback != ffi.NULL:
                callback()

        def raw_set(value, pointer=pointer, ctype=ctype):
            pointer[0] = float(value) if ctype == "float" else int(value)

        return get, set_, raw_set

    def _build_param_toc(self) -> None:
        toc = self.param_toc
        sup, hl = self.supervisor, self.hl
        core = PARAM_CORE
        toc.add_cell("stabilizer", "estimator", PARAM_UINT8 | core, 2)
        self._controller_cell = toc.add_cell("stabilizer", "controller", PARAM_UINT8 | core,
                                             CONTROLLER_OOT)
        toc.add_cell("stabilizer", "stop", PARAM_UINT8 | core, 0,
                     on_write=lambda v: setattr(sup, "param_emergency_stop", int(v)))
        toc.add_cell("commander", "enHighLevel", PARAM_UINT8 | core, 0)
        toc.add_cell("hlCommander", "vtoff", PARAM_FLOAT | core, 0.5,
                     on_write=lambda v: setattr(hl, "takeoff_velocity", float(v)))
        toc.add_cell("hlCommander", "vland", PARAM_FLOAT | core, 0.5,
                     on_write=lambda v: setattr(hl, "land_velocity", float(v)))
        toc.add_cell("hlCommander", "groupmask", PARAM_UINT8 | core, 0,
                     on_write=lambda v: setattr(hl, "group_mask", int(v)))
        toc.add_cell("kalman", "resetEstimation", PARAM_UINT8 | core, 0,
                     on_write=self._on_kalman_reset)
        toc.add_cell("supervisor", "infdmp", PARAM_UINT8, 0)
        toc.add_cell("supervisor", "prefltTimeout", PARAM_UINT16 | PARAM_PERSISTENT, 30000,
                     on_write=lambda v: setattr(sup, "preflight_timeout_ms", int(v)))
        toc.add_cell("supervisor", "landedTimeout", PARAM_UINT16 | PARAM_PERSISTENT, 3000,
                     on_write=lambda v: setattr(sup, "landed_timeout_ms", int(v)))
        toc.add_cell("supervisor", "tmblChckEn", PARAM_UINT8 | PARAM_PERSISTENT, 1,
                     on_write=lambda v: setattr(sup, "tumble_check", int(v)))
        toc.add_cell("pm", "lowVoltage", PARAM_FLOAT | PARAM_PERSISTENT | core, 3.2)
        toc.add_cell("pm", "criticalLowVoltage", PARAM_FLOAT | PARAM_PERSISTENT | core, 3.0)
        toc.add_cell("powerDist", "idleThrust", PARAM_UINT32 | PARAM_PERSISTENT | core, 0)
        toc.add_cell("crtpsrv", "echoDelay", PARAM_UINT16, 0)
        self._hgdo_raw_set = {}
        for group, name, entry in (self._hgdo_params if self.hgdo_tables else []):
            get, set_, raw_set = self._hgdo_param_accessors(entry)
            # the adapter's static initialiser ("unset": NaN, 0xFF) is what the firmware
            # reports as the default value (paramGetDefault reads the .data image)
            default = {PARAM_FLOAT: float("nan"), PARAM_UINT8: 0xFF}.get(entry.type & 0x0F, 0)
            toc.add(group, name, int(entry.type), get, set_, default=default)
            self._hgdo_raw_set[f"{group}.{name}"] = raw_set

    def _on_kalman_reset(self, value) -> None:
        if int(value):
            self.kalman_reset_tick = self.tick
            self.emit("kalman: estimator reset")

    def _load_storage(self) -> None:
        for key, hexvalue in self.storage.items():
            name = key[4:] if key.startswith("prm/") else key
            var = self.param_toc.by_name(name)
            if var is None or not (var.type & PARAM_PERSISTENT):
                continue
            try:
                value = self.param_toc.unpack_value(var, bytes.fromhex(hexvalue))
            except (ValueError, struct.error):
                continue
            if name in self._hgdo_raw_set:
                self._hgdo_raw_set[name](value)          # paramSet, no callback
            elif var.set is not None:
                var.set(value)
        if self.storage:
            self.emit(f"storage: loaded {len(self.storage)} stored parameter(s)")

    def _build_log_toc(self) -> None:
        toc = self.log_toc
        fw = self.fw
        st, sn, sp, ctl = fw.state, fw.sensors, fw.setpoint, fw.control
        F = LOG_FLOAT

        def add(group, name, code, getter):
            toc.add(group, name, code, getter)

        for axis in ("x", "y", "z"):
            add("stateEstimate", axis, F, lambda a=axis: getattr(st.position, a))
        for axis in ("x", "y", "z"):
            add("stateEstimate", "v" + axis, F, lambda a=axis: getattr(st.velocity, a))
        for axis in ("x", "y", "z"):
            add("stateEstimate", "a" + axis, F, lambda a=axis: getattr(st.acc, a))
        for angle in ("roll", "pitch", "yaw"):
            add("stateEstimate", angle, F, lambda a=angle: getattr(st.attitude, a))
        for comp in ("x", "y", "z", "w"):
            add("stateEstimate", "q" + comp, F,
                lambda c=comp: getattr(st.attitudeQuaternion, c))
        for axis in ("x", "y", "z"):
            add("ctrltarget", axis, F, lambda a=axis: getattr(sp.position, a))
        for axis in ("x", "y", "z"):
            add("ctrltarget", "v" + axis, F, lambda a=axis: getattr(sp.velocity, a))
        for axis in ("x", "y", "z"):
            add("ctrltarget", "a" + axis, F, lambda a=axis: getattr(sp.acceleration, a))
        add("ctrltarget", "roll", F, lambda: sp.attitude.roll)
        add("ctrltarget", "pitch", F, lambda: sp.attitude.pitch)
        add("ctrltarget", "yaw", F, lambda: sp.attitudeRate.yaw)    # as the firmware logs it
        add("ctrltarget", "thrust", F, lambda: sp.thrust)
        for mode in ("x", "y", "z", "roll", "pitch", "yaw", "quat"):
            add("ctrltarget", "mode_" + mode, LOG_UINT8, lambda m=mode: getattr(sp.mode, m))
        for angle in ("roll", "pitch", "yaw"):
            add("stabilizer", angle, F, lambda a=angle: getattr(st.attitude, a))
        add("stabilizer", "thrust", F, lambda: ctl.thrust)
        for axis in ("x", "y", "z"):
            add("acc", axis, F, lambda a=axis: getattr(sn.acc, a))
        for axis in ("x", "y", "z"):
            add("gyro", axis, F, lambda a=axis: getattr(sn.gyro, a))
        for i in range(4):
            add("motor", f"m{i + 1}req", LOG_INT32,
                lambda i=i: int(round(self.motors[i] * 65535)))
        for i in range(4):
            add("motor", f"m{i + 1}", LOG_UINT16, lambda i=i: int(round(self.motors[i] * 65535)))
        add("pm", "vbat", F, lambda: 4.0)
        add("pm", "state", LOG_INT8, lambda: 0)
        add("pm", "batteryLevel", LOG_UINT8, lambda: 100)
        add("sys", "canfly", LOG_UINT8, lambda: int(self.supervisor.can_fly_flag))
        add("sys", "isFlying", LOG_UINT8, lambda: int(self.supervisor.is_flying))
        add("sys", "isTumbled", LOG_UINT8, lambda: int(self.supervisor.is_tumbled))
        add("supervisor", "info", LOG_UINT16, self.supervisor_bitfield)
        for axis in ("PX", "PY", "PZ"):
            add("kalman", "var" + axis, F, lambda: self.kalman_var)
        add("crtp", "rxRate", LOG_UINT16, lambda: 0)
        add("crtp", "txRate", LOG_UINT16, lambda: 0)
        for group, name, entry in (self._hgdo_logs if self.hgdo_tables else []):
            ctype = LOG_TYPES[entry.type][0]
            pointer = self.ffi.cast(f"{ctype} *", entry.address)
            add(group, name, int(entry.type), lambda p=pointer: p[0])

    def supervisor_bitfield(self) -> int:
        return self.supervisor.bitfield(self.hl.planner.state,
                                        self.hl.trajectory_finished(self.tick / 1000.0))

    # ---- the commander ---------------------------------------------------------------------
    def set_setpoint(self, setpoint, priority: int) -> None:
        """commanderSetSetpoint."""
        if priority >= self.commander_priority:
            setpoint.timestamp = self.tick
            self.ffi.memmove(self.commander_sp, setpoint, self.setpoint_size)
            self.commander_priority = priority
            if priority > PRIORITY_HIGHLEVEL:
                self.hl.stop()

    def relax_priority(self) -> None:
        pos, vel, yaw_deg = self.last_state
        self.hl.tell_state(pos, vel, math.radians(yaw_deg))
        self.commander_priority = PRIORITY_HIGHLEVEL

    # ---- one stabilizer step ---------------------------------------------------------------
    def step(self) -> None:
        k = self.tick
        fw, ffi, lib = self.fw, self.ffi, self.lib
        plant = self.plant
        # sensors and the state estimate
        if (k - 1) % self.hold_ticks == 0 or self.position is None:
            self.position, self.velocity, self.eta = plant.p, plant.v, plant.eta
            if self.noise is not None:
                nz = self.noise
                self.position = self.position + self.rng.normal(0.0, nz.position_m, 3)
                self.velocity = self.velocity + self.rng.normal(0.0, nz.velocity_mps, 3)
                self.eta = self.eta + self.rng.normal(0.0, nz.angle_rad, 3)
        gyro = plant.omega
        if self.noise is not None:
            gyro = gyro + self.rng.normal(0.0, self.noise.gyro_radps, 3)
        acc = np.zeros(3) if self.on_ground else plant.acceleration
        self.firmware.fill_state(fw.state, fw.sensors, self.position, self.velocity, self.eta,
                                 gyro, acc)
        self.last_state = (self.position, self.velocity, fw.state.attitude.yaw)
        self._update_controller_type()
        if self.kalman_reset_tick is not None:
            elapsed = (k - self.kalman_reset_tick) / 1000.0
            self.kalman_var = 1e-6 + math.exp(-elapsed / 0.1)
        # commanders and supervisor
        sup = self.supervisor
        can_fly = sup.can_fly()
        self.hl.block(not can_fly)
        if can_fly and k % 10 == 0:                      # RATE_HL_COMMANDER
            ffi.memmove(self.hl_sp, self.null_bytes, self.setpoint_size)
            if self.hl.get_setpoint(self.hl_sp, self.position, self.velocity,
                                    fw.state.attitude.yaw, k / 1000.0,
                                    (lib.modeDisable, lib.modeAbs)):
                self.set_setpoint(self.hl_sp, PRIORITY_HIGHLEVEL)
            if self.hl.last_event:
                self.emit(f"hl: {self.hl.last_event}")
                self.hl.last_event = ""
        ffi.memmove(fw.setpoint, self.commander_sp, self.setpoint_size)
        if not can_fly:
            ffi.memmove(fw.setpoint, self.null_bytes, self.setpoint_size)
        if k % 40 == 0:                                  # RATE_SUPERVISOR
            sensors_acc = (fw.sensors.acc.x, fw.sensors.acc.y, fw.sensors.acc.z)
            sup.update(k, sensors_acc, self.motors, fw.setpoint.timestamp)
        sup.override(fw.setpoint, lib, ffi, self.null_bytes)
        # the controller and the motors
        if self.controller_type == CONTROLLER_OOT:
            fw.step(k)
            motors = fw.motor_commands()
        else:
            motors = np.zeros(4)
        if not sup.motors_allowed():
            motors = np.zeros(4)
        self._motor_events(motors)
        self.motors = motors
        # the plant, on the ground plane
        force = self.force_fn(k / 1000.0) if self.force_fn is not None else None
        plant.step(motors, force_ext_world=force)
        p = plant.p
        if p[2] <= 0.0 and (p[2] < 0.0 or plant.v[2] <= 0.0):
            self.on_ground = True
            eta = plant.eta
            plant.reset(p=(p[0], p[1], 0.0), v=(0.0, 0.0, 0.0), eta=(0.0, 0.0, eta[2]),
                        omega=(0.0, 0.0, 0.0), rotor_forces=plant.rotor_forces)
        else:
            self.on_ground = False
            self.max_altitude = max(self.max_altitude, p[2])
        if self.motors_on:
            self.flight_ticks += 1
        rejected = fw.get_log("hgdo.nRejPar") if self.hgdo_tables else 0
        if rejected != self.rejected_seen:
            if rejected > self.rejected_seen:
                self.emit(f"hgdo: parameter write rejected by the controller "
                          f"(hgdo.nRejPar = {rejected})")
            self.rejected_seen = rejected
        self.tick = k + 1

    def _update_controller_type(self) -> None:
        wanted = int(self._controller_cell.load())
        if wanted == self.controller_type:
            return
        if not 0 <= wanted < CONTROLLER_COUNT:
            self._controller_cell.store(self.controller_type)     # controllerInit refuses
            return
        selected = CONTROLLER_OOT if wanted == 0 else wanted      # auto: the OOT build's
        self.controller_type = selected
        self._controller_cell.store(selected)
        if selected == CONTROLLER_OOT:
            self.fw.init()                                        # controllerOutOfTreeInit
            self.rejected_seen = 0
        self.emit(f"controller: {CONTROLLER_NAMES[selected]} selected"
                  + ("" if selected == CONTROLLER_OOT else
                     " (not simulated: the motors stay off while it is selected)"))

    def _motor_events(self, motors) -> None:
        on = bool(np.any(motors > 0.0))
        if on != self.motors_on:
            if on:
                self.emit("motors on")
            else:
                reason = ("supervisor: " + STATE_NAMES[self.supervisor.state]
                          if not self.supervisor.motors_allowed()
                          else f"controller output zero (setpoint {self.fw.setpoint_kind()})")
                self.emit(f"motors off ({reason}); z = {self.plant.p[2]:.3f} m")
            self.motors_on = on

    def save_storage(self) -> None:
        if self.storage_path is None:
            return
        try:
            self.storage_path.write_text(json.dumps(self.storage, indent=1, sort_keys=True))
        except OSError as exc:
            self.emit(f"storage: cannot write {self.storage_path} ({exc})")


class Sitl:
    """The UDP server and the real-time loop around a :class:`Vehicle`."""

    def __init__(self, host: str = "127.0.0.1", port: int = 19850,
                 vehicle: Optional[Vehicle] = None, emit: Callable[[str], None] = None,
                 link_drop_after_s: Optional[float] = None,
                 downlink_drop_after_s: Optional[float] = None,
                 exit_after_s: Optional[float] = None, **vehicle_kwargs):
        self._print = emit or (lambda msg: print(msg, flush=True))
        self.vehicle = vehicle or Vehicle(emit=self._print, **vehicle_kwargs)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.host, self.port = self.sock.getsockname()
        self.client: Optional[Tuple[str, int]] = None
        self.link_drop_after_s = link_drop_after_s
        self.exit_after_s = exit_after_s
        self.link_dead = False
        self.downlink_drop_after_s = downlink_drop_after_s
        self.downlink_dead = False          # the vehicle hears the client but cannot answer
        self._overrun_reported = 0.0
        self.flying_since: Optional[int] = None
        self.stop_event = threading.Event()
        self.thread: Optional[threading.Thread] = None
        self.stats = {"rx": 0, "tx": 0, "dropped": 0, "errors": 0, "late_ticks": 0,
                      "slips": 0, "max_lag_ms": 0.0}
        self.log_blocks: Dict[int, LogBlock] = {}
        self.ports = {
            PORT_LINK: self._port_link, PORT_PLATFORM: self._port_platform,
            PORT_PARAM: self._port_param, PORT_LOG: self._port_log, PORT_MEM: self._port_mem,
            PORT_SETPOINT_HL: self._port_hl, PORT_SETPOINT_GENERIC: self._port_generic,
            PORT_SETPOINT: self._port_rpyt, PORT_SUPERVISOR: self._port_supervisor,
        }

    @property
    def uri(self) -> str:
        return f"udp://{self.host}:{self.port}"

    def emit(self, message: str) -> None:
        self.vehicle.emit(message)

    # ---- transport ---------------------------------------------------------------------------
    def send(self, port: int, channel: int, data: bytes = b"") -> None:
        if self.client is None or self.link_dead or self.downlink_dead:
            return
        if len(data) > CRTP_MAX_DATA:
            raise ValueError(f"CRTP packet of {len(data)} bytes")  # a bug of ours
        try:
            self.sock.sendto(bytes([crtp_header(port, channel)]) + bytes(data), self.client)
            self.stats["tx"] += 1
        except OSError:
            pass                       # the client went away: as a radio, keep running

    def _receive_all(self) -> None:
        for _ in range(200):           # bounded: the loop must get back to the ticks
            try:
                raw, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.link_dead:
                continue
            if addr != self.client:
                self.client = addr
                self.emit(f"client udp://{addr[0]}:{addr[1]}")
            self.stats["rx"] += 1
            try:
                self.handle(raw)
            except Exception as exc:   # never let a client's packet stop the vehicle
                self.stats["errors"] += 1
                self.emit(f"error handling packet {raw.hex()}: {exc!r}")

    def handle(self, raw: bytes) -> None:
        if len(raw) == 0 or len(raw) > 1 + CRTP_MAX_DATA:
            self.stats["dropped"] += 1
            return
        if raw == b"\xff":                              # null packet: cflib's UDP scan probe
            if self.client is not None and not (self.link_dead or self.downlink_dead):
                self.sock.sendto(b"\xff", self.client)
            return
        port, channel = raw[0] >> 4, raw[0] & 0x03
        handler = self.ports.get(port)
        if handler is None:
            self.stats["dropped"] += 1
            return
        handler(channel, bytes(raw[1:]))

    def drop(self) -> None:
        self.stats["dropped"] += 1

    # ---- port 15 -----------------------------------------------------------------------------
    def _port_link(self, channel: int, data: bytes) -> None:
        if channel == 0:
            self.send(PORT_LINK, 0, data)
        elif channel == 1:
            self.send(PORT_LINK, 1, b"Bitcraze Crazyflie".ljust(CRTP_MAX_DATA, b"\0"))

    # ---- port 13 -----------------------------------------------------------------------------
    def _port_platform(self, channel: int, data: bytes) -> None:
        if not data:
            return self.drop()
        if channel == 0:
            cmd = data[0]
            if cmd == 1:                               # deprecated arming request
                ok = len(data) > 1 and self.vehicle.supervisor.request_arming(bool(data[1]))
                self.send(PORT_PLATFORM, 0, bytes([1, int(ok),
                                                   int(self.vehicle.supervisor.armed)]))
            elif cmd == 2:
                ok = self.vehicle.supervisor.request_crash_recovery(True)
                self.send(PORT_PLATFORM, 0,
                          bytes([2, int(ok), int(not self.vehicle.supervisor.crashed)]))
            elif cmd == 3:
                self.send(PORT_PLATFORM, 0, b"")
            else:
                self.send(PORT_PLATFORM, 0, data)
        elif channel == 1:
            cmd = data[0]
            if cmd == 0:
                self.send(PORT_PLATFORM, 1, bytes([0]) + struct.pack("<i", CRTP_PROTOCOL_VERSION))
            elif cmd == 1:
                self.send(PORT_PLATFORM, 1, bytes([1]) + FIRMWARE_VERSION.encode()[:29])
            elif cmd == 2:
                self.send(PORT_PLATFORM, 1, bytes([2]) + DEVICE_TYPE_NAME.encode()[:29])

    # ---- port 2: parameters ------------------------------------------------------------------
    def _port_param(self, channel: int, data: bytes) -> None:
        toc = self.vehicle.param_toc
        if channel == 0:
            if not data:
                return self.drop()
            if data[0] == 3:                            # CMD_GET_INFO_V2
                self.send(PORT_PARAM, 0, struct.pack("<BHI", 3, len(toc), toc.crc()))
            elif data[0] == 2:                          # CMD_GET_ITEM_V2
                if len(data) < 3:
                    return self.drop()
                ident = struct.unpack("<H", data[1:3])[0]
                var = toc.by_id(ident)
                if var is None:
                    self.send(PORT_PARAM, 0, bytes([2]))
                else:
                    self.send(PORT_PARAM, 0, bytes([2]) + data[1:3] + toc.item_payload(var))
            return                                      # v1 commands: not answered
        if channel == 1:                                # read
            if len(data) < 2:
                return self.drop()
            ident = struct.unpack("<H", data[0:2])[0]
            var = toc.by_id(ident)
            if var is None:
                self.send(PORT_PARAM, 1, data[0:2] + bytes([errno.ENOENT]))
            else:
                self.send(PORT_PARAM, 1, data[0:2] + b"\0" + toc.pack_value(var))
            return
        if channel == 2:                                # write
            if len(data) < 2:
                return self.drop()
            ident = struct.unpack("<H", data[0:2])[0]
            var = toc.by_id(ident)
            if var is None:
                self.send(PORT_PARAM, 2, data[0:2] + bytes([PARAM_NOT_FOUND]))
                return
            if var.type & PARAM_RONLY or var.set is None:
                return
            size = type_size(toc.value_format(var))
            if len(data) < 2 + size:
                return self.drop()                      # the firmware would copy stale bytes
            value = toc.unpack_value(var, data[2:2 + size])
            var.set(value)
            self.send(PORT_PARAM, 2, data)
            if self.vehicle.verbose:
                self.emit(f"param {var.full_name} = {value}")
            return
        self._param_misc(data)

    def _param_misc(self, data: bytes) -> None:
        toc = self.vehicle.param_toc
        if not data:
            return self.drop()
        cmd = data[0]
        if cmd == 0:                                    # set by name
            return self._param_set_by_name(data)
        if len(data) < 3:
            return self.drop()
        ident = struct.unpack("<H", data[1:3])[0]
        var = toc.by_id(ident)
        head = data[0:3]
        if cmd in (2, 7):                               # extended type (v1, v2)
            has_ext = var is not None and var.type > 0xFF
            if cmd == 2:
                self.send(PORT_PARAM, 3, head + bytes([(var.type >> 8) if has_ext
                                                       else PARAM_NOT_FOUND]))
            elif has_ext:
                self.send(PORT_PARAM, 3, head + bytes([0, var.type >> 8]))
            else:
                self.send(PORT_PARAM, 3, head + bytes([errno.ENOENT]))
        elif cmd == 3:                                  # persistent store
            ok = var is not None and bool(var.type & PARAM_PERSISTENT)
            if ok:
                self.vehicle.storage["prm/" + var.full_name] = toc.pack_value(var).hex()
                self.vehicle.save_storage()
                self.emit(f"storage: stored {var.full_name}")
            self.send(PORT_PARAM, 3, head + bytes([0 if ok else errno.ENOENT]))
        elif cmd == 4:                                  # persistent get state
            if var is None:
                self.send(PORT_PARAM, 3, head + bytes([PARAM_NOT_FOUND]))
                return
            fmt = toc.value_format(var)
            default = _pack_default(fmt, var.default)
            stored = self.vehicle.storage.get("prm/" + var.full_name)
            if stored is not None and var.type & PARAM_PERSISTENT:
                self.send(PORT_PARAM, 3, head + bytes([1]) + default + bytes.fromhex(stored))
            else:
                self.send(PORT_PARAM, 3, head + bytes([0]) + default)
        elif cmd == 5:                                  # persistent clear
            if var is None:
                self.send(PORT_PARAM, 3, head + bytes([errno.ENOENT]))
                return
            existed = self.vehicle.storage.pop("prm/" + var.full_name, None) is not None
            self.vehicle.save_storage()
            self.send(PORT_PARAM, 3, head + bytes([0 if existed else errno.ENOENT]))
        elif cmd in (6, 8):                             # default value (v1, v2)
            if var is None or var.type & PARAM_RONLY:
                self.send(PORT_PARAM, 3, head + bytes([PARAM_NOT_FOUND if cmd == 6
                                                       else errno.ENOENT]))
                return
            default = _pack_default(toc.value_format(var), var.default)
            self.send(PORT_PARAM, 3, head + (b"" if cmd == 6 else b"\0") + default)

    def _param_set_by_name(self, data: bytes) -> None:
        toc = self.vehicle.param_toc
        if data[:CRTP_MAX_DATA].count(b"\0") < 2:
            return self.drop()
        body = data[1:]
        parts = body.split(b"\0", 2)
        if len(parts) < 3 or len(parts[2]) < 1:
            return self.drop()
        group, name, rest = parts[0], parts[1], parts[2]
        type_byte, raw = rest[0], rest[1:]
        var = toc.by_name(f"{group.decode(errors='replace')}.{name.decode(errors='replace')}")
        if var is None:
            error = errno.ENOENT
        elif type_byte != ((var.type & 0xFF) & ~(PARAM_CORE | PARAM_RONLY | PARAM_EXTENDED)):
            error = errno.EINVAL
        elif var.type & PARAM_RONLY or var.set is None:
            error = errno.EACCES
        else:
            size = type_size(toc.value_format(var))
            if len(raw) < size:
                return self.drop()
            var.set(toc.unpack_value(var, raw[:size]))
            error = 0
        reply = data[:1 + len(group) + 1 + len(name) + 1] + bytes([error])
        self.send(PORT_PARAM, 3, reply)

    # ---- port 5: logging -----------------------------------------------------------------
    def _port_log(self, channel: int, data: bytes) -> None:
        toc = self.vehicle.log_toc
        if channel == 0:
            if not data:
                return self.drop()
            if data[0] == 3:
                self.send(PORT_LOG, 0, struct.pack("<BHIBB", 3, len(toc), toc.crc(), 16, 128))
            elif data[0] == 2:
                if len(data) < 3:
                    return self.drop()
                ident = struct.unpack("<H", data[1:3])[0]
                var = toc.by_id(ident)
                if var is None:
                    self.send(PORT_LOG, 0, bytes([2]))
                else:
                    self.send(PORT_LOG, 0, bytes([2]) + data[1:3] + toc.item_payload(var))
            return
        if channel != 1 or not data:
            return self.drop() if not data else None
        cmd = data[0]
        block_id = data[1] if len(data) > 1 else 0
        if cmd == 2:
            ret = self._log_delete(block_id)
        elif cmd == 3:
            ret = self._log_start(block_id, (data[2] if len(data) > 2 else 0) * 10)
        elif cmd == 4:
            ret = self._log_stop(block_id)
        elif cmd == 5:
            self.log_blocks.clear()
            ret = 0
        elif cmd in (6, 7):
            ret = self._log_create_or_append(cmd == 6, block_id, data[2:])
        elif cmd == 8:
            period = struct.unpack("<H", data[2:4])[0] if len(data) >= 4 else 0
            ret = self._log_start(block_id, period)
        else:
            ret = errno.ENOEXEC
        self.send(PORT_LOG, 1, bytes([cmd, block_id, ret]))

    def _log_create_or_append(self, create: bool, block_id: int, settings: bytes) -> int:
        if create:
            if block_id in self.log_blocks:
                return errno.EEXIST
            if len(self.log_blocks) >= 16:
                return errno.ENOMEM
            self.log_blocks[block_id] = LogBlock(block_id)
        block = self.log_blocks.get(block_id)
        if block is None:
            return errno.ENOENT
        toc = self.vehicle.log_toc
        n = len(settings) // 3
        i = 0
        while i < n:
            log_type, ident = struct.unpack("<BH", settings[3 * i:3 * i + 3])
            fetch = log_type & 0x0F
            if fetch not in LOG_TYPES:
                return errno.EINVAL          # the firmware would read past its type table
            if block.length() + type_size(LOG_TYPES[fetch][1]) > 26:
                return errno.E2BIG
            if sum(len(b.ops) for b in self.log_blocks.values()) >= 128:
                return errno.ENOMEM
            if ident != 0xFFFF:
                var = toc.by_id(ident)
                if var is None:
                    return errno.ENOENT
                block.ops.append((var.get, var.type & 0x0F, fetch))
            else:                            # a raw memory address: the SITL has none; 0
                storage = (log_type >> 4) & 0x0F
                block.ops.append((lambda: 0, storage if storage in LOG_TYPES else fetch, fetch))
                i += 2
            i += 1
        return 0

    def _log_delete(self, block_id: int) -> int:
        return 0 if self.log_blocks.pop(block_id, None) is not None else errno.ENOENT

    def _log_start(self, block_id: int, period_ms: int) -> int:
        block = self.log_blocks.get(block_id)
        if block is None:
            return errno.ENOENT
        if period_ms > 0:
            block.period_ms = period_ms
            block.next_tick = self.vehicle.tick + period_ms
        else:
            block.run_once = True
        return 0

    def _log_stop(self, block_id: int) -> int:
        block = self.log_blocks.get(block_id)
        if block is None:
            return errno.ENOENT
        block.next_tick = None
        return 0

    def _run_log_blocks(self) -> None:
        tick = self.vehicle.tick
        for block in list(self.log_blocks.values()):
            due = block.run_once or (block.next_tick is not None and tick >= block.next_tick)
            if not due:
                continue
            if block.run_once:
                block.run_once = False
            else:
                block.next_tick += block.period_ms
                if block.next_tick <= tick:              # fell behind: skip, as a timer does
                    block.next_tick = tick + block.period_ms
            payload = bytearray([block.id & 0xFF, tick & 0xFF, (tick >> 8) & 0xFF,
                                 (tick >> 16) & 0xFF])
            for getter, storage, fetch in block.ops:
                chunk = log_convert(getter(), storage, fetch)
                if len(payload) + len(chunk) > CRTP_MAX_DATA:
                    break
                payload += chunk
            self.send(PORT_LOG, 2, bytes(payload))

    # ---- port 4: memory ------------------------------------------------------------------
    def _port_mem(self, channel: int, data: bytes) -> None:
        hl = self.vehicle.hl
        if channel == 0:
            if not data:
                return self.drop()
            if data[0] == 1:
                self.send(PORT_MEM, 0, bytes([1, 1]))
            elif data[0] == 2:
                mem_id = data[1] if len(data) > 1 else 0
                if mem_id == 0:
                    self.send(PORT_MEM, 0, bytes([2, 0, 0x12])
                              + struct.pack("<I", crtp_planner.TRAJECTORY_MEMORY_SIZE)
                              + bytes(8))
                else:
                    self.send(PORT_MEM, 0, bytes([2, mem_id]))   # the firmware would assert
            return
        if len(data) < 5:
            return self.drop()
        mem_id = data[0]
        addr = struct.unpack("<I", data[1:5])[0]
        if channel == 1:
            if len(data) < 6:
                return self.drop()
            length = data[5]
            chunk = hl.mem_read(addr, length) if mem_id == 0 and length <= 24 else None
            if chunk is None:
                self.send(PORT_MEM, 1, data[0:5] + bytes([errno.EIO]))
            else:
                self.send(PORT_MEM, 1, data[0:5] + b"\0" + chunk)
        elif channel == 2:
            ok = mem_id == 0 and hl.mem_write(addr, data[5:])
            self.send(PORT_MEM, 2, data[0:5] + bytes([0 if ok else errno.EIO]))

    # ---- port 8: high-level commander ----------------------------------------------------
    def _port_hl(self, channel: int, data: bytes) -> None:
        try:
            reply = self.vehicle.hl.handle(data, self.vehicle.tick / 1000.0)
        except Exception as exc:        # a bug of ours: say so, and answer (EIO), never hang
            self.stats["errors"] += 1
            self.emit(f"error handling high-level command {data.hex()}: {exc!r}")
            reply = bytes(data[:3]).ljust(3, b"\0") + bytes([errno.EIO])
        if reply is None:
            return self.drop()
        self.send(PORT_SETPOINT_HL, channel, reply)
        if self.vehicle.hl.last_event:
            self.emit(f"hl: {self.vehicle.hl.last_event}")
            self.vehicle.hl.last_event = ""

    # ---- ports 7 and 3: streamed setpoints --------------------------------------------------
    def _port_generic(self, channel: int, data: bytes) -> None:
        v = self.vehicle
        if not data:
            return self.drop()
        if channel == 1:
            if data[0] == 0:                            # notify setpoint stop
                if len(data) != 5:
                    return self.drop()
                v.relax_priority()
            return
        if channel != 0:
            return
        sp = v.ffi.new("setpoint_t *")
        lib = v.lib
        kind, body = data[0], data[1:]
        m = sp.mode

        def floats(n):
            if len(body) != 4 * n:
                return None
            return struct.unpack("<" + "f" * n, body)

        if kind in (1, 8):                              # velocity world (1: legacy)
            vals = floats(4)
            if vals is None:
                return self.drop()
            m.x = m.y = m.z = lib.modeVelocity
            sp.velocity.x, sp.velocity.y, sp.velocity.z = vals[:3]
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = -vals[3] if kind == 1 else vals[3]
        elif kind in (2, 9):                            # z distance
            vals = floats(4)
            if vals is None:
                return self.drop()
            m.z = lib.modeAbs
            sp.position.z = vals[3]
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = -vals[2] if kind == 2 else vals[2]
            m.roll = m.pitch = lib.modeAbs
            sp.attitude.roll, sp.attitude.pitch = vals[0], vals[1]
        elif kind in (5, 10):                           # hover (body-frame velocity)
            vals = floats(4)
            if vals is None:
                return self.drop()
            m.z = lib.modeAbs
            sp.position.z = vals[3]
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = -vals[2] if kind == 5 else vals[2]
            m.x = m.y = lib.modeVelocity
            sp.velocity.x, sp.velocity.y = vals[0], vals[1]
            sp.velocity_body = True
        elif kind == 7:                                 # position
            if len(body) < 16:
                return self.drop()
            x, y, z, yaw = struct.unpack("<ffff", body[:16])
            m.x = m.y = m.z = lib.modeAbs
            sp.position.x, sp.position.y, sp.position.z = x, y, z
            m.yaw = lib.modeAbs
            sp.attitude.yaw = yaw
        elif kind == 6:                                 # full state
            if len(body) != 28:
                return self.drop()             # the firmware asserts on the size
            *ints, quat, rr, pr, yr = struct.unpack("<9hI3h", body)
            (sp.position.x, sp.position.y, sp.position.z, sp.velocity.x, sp.velocity.y,
             sp.velocity.z, sp.acceleration.x, sp.acceleration.y,
             sp.acceleration.z) = (i / 1000.0 for i in ints)
            m.x = m.y = m.z = lib.modeAbs
            sp.jerk.x = sp.jerk.y = sp.jerk.z = 0.0
            to_deg = 180.0 / (math.pi * 1000.0)        # milliradians/s -> deg/s
            sp.attitudeRate.roll, sp.attitudeRate.pitch, sp.attitudeRate.yaw = (
                r * to_deg for r in (rr, pr, yr))
            q = sp.attitudeQuaternion
            q.x, q.y, q.z, q.w = decompress_quaternion(quat)
            m.quat = lib.modeAbs
            m.roll = m.pitch = m.yaw = lib.modeDisable
        elif kind == 11:                                # manual
            if len(body) != 15:
                return self.drop()
            roll, pitch, yawrate, thrust, rate = struct.unpack("<fffHB", body)
            if rate:
                m.roll = m.pitch = lib.modeVelocity
                sp.attitudeRate.roll, sp.attitudeRate.pitch = roll, pitch
            else:
                m.roll = m.pitch = lib.modeAbs
                sp.attitude.roll, sp.attitude.pitch = roll, pitch
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = yawrate
            sp.thrust = float(thrust)
        # 0 = stop, and every type not simulated here (CPPM, altitude hold): the (cleared)
        # null setpoint
        v.set_setpoint(sp, PRIORITY_CRTP)

    def _port_rpyt(self, channel: int, data: bytes) -> None:
        v = self.vehicle
        if channel != 0:
            return
        if len(data) != 14:
            return self.drop()
        roll, pitch, yawrate, thrust = struct.unpack("<fffH", data)
        if thrust == 0:
            v.rpyt_thrust_locked = False
        sp = v.ffi.new("setpoint_t *")
        lib = v.lib
        sp.thrust = 0.0 if (v.rpyt_thrust_locked or thrust < RPYT_MIN_THRUST) \
            else float(min(thrust, RPYT_MAX_THRUST))
        m = sp.mode
        m.x = m.y = m.z = lib.modeDisable
        m.roll = m.pitch = lib.modeAbs
        sp.attitude.roll, sp.attitude.pitch = roll, pitch
        m.yaw = lib.modeVelocity
        sp.attitudeRate.yaw = yawrate
        v.set_setpoint(sp, PRIORITY_CRTP)

    # ---- port 9: supervisor ----------------------------------------------------------------
    def _port_supervisor(self, channel: int, data: bytes) -> None:
        v = self.vehicle
        sup = v.supervisor
        if not data:
            return
        cmd = data[0]
        if channel == 0:
            bits = v.supervisor_bitfield()
            if cmd == 0x0C:
                self.send(PORT_SUPERVISOR, 0, bytes([0x80 | cmd]) + struct.pack("<H", bits))
            elif 0x01 <= cmd <= 0x0B:
                self.send(PORT_SUPERVISOR, 0, bytes([0x80 | cmd, (bits >> (cmd - 1)) & 1]))
        elif channel == 1:
            if cmd == 0x03:
                if not sup.emergency_requested:
                    self.emit("supervisor: emergency stop requested")
                sup.emergency_requested = True
            elif cmd == 0x04:
                if sup.watchdog_tick == 0:
                    self.emit("supervisor: emergency-stop watchdog armed (1 s)")
                sup.watchdog_tick = v.tick
            elif cmd == 0x01:
                do_arm = bool(data[1]) if len(data) > 1 else False
                ok = sup.request_arming(do_arm)
                self.emit(f"supervisor: {'arming' if do_arm else 'disarming'} request "
                          f"{'accepted' if ok else 'refused'}")
                self.send(PORT_SUPERVISOR, 1, bytes([0x80 | cmd, int(ok), int(sup.armed)]))
            elif cmd == 0x02:
                ok = sup.request_crash_recovery(True)
                self.send(PORT_SUPERVISOR, 1,
                          bytes([0x80 | cmd, int(ok), int(not sup.crashed)]))

    # ---- the real-time loop ----------------------------------------------------------------
    def _tick(self) -> None:
        v = self.vehicle
        v.step()
        self._run_log_blocks()
        sup_flying = v.supervisor.state in (S_FLYING, S_WARNING_LEVEL_OUT)
        if sup_flying and self.flying_since is None:
            self.flying_since = v.tick
        if (self.link_drop_after_s is not None and not self.link_dead
                and self.flying_since is not None
                and v.tick - self.flying_since >= self.link_drop_after_s * 1000):
            self.link_dead = True
            self.emit(f"fault: link dropped {self.link_drop_after_s:g} s after take-off "
                      "(nothing is received or sent from now on)")
        if (self.downlink_drop_after_s is not None and not self.downlink_dead
                and self.flying_since is not None
                and v.tick - self.flying_since >= self.downlink_drop_after_s * 1000):
            self.downlink_dead = True
            self.emit(f"fault: downlink dropped {self.downlink_drop_after_s:g} s after "
                      "take-off (the vehicle still hears the client; nothing is sent)")

    def serve_forever(self) -> None:
        t0 = time.monotonic()
        done = 0
        start = t0
        self.emit(f"listening on {self.uri}")
        while not self.stop_event.is_set():
            now = time.monotonic()
            if self.exit_after_s is not None and now - start > self.exit_after_s:
                self.emit(f"exit: --exit-after {self.exit_after_s:g} s reached")
                break
            self._receive_all()
            behind = int((now - t0) * 1000.0) - done
            if behind > 2:
                self.stats["late_ticks"] += 1
                self.stats["max_lag_ms"] = max(self.stats["max_lag_ms"], float(behind))
            if behind > OVERRUN_REPORT_MS and now - self._overrun_reported > 1.0:
                self._overrun_reported = now    # live, at most once a second
                self.emit(f"overrun: the 1 kHz loop is {behind} ms behind real time "
                          f"({self.stats['late_ticks']} late loops so far"
                          + (", catching up" if behind <= 250 else
                             ", letting simulated time slip") + ")")
            if behind > 250:                        # hopelessly behind: let time slip
                t0 += (behind - 1) / 1000.0
                self.stats["slips"] += 1
                behind = 1
            for _ in range(min(behind, 20)):
                self._tick()
                done += 1
            if behind > 20:
                continue                            # catching up: packets, then more ticks
            timeout = t0 + (done + 1) / 1000.0 - time.monotonic()
            if timeout > 0:
                try:
                    select.select([self.sock], [], [], timeout)
                except (OSError, ValueError):
                    break
        self.emit(self.summary())
        self.vehicle.save_storage()

    def summary(self) -> str:
        v = self.vehicle
        s = self.stats
        return (f"stopped: {v.tick / 1000.0:.1f} s simulated; packets in {s['rx']}, out "
                f"{s['tx']}, dropped {s['dropped']}, handler errors {s['errors']}; "
                f"late loops {s['late_ticks']} (max lag {s['max_lag_ms']:.0f} ms, "
                f"{s['slips']} slips); supervisor {STATE_NAMES[v.supervisor.state]}; motors "
                f"{'on' if v.motors_on else 'off'}; z = {v.plant.p[2]:.3f} m; max altitude "
                f"{v.max_altitude:.3f} m")

    def start(self) -> "Sitl":
        """Run the loop in a daemon thread (for tests); returns self."""
        self.thread = threading.Thread(target=self.serve_forever, name="hgdo-sitl",
                                       daemon=True)
        self.thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join(timeout)
        self.sock.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def decompress_quaternion(packed: int) -> Tuple[float, float, float, float]:
    """The full-state setpoint's 32-bit quaternion (x, y, z, w): the index of the largest
    component in the top two bits, then the three others as sign + 9-bit magnitude scaled by
    1/sqrt(2), last component in the lowest bits; the largest is sqrt(1 - the others' squares)
    (sign-folded to be positive)."""
    largest = packed >> 30
    q = [0.0, 0.0, 0.0, 0.0]
    squares = 0.0
    for i in (3, 2, 1, 0):
        if i == largest:
            continue
        magnitude = packed & 0x1FF
        negative = (packed >> 9) & 1
        packed >>= 10
        q[i] = (-1.0 if negative else 1.0) * math.sqrt(0.5) * magnitude / 511.0
        squares += q[i] * q[i]
    q[largest] = math.sqrt(max(0.0, 1.0 - squares))
    return q[0], q[1], q[2], q[3]


def _pack_default(fmt: str, default) -> bytes:
    from .crtp_toc import pack_as
    if default is None:
        default = 0
    if fmt in ("f", "e") or not (isinstance(default, float) and math.isnan(default)):
        return pack_as(fmt, default)
    return pack_as(fmt, 0)


def _parse_vec3(text: str):
    parts = [float(p) for p in text.split(",")]
    if len(parts) != 3 or not all(math.isfinite(p) for p in parts):
        raise argparse.ArgumentTypeError(f"expected three numbers FX,FY,FZ, got {text!r}")
    return tuple(parts)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hgdo-sitl",
        description="A simulated Crazyflie on udp://HOST:PORT: enough CRTP for unmodified "
                    "cflib, with the hgdo controller (through the firmware adapter) flying the "
                    "reference plant at 1 kHz in real time.")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=19850,
                    help="UDP port (default 19850, the first port cflib's UDP scan probes; "
                         "0 = any free port, printed at start)")
    ap.add_argument("--plant", choices=("crazyflie", "paper"), default="crazyflie",
                    help="reference plant parameters (default crazyflie)")
    ap.add_argument("--noise", choices=("crazyflie", "none"), default="crazyflie",
                    help="measurement noise on the state estimate and gyro (default crazyflie)")
    ap.add_argument("--state-rate", type=float, default=100.0,
                    help="rate of the state estimate [Hz] (default 100, as the Kalman filter)")
    ap.add_argument("--seed", type=int, default=0, help="noise seed")
    ap.add_argument("--disturbance", choices=("none", "paper"), default="none",
                    help="external force: the paper's sinusoidal disturbance on x, y, z")
    ap.add_argument("--force", type=_parse_vec3, default=None, metavar="FX,FY,FZ",
                    help="constant external force, world frame [N] (added to --disturbance)")
    ap.add_argument("--require-arming", action="store_true",
                    help="CONFIG_MOTORS_REQUIRE_ARMING: no auto-arming (the stock build "
                         "auto-arms)")
    ap.add_argument("--storage", type=pathlib.Path, default=None,
                    help="JSON file for persistent parameters (survives restarts; default: "
                         "in memory only)")
    ap.add_argument("--verbose", action="store_true", help="also print every parameter write")
    ap.add_argument("--stock-firmware", action="store_true",
                    help="imitate a firmware without the hgdo app: no hgdo parameter or log "
                         "group in the tables (tests hgdo-fly's firmware check)")
    ap.add_argument("--exit-after", type=float, default=None, metavar="SECONDS",
                    help="stop after this wall time (a safety net for scripts and tests)")
    ap.add_argument("--fault-link-drop-after", type=float, default=None, metavar="SECONDS",
                    help="FAULT INJECTION (tests): this long after take-off, receive and send "
                         "nothing more, as if the radio link were lost; the vehicle flies on")
    ap.add_argument("--fault-downlink-drop-after", type=float, default=None,
                    metavar="SECONDS",
                    help="FAULT INJECTION (tests): this long after take-off, send nothing more "
                         "but keep receiving (the client sees a lost link, the vehicle still "
                         "hears it)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from . import sim
    plant_params = PlantParams.crazyflie() if args.plant == "crazyflie" else PlantParams.paper()
    noise = sim.SensorNoise.crazyflie() if args.noise == "crazyflie" else None
    if not (args.state_rate > 0 and math.isfinite(args.state_rate)):
        build_parser().error("--state-rate must be a positive number")
    forces = []
    if args.disturbance == "paper":
        forces.append(sim.sinusoidal_force(plant_params.mass))
    if args.force is not None:
        forces.append(sim.constant_force(args.force))

    def total_force(t, forces=forces):
        return tuple(sum(f(t)[i] for f in forces) for i in range(3))

    force_fn = total_force if forces else None
    try:
        server = Sitl(args.host, args.port, plant_params=plant_params, noise=noise,
                      state_rate_hz=args.state_rate, seed=args.seed,
                      auto_arm=not args.require_arming, force_fn=force_fn,
                      storage_path=args.storage, verbose=args.verbose,
                      hgdo_tables=not args.stock_firmware,
                      link_drop_after_s=args.fault_link_drop_after,
                      downlink_drop_after_s=args.fault_downlink_drop_after,
                      exit_after_s=args.exit_after)
    except OSError as exc:
        print(f"hgdo-sitl: cannot bind udp://{args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2

    def on_signal(signum, frame):
        server.stop_event.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    server.serve_forever()
    server.sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
