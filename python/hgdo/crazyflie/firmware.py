"""The firmware adapter (firmware_patch/src/hgdo_adapter.c) running on the PC.

The adapter is compiled against the project's host declarations of the firmware types
(firmware_patch/host/include) into ``hgdo._hgdo_fw_cffi``, so ``controllerOutOfTree`` can be
called tick by tick exactly as the firmware's stabilizer loop calls it: firmware units in
(degrees, legacy pitch sign, x,y,z,w quaternion, gyro in deg/s, acceleration in g), a
``control_t`` out. Parameters and logs are the adapter's real ``hgdo`` groups, read from the
tables its PARAM/LOG macros build on the host.

The firmware's entry points drive one static adapter instance (``own_instance=False``);
``own_instance=True`` gives a :class:`FirmwareController` an independent instance of its own,
which can also fly another airframe (``airframe=`` or :meth:`FirmwareController.set_airframe`;
on the vehicle the airframe is the firmware's compile-time macros).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..controller.core import MEASUREMENT_DTYPE, OUTPUT_DTYPE, SETPOINT_DTYPE, Setpoint
from ..controller.params import HgdoError, ParamError, Params, PRESETS, validate

try:
    from .._hgdo_fw_cffi import ffi, lib
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("hgdo's firmware-adapter extension (hgdo._hgdo_fw_cffi) is not built: "
                      "install the package with `pip install .`") from exc

GRAVITY = 9.81
LEGACY_THRUST_FULL_SCALE = 65535.0

PARAM_TYPES = {0x00: ("int8_t", -128, 127), 0x01: ("int16_t", -32768, 32767),
               0x02: ("int32_t", -2**31, 2**31 - 1), 0x06: ("float", None, None),
               0x08: ("uint8_t", 0, 255), 0x09: ("uint16_t", 0, 65535),
               0x0A: ("uint32_t", 0, 2**32 - 1)}
PARAM_RONLY = 1 << 6
PARAM_PERSISTENT = 1 << 8
LOG_TYPES = {1: "uint8_t", 2: "uint16_t", 3: "uint32_t", 4: "int8_t", 5: "int16_t",
             6: "int32_t", 7: "float"}
TABLE_END = 0xFFFF
SETPOINT_KINDS = {lib.HGDO_SP_OFF: "off", lib.HGDO_SP_POSITION: "position",
                  lib.HGDO_SP_ATTITUDE: "attitude", lib.HGDO_SP_UNSUPPORTED: "unsupported"}


def _table(first, group_name: str):
    """(group.name, entry) pairs of a host param/log table."""
    group = ffi.string(first[0].group).decode()
    if group != group_name:  # pragma: no cover - the accessor is per group
        raise HgdoError(f"table of group {group!r}, expected {group_name!r}")
    entries = {}
    i = 1
    while first[i].type != TABLE_END:
        entries[f"{group}.{ffi.string(first[i].name).decode()}"] = first[i]
        i += 1
    return entries


def _airframe_constant(name: str) -> float:
    """A read-only airframe param of the adapter: the firmware macro its build used (on the
    host, firmware_patch/host/include/platform_defaults.h)."""
    entry = _table(lib.hgdo_host_param_table_hgdo(), "hgdo")[f"hgdo.{name}"]
    return float(ffi.cast("float *", entry.address)[0])


THRUST_MAX_N = _airframe_constant("thrustMax")        # per motor [N]
THRUST_MIN_N = _airframe_constant("thrustMin")        # per motor: below it PWM 0 [N]
ARM_LENGTH_M = _airframe_constant("armLength")
THRUST2TORQUE_M = _airframe_constant("thrust2Torque")
CF_MASS_KG = _airframe_constant("cfMass")

# hgdo_adapter_set_airframe's arguments, in order, with the hgdo params field each one sets
AIRFRAME_FIELDS = (("arm_length_m", "arm_length_m"), ("thrust_max_n", "motor_thrust_max_n"),
                   ("thrust_min_n", "motor_thrust_min_n"),
                   ("thrust_to_torque_m", "thrust_to_torque_m"), ("mass_kg", "mass_kg"))


class FirmwareController:
    """Drive the adapter's ``controllerOutOfTree`` from Python, as stabilizer.c does."""

    _own = False  # the static instance unless __init__ says otherwise

    def __init__(self, preset: Optional[str] = "crazyflie", own_instance: bool = False,
                 airframe: Optional[dict] = None):
        """``own_instance=False``: the firmware's static adapter instance, what the
        ``controllerOutOfTree*`` entry points and the param/log tables drive (one per process,
        as on the vehicle). ``own_instance=True``: a fresh adapter instance of its own (the
        adapter's self-struct, tunables at their defaults), independent of every other, with
        the same param and log names. ``airframe`` (own instance only): see
        :meth:`set_airframe`."""
        if airframe is not None and not own_instance:
            raise ParamError("airframe", "the firmware's static instance flies the firmware's "
                             "macros; use own_instance=True for another airframe")
        if own_instance:
            self._buffer = ffi.new("char[]", lib.hgdo_adapter_size())
            self._self = ffi.cast("hgdo_adapter_t *", self._buffer)
            lib.hgdo_adapter_defaults(self._self)
        else:
            self._self = lib.hgdo_adapter_instance()
        self._own = own_instance
        self._static_base = int(ffi.cast("uintptr_t", lib.hgdo_adapter_instance()))
        self._params = _table(lib.hgdo_host_param_table_hgdo(), "hgdo")
        self._logs = _table(lib.hgdo_host_log_table_hgdo(), "hgdo")
        self.control = ffi.new("control_t *")
        self.setpoint = ffi.new("setpoint_t *")
        self.sensors = ffi.new("sensorData_t *")
        self.state = ffi.new("state_t *")
        if preset is not None:
            # back to a known parameter set (the statics outlive earlier instances)
            self.set_param("hgdo.preset", PRESETS[preset])
            self.set_param("hgdo.outMode", lib.HGDO_OUT_FORCE)
        self.init()
        if airframe is not None:
            self.set_airframe(**airframe)

    # ---- the airframe -------------------------------------------------------------------
    def airframe(self) -> dict:
        """The airframe this instance flies (hgdo_adapter_set_airframe's argument names)."""
        return {name: self.get_param(param) for name, param in
                zip((n for n, _ in AIRFRAME_FIELDS),
                    ("armLength", "thrustMax", "thrustMin", "thrust2Torque", "cfMass"))}

    def set_airframe(self, arm_length_m: float, thrust_max_n: float, thrust_min_n: float,
                     thrust_to_torque_m: float, mass_kg: float) -> None:
        """Fly this (own) instance on another airframe: per-motor thrust max and min [N], arm
        [m], thrust-to-torque [m], mass [kg]. The current preset is re-applied on it (every
        tunable reloads), effective at the next step. An invalid airframe raises ParamError
        naming the field and changes nothing."""
        if not self._own:
            raise ParamError("airframe", "the firmware's static instance flies the firmware's "
                             "macros; use own_instance=True for another airframe")
        values = (arm_length_m, thrust_max_n, thrust_min_n, thrust_to_torque_m, mass_kg)
        status = lib.hgdo_adapter_set_airframe(self._self, *(float(v) for v in values))
        if status != lib.HGDO_OK:
            raise self._airframe_error(values)

    def _airframe_error(self, values: tuple) -> ParamError:
        """The rejection of an airframe, naming the argument: the core's own check on the
        set the adapter built (the current preset with the airframe over it)."""
        preset_name = {v: k for k, v in PRESETS.items()}[self.get_param("hgdo.preset")]
        fields = {field: float(v) for (_, field), v in zip(AIRFRAME_FIELDS, values)}
        fields["thrust_max_n"] = 4.0 * fields["motor_thrust_max_n"]
        if preset_name != "crazyflie":
            del fields["mass_kg"]  # only the crazyflie preset takes the airframe's mass
        argument = {field: name for name, field in AIRFRAME_FIELDS}
        argument["thrust_max_n"] = "thrust_max_n"
        try:
            validate(Params.preset(preset_name).replace(**fields))
        except ParamError as exc:
            return ParamError(argument.get(exc.field, exc.field), exc.reason)
        return ParamError("airframe", "rejected by the adapter")  # pragma: no cover

    # ---- the three entry points ----------------------------------------------------------
    def init(self) -> None:
        """controllerOutOfTreeInit: what a controller switch runs."""
        lib.hgdo_adapter_init(self._self)

    def test(self) -> bool:
        """controllerOutOfTreeTest."""
        return bool(lib.hgdo_adapter_test(self._self))

    def step(self, stabilizer_step: int) -> None:
        """controllerOutOfTree on the current ``state``/``sensors``/``setpoint`` structs;
        the result is in ``control``. The step counter starts at 1, as the firmware's."""
        if not 0 <= stabilizer_step <= 0xFFFFFFFF:
            raise ValueError(f"stabilizer_step: must be in 0..2^32-1, got {stabilizer_step}")
        lib.hgdo_adapter_step(self._self, self.control, self.setpoint, self.sensors, self.state,
                              stabilizer_step)

    # ---- parameters (what the param task does) -------------------------------------------
    def param_names(self) -> list:
        return sorted(self._params)

    def _param_entry(self, name: str):
        full = name if "." in name else f"hgdo.{name}"
        if full not in self._params:
            raise ParamError(name, f"no such parameter (known: {', '.join(self.param_names())})")
        return full, self._params[full]

    def param_info(self, name: str) -> dict:
        full, entry = self._param_entry(name)
        ctype = PARAM_TYPES[entry.type & 0x0F][0]
        return {"name": full, "type": ctype, "persistent": bool(entry.type & PARAM_PERSISTENT),
                "read_only": bool(entry.type & PARAM_RONLY)}

    def get_param(self, name: str):
        _, entry = self._param_entry(name)
        ctype = PARAM_TYPES[entry.type & 0x0F][0]
        value = ffi.cast(f"{ctype} *", self._address(entry))[0]
        return float(value) if ctype == "float" else int(value)

    def _address(self, entry):
        """Where a table entry's variable lives in this instance: the tables point into the
        static instance; the same offset in this one (read-only constants lie outside)."""
        if not self._own:
            return entry.address
        offset = int(ffi.cast("uintptr_t", entry.address)) - self._static_base
        if 0 <= offset < lib.hgdo_adapter_size():
            return ffi.cast("char *", self._self) + offset
        return entry.address

    def set_param(self, name: str, value) -> None:
        """Write a parameter and run its callback, as the param task does after a write from
        the radio. The adapter validates and applies it at the start of its next step."""
        full, entry = self._param_entry(name)
        if entry.type & PARAM_RONLY:
            raise ParamError(full, "read-only")
        ctype, lo, hi = PARAM_TYPES[entry.type & 0x0F]
        if ctype == "float":
            value = float(value)
        else:
            if isinstance(value, bool) or float(value) != int(value):
                raise ParamError(full, f"expected an integer, got {value!r}")
            value = int(value)
            if not lo <= value <= hi:
                raise ParamError(full, f"{value} does not fit {ctype}")
        ffi.cast(f"{ctype} *", self._address(entry))[0] = value
        if entry.callback != ffi.NULL and self._own:
            # the table's callback acts on the static instance; the same for this one
            lib.hgdo_adapter_param_written(self._self, full == "hgdo.preset")
        elif entry.callback != ffi.NULL:
            entry.callback()

    # ---- logs ---------------------------------------------------------------------------
    def log_names(self) -> list:
        return sorted(self._logs)

    def get_log(self, name: str):
        full = name if "." in name else f"hgdo.{name}"
        if full not in self._logs:
            raise KeyError(f"no log variable {full!r} (known: {', '.join(self.log_names())})")
        entry = self._logs[full]
        ctype = LOG_TYPES[entry.type]
        value = ffi.cast(f"{ctype} *", self._address(entry))[0]
        return float(value) if ctype == "float" else int(value)

    # ---- what the core saw ----------------------------------------------------------------
    def core_measurement(self) -> np.void:
        return _record(lib.hgdo_adapter_measurement_of(self._self), MEASUREMENT_DTYPE)

    def core_setpoint(self) -> np.void:
        return _record(lib.hgdo_adapter_setpoint_of(self._self), SETPOINT_DTYPE)

    def core_output(self) -> np.void:
        return _record(lib.hgdo_adapter_output_of(self._self), OUTPUT_DTYPE)

    def setpoint_kind(self) -> str:
        return SETPOINT_KINDS[lib.hgdo_adapter_setpoint_kind_of(self._self)]

    def applied_params(self):
        """The parameter set this instance flies (an hgdo_params_t pointer, read-only)."""
        return lib.hgdo_adapter_params_of(self._self)

    def nonfinite_count(self) -> int:
        """Non-finite floats anywhere in this instance's adapter and controller state."""
        return int(lib.hgdo_adapter_nonfinite_count_of(self._self))

    # ---- control_t to motors (the firmware's power distribution) -------------------------
    def motor_commands(self) -> np.ndarray:
        """Normalised motor forces the firmware would send for ``control`` (0..1, M1..M4)."""
        return power_distribution(self.control, self.get_param("hgdo.armLength"),
                                  self.get_param("hgdo.thrustMax"),
                                  self.get_param("hgdo.thrust2Torque"))


def _record(pointer, dtype) -> np.void:
    raw = bytes(ffi.buffer(ffi.cast("char *", pointer), dtype.itemsize))
    return np.frombuffer(raw, dtype=dtype)[0]


def power_distribution(control, arm_length_m: float = ARM_LENGTH_M,
                       thrust_max_n: float = THRUST_MAX_N,
                       thrust_to_torque_m: float = THRUST2TORQUE_M) -> np.ndarray:
    """The firmware's power distribution for the force and force/torque modes (our reading of
    power_distribution_quadrotor.c): force mode clips each motor to [0, 1]; force/torque mode
    uses the X allocation, clips negative forces at 0 and scales by THRUST_MAX."""
    if control.controlMode == lib.controlModeForce:
        return np.clip(np.array(list(control.normalizedForces), dtype=np.float64), 0.0, 1.0)
    if control.controlMode == lib.controlModeForceTorque:
        arm = 0.707106781 * arm_length_m
        r = 0.25 / arm * control.torqueX
        p = 0.25 / arm * control.torqueY
        t = 0.25 * control.thrustSi
        y = 0.25 * control.torqueZ / thrust_to_torque_m
        forces = np.array([t - r - p - y, t - r + p + y, t + r + p - y, t + r - p + y])
        return np.clip(np.maximum(forces, 0.0) / thrust_max_n, 0.0, 1.0)
    raise HgdoError(f"control mode {control.controlMode} is not one the adapter writes")


# ---- firmware units from the plant and from our setpoints -----------------------------------

def quaternion_from_eta(eta) -> tuple:
    """(w, x, y, z) of R = Rz(psi) Ry(theta) Rx(phi)."""
    cr, sr = math.cos(eta[0] / 2), math.sin(eta[0] / 2)
    cp, sp = math.cos(eta[1] / 2), math.sin(eta[1] / 2)
    cy, sy = math.cos(eta[2] / 2), math.sin(eta[2] / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def eta_from_quaternion(quaternion) -> tuple:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a body-to-world quaternion given in the
    firmware's order (x, y, z, w), normalised first (the adapter's euler_from_quaternion)."""
    x, y, z, w = (float(v) for v in quaternion)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(norm) and norm > 0.0):
        return (math.nan, math.nan, math.nan)     # the adapter rejects the quaternion
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    sin_pitch = min(1.0, max(-1.0, 2.0 * (w * y - z * x)))
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            math.asin(sin_pitch),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def fill_state(state, sensors, position, velocity, eta=None, gyro=None,
               acceleration=(0.0, 0.0, 0.0), quaternion=None) -> None:
    """Write a (measured) vehicle state into ``state_t``/``sensorData_t`` in the firmware's
    units: attitude in degrees with the legacy pitch sign (+ = nose up) and as a quaternion
    stored x, y, z, w; gyro in deg/s (body); accelerations in g (state: world, gravity
    removed; sensors: body, specific force).

    The attitude is either ``eta`` (roll, pitch, yaw) [rad, ZYX] or ``quaternion`` (x, y, z,
    w: the firmware's order; body to world), never both. A quaternion is stored as given (the
    adapter reads it and rejects one that is non-finite or whose norm is off by more than
    1 %); the Euler fields are derived from it."""
    if (eta is None) == (quaternion is None):
        raise ValueError("fill_state: give the attitude as eta (roll, pitch, yaw) or as "
                         "quaternion (x, y, z, w), exactly one of them")
    if gyro is None:
        raise TypeError("fill_state: gyro (body rates, rad/s) is required")
    if quaternion is not None:
        if np.shape(quaternion) != (4,):
            raise ValueError(f"fill_state: quaternion must be 4 numbers (x, y, z, w), got "
                             f"shape {np.shape(quaternion)}")
        eta = eta_from_quaternion(quaternion)
    phi, theta, psi = (float(v) for v in eta)
    state.attitude.roll = math.degrees(phi)
    state.attitude.pitch = -math.degrees(theta)
    state.attitude.yaw = math.degrees(psi)
    if quaternion is None:
        qw, qx, qy, qz = quaternion_from_eta((phi, theta, psi))
    else:
        qx, qy, qz, qw = (float(v) for v in quaternion)
    q = state.attitudeQuaternion
    q.x, q.y, q.z, q.w = qx, qy, qz, qw
    state.position.x, state.position.y, state.position.z = (float(v) for v in position)
    state.velocity.x, state.velocity.y, state.velocity.z = (float(v) for v in velocity)
    acc = np.asarray(acceleration, dtype=np.float64)
    state.acc.x, state.acc.y, state.acc.z = acc / GRAVITY
    sensors.gyro.x, sensors.gyro.y, sensors.gyro.z = (math.degrees(float(v)) for v in gyro)
    # specific force in the body frame: R^T (a + g e3), R = Rz(psi) Ry(theta) Rx(phi)
    cphi, sphi, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    rot = np.array([[cth * cpsi, sphi * sth * cpsi - cphi * spsi, cphi * sth * cpsi + sphi * spsi],
                    [cth * spsi, sphi * sth * spsi + cphi * cpsi, cphi * sth * spsi - sphi * cpsi],
                    [-sth, sphi * cth, cphi * cth]])
    specific = rot.T @ (acc + np.array([0.0, 0.0, GRAVITY]))
    sensors.acc.x, sensors.acc.y, sensors.acc.z = specific / GRAVITY


def _clear_modes(setpoint) -> None:
    m = setpoint.mode
    m.x = m.y = m.z = m.roll = m.pitch = m.yaw = m.quat = lib.modeDisable


def fill_setpoint(setpoint, sp: Setpoint, thrust_max_n: float = THRUST_MAX_N) -> None:
    """Our Setpoint as the firmware would carry it: position mode as the high-level commander
    sends it (x/y/z modeAbs with velocity and acceleration feed-forward, yaw modeAbs in
    degrees), attitude mode as the client's manual mode (roll/pitch/yaw modeAbs in degrees,
    legacy pitch sign and thrust scale: full scale is 4 x ``thrust_max_n``, the airframe's per
    motor maximum), off as the null setpoint."""
    ffi.memmove(setpoint, b"\0" * ffi.sizeof("setpoint_t"), ffi.sizeof("setpoint_t"))
    _clear_modes(setpoint)
    if sp.mode == "off":
        return
    if sp.mode == "position":
        m = setpoint.mode
        m.x = m.y = m.z = lib.modeAbs
        m.yaw = lib.modeAbs
        setpoint.position.x, setpoint.position.y, setpoint.position.z = sp.position_m
        setpoint.velocity.x, setpoint.velocity.y, setpoint.velocity.z = sp.velocity_mps
        (setpoint.acceleration.x, setpoint.acceleration.y,
         setpoint.acceleration.z) = sp.acceleration_mps2
        setpoint.attitude.yaw = math.degrees(sp.yaw_rad)
    elif sp.mode == "attitude":
        m = setpoint.mode
        m.roll = m.pitch = m.yaw = lib.modeAbs
        setpoint.attitude.roll = math.degrees(sp.eta_rad[0])
        setpoint.attitude.pitch = -math.degrees(sp.eta_rad[1])
        setpoint.attitude.yaw = math.degrees(sp.eta_rad[2])
        setpoint.thrust = sp.thrust_n / (4 * thrust_max_n) * LEGACY_THRUST_FULL_SCALE
    else:
        raise ValueError(f"setpoint.mode: unknown mode {sp.mode!r}")


__all__ = ["FirmwareController", "fill_state", "fill_setpoint", "power_distribution"]
