"""Pythonic wrapper of the float32 C core (through the cffi extension ``hgdo._hgdo_cffi``).

    >>> from hgdo import Controller, Params, Measurement, Setpoint
    >>> ctrl = Controller(Params.preset("crazyflie"))
    >>> out = ctrl.step(Measurement(), Setpoint.hover((0, 0, 0.5)), tick=1)
    >>> out.motor      # normalised motor forces, M1..M4

Errors become exceptions: ParamError names the field, InputError the non-finite input (the
safe output the core applied is attached as ``.output``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .params import (PRESETS, HgdoError, ParamError, Params, params_from_c,  # noqa: F401
                     params_to_c, preset_params, validate)

from .clib import STATUS_TEXT, ffi, lib

MODE_OFF = lib.HGDO_MODE_OFF
MODE_POSITION = lib.HGDO_MODE_POSITION
MODE_ATTITUDE = lib.HGDO_MODE_ATTITUDE
MODES = {"off": MODE_OFF, "position": MODE_POSITION, "attitude": MODE_ATTITUDE}

FLAGS = {name[len("HGDO_FLAG_"):].lower(): getattr(lib, name)
         for name in dir(lib) if name.startswith("HGDO_FLAG_")}


class InputError(HgdoError, ValueError):
    """The step got a non-finite or out-of-range input; ``.output`` is what was applied and
    ``.field`` names the first invalid field (e.g. ``"measurement.position_m[0]"``, from the
    core's ``hgdo_input_check``), or is None when the step failed for another reason."""

    def __init__(self, message: str, output=None, field: Optional[str] = None):
        super().__init__(message)
        self.output = output
        self.field = field


# ---- layout: numpy dtypes built from the compiled struct layout ---------------------------

def _dtype_of(ctype) -> np.dtype:
    """numpy dtype with the exact offsets/size of a cffi struct type (nested arrays too)."""
    kinds = {"float": np.float32, "int32_t": np.int32, "uint32_t": np.uint32}
    names, formats, offsets = [], [], []
    for name, fld in ctype.fields:
        t = fld.type
        if t.kind == "array":
            base = kinds[t.item.cname]
            formats.append((base, (t.length,)))
        elif t.kind == "struct":
            formats.append(_dtype_of(t))
        else:
            formats.append(kinds[t.cname])
        names.append(name)
        offsets.append(fld.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": ffi.sizeof(ctype)})


MEASUREMENT_DTYPE = _dtype_of(ffi.typeof("hgdo_measurement_t"))
SETPOINT_DTYPE = _dtype_of(ffi.typeof("hgdo_setpoint_t"))
OUTPUT_DTYPE = _dtype_of(ffi.typeof("hgdo_output_t"))


def check_layout(library_sizes: Optional[dict] = None,
                 library_version: Optional[int] = None) -> None:
    """Compare the struct sizes compiled into the core with the bindings' view; raise
    ImportError on any difference (a stale extension, a header edited without a rebuild).

    ``library_sizes``/``library_version`` replace what the library reports (for tests).
    """
    problems = []
    version = lib.hgdo_layout_version() if library_version is None else library_version
    if version != lib.HGDO_LAYOUT_VERSION:
        problems.append(f"layout version: library {version}, header {lib.HGDO_LAYOUT_VERSION}")
    expected = {
        lib.HGDO_STRUCT_PARAMS: "hgdo_params_t",
        lib.HGDO_STRUCT_MEASUREMENT: "hgdo_measurement_t",
        lib.HGDO_STRUCT_SETPOINT: "hgdo_setpoint_t",
        lib.HGDO_STRUCT_OUTPUT: "hgdo_output_t",
        lib.HGDO_STRUCT_CONTROLLER: "hgdo_controller_t",
    }
    for which, cname in expected.items():
        in_lib = (lib.hgdo_struct_size(which) if library_sizes is None
                  else library_sizes.get(cname, lib.hgdo_struct_size(which)))
        in_ffi = ffi.sizeof(cname)
        if in_lib != in_ffi:
            problems.append(f"sizeof({cname}): library {in_lib}, bindings {in_ffi}")
    for dtype, cname in ((MEASUREMENT_DTYPE, "hgdo_measurement_t"),
                         (SETPOINT_DTYPE, "hgdo_setpoint_t"), (OUTPUT_DTYPE, "hgdo_output_t")):
        if dtype.itemsize != ffi.sizeof(cname):
            problems.append(f"numpy dtype of {cname}: {dtype.itemsize} bytes")
    c_fields = [name for name, _ in ffi.typeof("hgdo_params_t").fields]
    py_fields = [f.name for f in dataclasses.fields(Params)]
    if c_fields != py_fields:
        problems.append(f"Params fields differ from hgdo_params_t: {py_fields} vs {c_fields}")
    if problems:
        raise ImportError("hgdo: C/Python layout mismatch, rebuild with `pip install .`: "
                          + "; ".join(problems))


check_layout()


# ---- inputs --------------------------------------------------------------------------------

def _vec(value, name: str, n: int = 3) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got shape {np.shape(value)}")
    return arr


@dataclass
class Measurement:
    """Measured state [SI]: position/velocity (world), eta = (phi, theta, psi), body gyro."""

    position_m: Sequence[float] = (0.0, 0.0, 0.0)
    velocity_mps: Sequence[float] = (0.0, 0.0, 0.0)
    eta_rad: Sequence[float] = (0.0, 0.0, 0.0)
    gyro_radps: Sequence[float] = (0.0, 0.0, 0.0)

    def fill(self, c_meas) -> None:
        for name in ("position_m", "velocity_mps", "eta_rad", "gyro_radps"):
            getattr(c_meas, name)[0:3] = _vec(getattr(self, name), f"measurement.{name}").tolist()


@dataclass
class Setpoint:
    """What to track. ``mode`` is "position", "attitude" or "off" (the null setpoint)."""

    mode: str = "position"
    position_m: Sequence[float] = (0.0, 0.0, 0.0)
    velocity_mps: Sequence[float] = (0.0, 0.0, 0.0)
    acceleration_mps2: Sequence[float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    eta_rad: Sequence[float] = (0.0, 0.0, 0.0)
    thrust_n: float = 0.0

    @staticmethod
    def hover(position_m=(0.0, 0.0, 0.5), yaw_rad: float = 0.0) -> "Setpoint":
        return Setpoint("position", position_m=tuple(position_m), yaw_rad=yaw_rad)

    def fill(self, c_sp) -> None:
        if self.mode not in MODES:
            raise ValueError(f"setpoint.mode: unknown mode {self.mode!r} (one of {sorted(MODES)})")
        c_sp.mode = MODES[self.mode]
        for name in ("position_m", "velocity_mps", "acceleration_mps2", "eta_rad"):
            getattr(c_sp, name)[0:3] = _vec(getattr(self, name), f"setpoint.{name}").tolist()
        c_sp.yaw_rad = float(self.yaw_rad)
        c_sp.thrust_n = float(self.thrust_n)


def input_problem(c_meas, c_sp, reads: Optional[int] = None) -> Optional[str]:
    """The core's reason for rejecting a filled measurement/setpoint pair, naming the first
    invalid field ("measurement.position_m[0]: |1.00e+30| > 1e4 limit"), or None if valid.
    ``reads`` (an ``hgdo_reads_t``, from ``lib.hgdo_step_reads`` before the step) limits the
    check to what that tick read; default every field."""
    message = ffi.new("char[]", 160)
    reads = lib.HGDO_READS_ALL if reads is None else reads
    if lib.hgdo_input_check_reads(c_meas, c_sp, reads, message, 160) == lib.HGDO_OK:
        return None
    return ffi.string(message).decode()


# ---- controller ----------------------------------------------------------------------------

class Controller:
    """One instance of the C controller (its memory is owned here).

    ``step`` runs one tick of the caller's ``tick_rate_hz`` clock; ``run_batch`` runs many
    ticks inside C on numpy structured arrays (see :func:`measurement_array`).
    """

    def __init__(self, params: Optional[Params] = None):
        self._c = ffi.new("hgdo_controller_t *")
        self._meas = ffi.new("hgdo_measurement_t *")
        self._sp = ffi.new("hgdo_setpoint_t *")
        self._out = ffi.new("hgdo_output_t *")
        self._out_view = np.frombuffer(ffi.buffer(self._out), dtype=OUTPUT_DTYPE)
        params = Params.preset("crazyflie") if params is None else params
        validate(params)
        status = lib.hgdo_init(self._c, params_to_c(params))
        if status != lib.HGDO_OK:  # pragma: no cover - validate() already passed
            raise HgdoError(f"hgdo_init failed: {STATUS_TEXT.get(status, status)}")
        self._params = params

    @property
    def params(self) -> Params:
        return self._params

    def set_params(self, params: Params) -> None:
        """Change parameters in flight (states kept); invalid ones raise and change nothing."""
        validate(params)
        status = lib.hgdo_set_params(self._c, params_to_c(params))
        if status != lib.HGDO_OK:  # pragma: no cover
            raise HgdoError(f"hgdo_set_params failed: {STATUS_TEXT.get(status, status)}")
        self._params = params

    def reset(self) -> None:
        """Back to the start state (observers, filters, held commands); the output too."""
        lib.hgdo_reset(self._c)
        ffi.memmove(self._out, b"\0" * ffi.sizeof("hgdo_output_t"), ffi.sizeof("hgdo_output_t"))

    def output_view(self) -> np.void:
        """The live output struct (fields by name: ``v["motor"]``); every step rewrites it."""
        return self._out_view[0]

    def step(self, measurement: Measurement, setpoint: Setpoint, tick: int,
             check: bool = True, copy: bool = True):
        """One tick. Returns a copy of the output struct as a numpy record (``out.motor``,
        ``out.dhat1_mps2``, ...), or with ``copy=False`` nothing (read :meth:`output_view`).
        With ``check`` (default), a tick rejected by the core's input validation raises
        InputError naming the bad field; the safe output is ``e.output``."""
        if not isinstance(measurement, Measurement) or not isinstance(setpoint, Setpoint):
            raise TypeError("step(measurement: Measurement, setpoint: Setpoint, tick: int)")
        measurement.fill(self._meas)
        setpoint.fill(self._sp)
        return self._step_filled(int(tick), check, copy)

    def step_arrays(self, measurement: np.ndarray, setpoint: np.ndarray, tick: int,
                    check: bool = True) -> np.record:
        """Like :meth:`step` with one-element records of MEASUREMENT_DTYPE/SETPOINT_DTYPE."""
        ffi.buffer(self._meas)[:] = _as_record_bytes(measurement, MEASUREMENT_DTYPE)
        ffi.buffer(self._sp)[:] = _as_record_bytes(setpoint, SETPOINT_DTYPE)
        return self._step_filled(int(tick), check, True)

    def _step_filled(self, tick: int, check: bool, copy: bool):
        if not 0 <= tick <= 0xFFFFFFFF:
            raise ValueError(f"tick: must be in 0..2^32-1, got {tick}")
        reads = lib.hgdo_step_reads(self._c, self._sp.mode, tick) if check else None
        status = lib.hgdo_step(self._c, self._meas, self._sp, tick, self._out)
        if check and status != lib.HGDO_OK:
            raise self._error(status, self._out_view.copy().view(np.recarray)[0], reads)
        if check and reads != lib.HGDO_READS_ALL:
            # the core read only part of the inputs (a steady position-mode tick): a bad field
            # it did not read is still the caller's mistake, and says so
            detail = input_problem(self._meas, self._sp)
            if detail is not None:
                raise InputError(f"bad input not read on this tick: {detail} (the core held its "
                                 f"output; the next tick that reads the field faults)",
                                 self._out_view.copy().view(np.recarray)[0],
                                 detail.partition(":")[0])
        if copy:
            return self._out_view.copy().view(np.recarray)[0]
        return None

    def _error(self, status: int, out, reads: Optional[int] = None) -> HgdoError:
        text = STATUS_TEXT.get(status, f"status {status}")
        if status == lib.HGDO_ERR_INPUT:
            detail = input_problem(self._meas, self._sp, reads) or "rejected"
            field = detail.partition(":")[0]
            return InputError(f"hgdo_step rejected its input: {detail} ({text})", out, field)
        return InputError(f"hgdo_step failed: {text}", out)

    def run_batch(self, measurements: np.ndarray, setpoints: np.ndarray,
                  first_tick: int = 1) -> np.ndarray:
        """Run len(measurements) consecutive ticks inside C (first_tick, first_tick + 1, ...).

        Inputs are structured arrays of MEASUREMENT_DTYPE / SETPOINT_DTYPE (see
        :func:`measurement_array`); returns an OUTPUT_DTYPE array, one output per tick.
        Ticks the core rejects keep their status in ``out["status"]`` (no exception).
        """
        meas = _as_struct_array(measurements, MEASUREMENT_DTYPE, "measurements")
        sps = _as_struct_array(setpoints, SETPOINT_DTYPE, "setpoints")
        if meas.shape != sps.shape:
            raise ValueError(f"measurements and setpoints differ in length: "
                             f"{meas.shape[0]} vs {sps.shape[0]}")
        n = meas.shape[0]
        if not 0 <= first_tick and first_tick + n <= 0x100000000:
            raise ValueError("first_tick: ticks must stay in 0..2^32-1")
        outputs = np.zeros(n, dtype=OUTPUT_DTYPE)
        if n == 0:
            return outputs
        outputs[0] = self._out_view[0]  # ticks that skip a loop keep the previous output
        lib.hgdo_run_batch(self._c,
                           ffi.cast("hgdo_measurement_t *", ffi.from_buffer(meas)),
                           ffi.cast("hgdo_setpoint_t *", ffi.from_buffer(sps)),
                           first_tick, n,
                           ffi.cast("hgdo_output_t *", ffi.from_buffer(outputs)))
        self._out_view[0] = outputs[-1]
        return outputs


def _as_struct_array(values, dtype: np.dtype, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype != dtype:
        raise TypeError(f"{name}: expected a structured array of the hgdo dtype "
                        f"(use hgdo.{'measurement' if 'meas' in name else 'setpoint'}_array)")
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def _as_record_bytes(value, dtype: np.dtype) -> bytes:
    arr = np.asarray(value)
    if arr.dtype != dtype or arr.size != 1:
        raise TypeError(f"expected one record of dtype {dtype}")
    return arr.reshape(1).tobytes()


def measurement_array(position_m, velocity_mps, eta_rad, gyro_radps) -> np.ndarray:
    """Structured array of n measurements from (n, 3) arrays."""
    cols = {"position_m": position_m, "velocity_mps": velocity_mps, "eta_rad": eta_rad,
            "gyro_radps": gyro_radps}
    return _fill_array(MEASUREMENT_DTYPE, cols, "measurement")


def setpoint_array(n: int, mode="position", position_m=None, velocity_mps=None,
                   acceleration_mps2=None, yaw_rad=None, eta_rad=None,
                   thrust_n=None) -> np.ndarray:
    """Structured array of n setpoints; omitted columns are zero, mode a name or int array."""
    arr = np.zeros(n, dtype=SETPOINT_DTYPE)
    if isinstance(mode, str):
        if mode not in MODES:
            raise ValueError(f"setpoint.mode: unknown mode {mode!r} (one of {sorted(MODES)})")
        arr["mode"] = MODES[mode]
    else:
        arr["mode"] = np.asarray(mode, dtype=np.int32)
    cols = {"position_m": position_m, "velocity_mps": velocity_mps,
            "acceleration_mps2": acceleration_mps2, "yaw_rad": yaw_rad, "eta_rad": eta_rad,
            "thrust_n": thrust_n}
    return _fill_array(SETPOINT_DTYPE, {k: v for k, v in cols.items() if v is not None},
                       "setpoint", arr)


def _fill_array(dtype, cols: dict, prefix: str, arr: Optional[np.ndarray] = None) -> np.ndarray:
    n = None if arr is None else arr.shape[0]
    for name, values in cols.items():
        values = np.asarray(values, dtype=np.float64)
        if n is None:
            n = values.shape[0]
        shape = (n,) + dtype[name].shape
        if values.shape != shape:
            raise ValueError(f"{prefix}.{name}: expected shape {shape}, got {values.shape}")
    if arr is None:
        arr = np.zeros(n, dtype=dtype)
    for name, values in cols.items():
        arr[name] = values
    return arr


__all__ = [
    "Controller", "Measurement", "Setpoint", "InputError", "measurement_array",
    "setpoint_array", "preset_params", "validate", "MEASUREMENT_DTYPE", "SETPOINT_DTYPE",
    "OUTPUT_DTYPE", "FLAGS", "MODES",
]
