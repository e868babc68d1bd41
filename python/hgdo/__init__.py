"""hgdo: high-gain disturbance observer + sliding mode control for the Crazyflie 2.1.

The controller is the float32 C core (csrc/), driven through cffi; ``hgdo.controller.reference``
is an independent float64 model of the same equations and ``hgdo.simulation.plant`` the
nonlinear rigid body used as truth in simulation.

Subpackages by concern, each importing only those above it:
``controller`` (bindings, params, float64 reference) <- ``simulation`` (plant, closed loop, C
fast loop, scenarios, paper reproduction, Monte Carlo) <- ``crazyflie`` (host build of the
firmware adapter, radio link, hgdo-fly, the simulated Crazyflie) <- ``bench`` and ``cli`` (the
command-line entry points). The flat module paths of earlier releases (``hgdo.sim``,
``hgdo.plant``, ``hgdo.firmware``, ...) still import: they are the same module objects.
"""
import importlib
import importlib.abc
import importlib.util
import sys

from .controller.params import HgdoError, ParamError, Params
from .controller.core import (FLAGS, MEASUREMENT_DTYPE, MODES, OUTPUT_DTYPE, SETPOINT_DTYPE,
                              Controller, InputError, Measurement, Setpoint, measurement_array,
                              setpoint_array, validate)
from .controller.arrays import ControllerArray, bind_step, step_into

__version__ = "0.1.0"

__all__ = [
    "Controller", "Params", "Measurement", "Setpoint", "HgdoError", "ParamError", "InputError",
    "measurement_array", "setpoint_array", "validate", "FLAGS", "MODES", "MEASUREMENT_DTYPE",
    "SETPOINT_DTYPE", "OUTPUT_DTYPE", "ControllerArray", "bind_step", "step_into",
]

# old flat path -> where the module lives now (hgdo.sim is the hgdo-sim command, which also
# re-exports the closed loop, as the old hgdo.sim held both)
OLD_PATHS = {
    "core": "controller.core", "params": "controller.params",
    "reference": "controller.reference",
    "plant": "simulation.plant", "sim": "cli.sim", "fastsim": "simulation.fastsim",
    "scenarios": "simulation.scenarios", "dryden": "simulation.dryden",
    "paper": "simulation.paper", "montecarlo": "simulation.montecarlo",
    "firmware": "crazyflie.firmware", "crazyflie_link": "crazyflie.link",
    "crtp_toc": "crazyflie.crtp_toc", "crtp_planner": "crazyflie.crtp_planner",
    "fly": "crazyflie.fly", "sitl": "crazyflie.sitl",
}


class _OldPathFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``import hgdo.plant`` gives the module object of ``hgdo.simulation.plant`` itself (not a
    copy), so attribute reads and writes through either path agree."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, tail = fullname.partition(".")
        if head == __name__ and tail in OLD_PATHS:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return importlib.import_module(f"{__name__}.{OLD_PATHS[spec.name.partition('.')[2]]}")

    def exec_module(self, module):
        pass

    def get_code(self, fullname):
        # ``python -m hgdo.sim``: run the module that lives at the new path as __main__
        target = f"{__name__}.{OLD_PATHS[fullname.partition('.')[2]]}"
        return compile(f"import runpy\nrunpy.run_module({target!r}, run_name='__main__', "
                       "alter_sys=True)\n", f"<{fullname}: {target}>", "exec")


def __getattr__(name):
    # ``import hgdo; hgdo.core.lib``: the old paths are attributes too (the old __init__
    # imported core and params), loaded on first use
    if name in OLD_PATHS:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if not any(isinstance(f, _OldPathFinder) for f in sys.meta_path):
    sys.meta_path.append(_OldPathFinder())
