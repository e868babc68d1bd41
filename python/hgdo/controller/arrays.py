"""Stepping the C core from Python at C speed: preallocated numpy records in and out.

``step_into(controller, measurement, setpoint, tick, output)`` steps once on three numpy
records, handed to C by address. ``bind_step(controller, measurement, setpoint, output)``
returns ``step(tick) -> status``: the
three numpy records (MEASUREMENT_DTYPE, SETPOINT_DTYPE, OUTPUT_DTYPE, one element each) are
handed to C once, by address (``ffi.from_buffer``); each call is then one cffi call of
``hgdo_step`` reading and writing them, no per-call struct conversion. Write the measurement
and setpoint fields in place between calls (``measurement["position_m"] = ...``), read the
output record after.

``ControllerArray(params, n)`` is n independent controllers (one ``Params`` for all or one
per vehicle) stepped together: ``step(measurements, setpoints, tick, outputs)`` on arrays of n
records (vehicles x fields) runs ``hgdo_step_many`` (hgdo_many.c), one C loop over the
vehicles: each vehicle's result is bit for bit what its own ``Controller`` would give.
Statuses are per vehicle in ``outputs["status"]`` (no exception: one bad vehicle does not stop
the others); the call returns how many were not ``HGDO_OK``.
"""
from __future__ import annotations

from typing import Callable, Sequence, Union

import numpy as np

from .clib import STATUS_TEXT, ffi, lib
from .core import MEASUREMENT_DTYPE, OUTPUT_DTYPE, SETPOINT_DTYPE, Controller
from .params import HgdoError, Params, params_to_c, validate

MAX_TICK = 0xFFFFFFFF


def _pointer(arr, dtype: np.dtype, ctype: str, name: str, n: int = None):
    """A C pointer into ``arr`` (no copy); arr must be a C-contiguous array of ``dtype``."""
    if not isinstance(arr, np.ndarray) or arr.dtype != dtype:
        raise TypeError(f"{name}: expected a numpy array of {ctype[:-2]} records "
                        f"(hgdo's dtype), got {type(arr).__name__} "
                        f"{getattr(arr, 'dtype', '')}")
    if not arr.flags.c_contiguous or not arr.flags.writeable:
        raise ValueError(f"{name}: the array must be C-contiguous and writeable")
    if n is not None and arr.size != n:
        raise ValueError(f"{name}: expected {n} records, got {arr.size}")
    return ffi.cast(ctype, ffi.from_buffer(arr))


def bind_step(controller: Controller, measurement: np.ndarray, setpoint: np.ndarray,
              output: np.ndarray) -> Callable[[int], int]:
    """``step(tick) -> status`` over the three records (see the module docstring). ``output``
    starts as the controller's current output (ticks that skip a loop keep its values). The
    controller's own ``output_view`` is not updated by the bound step."""
    m = _pointer(measurement, MEASUREMENT_DTYPE, "hgdo_measurement_t *", "measurement", 1)
    s = _pointer(setpoint, SETPOINT_DTYPE, "hgdo_setpoint_t *", "setpoint", 1)
    o = _pointer(output, OUTPUT_DTYPE, "hgdo_output_t *", "output", 1)
    output.reshape(-1)[0] = controller.output_view()
    c = controller._c
    step_c = lib.hgdo_step
    keep = (measurement, setpoint, output, controller)  # alive as long as the step is

    def step(tick: int, _keep=keep) -> int:
        return step_c(c, m, s, tick, o)  # cffi raises OverflowError for a tick out of uint32

    return step


def step_into(controller: Controller, measurement: np.ndarray, setpoint: np.ndarray, tick: int,
              output: np.ndarray) -> int:
    """One tick reading ``measurement``/``setpoint`` and writing ``output`` in place (records
    as for :func:`bind_step`, handed to C by address on this call); returns the status.
    ``output`` must hold the previous output (ticks that skip a loop keep its values)."""
    if not 0 <= tick <= MAX_TICK:
        raise ValueError(f"tick: must be in 0..2^32-1, got {tick}")
    return lib.hgdo_step(
        controller._c,
        _pointer(measurement, MEASUREMENT_DTYPE, "hgdo_measurement_t *", "measurement", 1),
        _pointer(setpoint, SETPOINT_DTYPE, "hgdo_setpoint_t *", "setpoint", 1), tick,
        _pointer(output, OUTPUT_DTYPE, "hgdo_output_t *", "output", 1))


class ControllerArray:
    """n independent controllers in one C array (see the module docstring)."""

    def __init__(self, params: Union[Params, Sequence[Params], None] = None, n: int = None):
        if params is None or isinstance(params, Params):
            if n is None or int(n) < 1:
                raise ValueError("n: the number of vehicles must be at least 1")
            params = [params or Params.preset("crazyflie")] * int(n)
        else:
            params = list(params)
            if n is not None and n != len(params):
                raise ValueError(f"n: {n} vehicles but {len(params)} parameter sets")
            if not params:
                raise ValueError("params: at least one vehicle")
        for i, p in enumerate(params):
            if not isinstance(p, Params):
                raise TypeError(f"params[{i}]: expected hgdo.Params, got {type(p).__name__}")
            validate(p)
        self.n = len(params)
        self._params = tuple(params)
        self._c = ffi.new("hgdo_controller_t[]", self.n)
        for i, p in enumerate(params):
            status = lib.hgdo_init(self._c + i, params_to_c(p))
            if status != lib.HGDO_OK:  # pragma: no cover - validate() already passed
                raise HgdoError(f"hgdo_init (vehicle {i}) failed: {STATUS_TEXT.get(status)}")

    @property
    def params(self):
        return self._params

    def reset(self) -> None:
        """Every vehicle back to its start state."""
        for i in range(self.n):
            lib.hgdo_reset(self._c + i)

    def outputs(self) -> np.ndarray:
        """A zeroed output array for ``step`` (what a fresh controller's output holds)."""
        return np.zeros(self.n, dtype=OUTPUT_DTYPE)

    def step(self, measurements: np.ndarray, setpoints: np.ndarray, tick: int,
             outputs: np.ndarray) -> int:
        """One tick of every vehicle; returns how many vehicles' status was not HGDO_OK."""
        if not 0 <= tick <= MAX_TICK:
            raise ValueError(f"tick: must be in 0..2^32-1, got {tick}")
        m = _pointer(measurements, MEASUREMENT_DTYPE, "hgdo_measurement_t *", "measurements",
                     self.n)
        s = _pointer(setpoints, SETPOINT_DTYPE, "hgdo_setpoint_t *", "setpoints", self.n)
        o = _pointer(outputs, OUTPUT_DTYPE, "hgdo_output_t *", "outputs", self.n)
        return lib.hgdo_step_many(self._c, m, s, tick, self.n, o)
