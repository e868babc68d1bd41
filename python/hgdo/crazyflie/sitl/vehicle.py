"""Everything behind the radio: the controller through the firmware adapter, the plant, the
supervisor, the high-level commander, the parameter and log tables of contents and their
persistent storage, stepped by the stabilizer loop in the firmware's order."""
from __future__ import annotations

import json
import math
import pathlib
import struct
from typing import Callable, Dict, Optional

import numpy as np

from .. import crtp_planner
from ..crtp_toc import (LOG_FLOAT, LOG_INT8, LOG_INT32, LOG_TYPES, LOG_UINT8, LOG_UINT16,
                        PARAM_CORE, PARAM_FLOAT, PARAM_PERSISTENT, PARAM_TYPES, PARAM_UINT8,
                        PARAM_UINT16, PARAM_UINT32, Toc)
from ...simulation.plant import Plant, PlantParams

from .constants import (CONTROLLER_COUNT, CONTROLLER_NAMES, CONTROLLER_OOT, PRIORITY_DISABLE,
                        PRIORITY_HIGHLEVEL, STATE_NAMES)
from .supervisor import Supervisor


class Vehicle:
    """Everything behind the radio: the firmware services, the stabilizer loop, the plant."""
    def __init__(self, plant_params: Optional[PlantParams] = None, noise=None,
                 state_rate_hz: float = 100.0, seed: int = 0, auto_arm: bool = True,
                 force_fn=None, storage_path: Optional[pathlib.Path] = None,
                 start_position=(0.0, 0.0, 0.0), emit: Callable[[str], None] = print,
                 verbose: bool = False, hgdo_tables: bool = True):
        from .. import firmware            # loads the adapter extension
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
