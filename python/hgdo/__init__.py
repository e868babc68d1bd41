"""hgdo: high-gain disturbance observer + sliding mode control for the Crazyflie 2.1.

The controller is the float32 C core (csrc/), driven through cffi; ``hgdo.reference`` is an
independent float64 model of the same equations and ``hgdo.plant`` the nonlinear rigid body
used as truth in simulation.
"""
from .params import HgdoError, ParamError, Params
from .core import (FLAGS, MEASUREMENT_DTYPE, MODES, OUTPUT_DTYPE, SETPOINT_DTYPE, Controller,
                   InputError, Measurement, Setpoint, measurement_array, setpoint_array,
                   validate)

__version__ = "0.1.0"

__all__ = [
    "Controller", "Params", "Measurement", "Setpoint", "HgdoError", "ParamError", "InputError",
    "measurement_array", "setpoint_array", "validate", "FLAGS", "MODES", "MEASUREMENT_DTYPE",
    "SETPOINT_DTYPE", "OUTPUT_DTYPE",
]
