"""Controller parameters as a typed Python object (mirror of ``hgdo_params_t`` in csrc/hgdo.h).

The field names, order and units are those of the C struct; the bindings check at import that
the two agree. Presets come from the C core (``hgdo_params_preset``) so C, firmware and Python
share one copy of the numbers.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from .clib import STATUS_TEXT, ffi, lib

Vec3 = Tuple[float, float, float]

OBSERVERS = {"off": 0, "hgdo": 1, "ude": 2, "ude_paper": 3, "eso": 4}
DISCRETISATIONS = {"exact": 0, "euler": 1}
MIXERS = {"x": 0, "plus_paper": 1}
PRESETS = {"paper": 0, "crazyflie": 1}


class HgdoError(Exception):
    """Base class of the errors the hgdo package raises."""


class ParamError(HgdoError, ValueError):
    """An invalid parameter; ``.field`` names it, the message says why."""

    def __init__(self, field_name: str, reason: str):
        super().__init__(f"{field_name}: {reason}")
        self.field = field_name
        self.reason = reason


# Plausible range of every float field for a Crazyflie-class vehicle (5 g .. 1 kg), as the C
# core checks it (hgdo_param_ranges in csrc/hgdo_controller.c, beside each field in
# csrc/hgdo.h): name -> (lo, hi, zero_ok). Accepted: lo <= x <= hi, or x == 0 when zero_ok;
# denormals never. tests/test_params_properties.py checks that C and this table agree. The
# relations between fields (motor_thrust_min_n < motor_thrust_max_n, thrust_min_n <
# thrust_max_n <= 4 motor_thrust_max_n, Euler eps > dt/2, rates that divide) are checked too.
PARAM_RANGES = {
    "mass_kg": (0.005, 1.0, False),
    "inertia_kgm2": (1e-7, 1e-2, False),
    "gravity_mps2": (1.0, 20.0, False),
    "arm_length_m": (0.01, 0.5, False),
    "thrust_to_torque_m": (1e-4, 0.1, False),
    "motor_thrust_max_n": (0.01, 20.0, False),
    "motor_thrust_min_n": (0.0, 20.0, False),
    "thrust_min_n": (0.0, 80.0, False),
    "thrust_max_n": (0.01, 80.0, False),
    "plus_thrust_coeff": (1e-11, 1e-5, False),
    "plus_torque_coeff": (1e-13, 1e-6, False),
    "plus_arm_m": (0.01, 0.5, False),
    "lambda1": (1e-3, 1e3, False),
    "k1": (0.0, 1e3, False),
    "gain_l1": (0.0, 1e3, False),
    "mu1": (1e-3, 1e3, False),
    "lambda2": (1e-3, 1e3, False),
    "k2": (0.0, 1e4, False),
    "gain_l2": (0.0, 1e3, False),
    "mu2": (1e-3, 1e3, False),
    "uz_min_mps2": (0.01, 50.0, False),
    "tilt_max_rad": (0.01, 1.4, False),
    "ref_wn_radps": (0.1, 1e4, False),
    "eps1": (1e-4, 10.0, False),
    "eps2": (1e-4, 10.0, False),
    "dhat1_limit_mps2": (1e-3, 1e4, True),
    "dhat2_limit_radps2": (1e-3, 1e5, True),
    "motor_tau_s": (1e-4, 1.0, True),
}


def _vec3():
    return field(default=(0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Params:
    """All tunables of the controller, SI units (see the C header for each field's meaning).

    Build one with :meth:`preset` and change fields with :meth:`replace`; enumerations are
    given by name (``observer="off"``, ``mixer="plus_paper"``).
    """

    mass_kg: float = 0.0                      # m [kg]
    inertia_kgm2: Vec3 = _vec3()              # J diagonal [kg m^2]
    gravity_mps2: float = 0.0                 # g [m/s^2]
    arm_length_m: float = 0.0                 # centre to motor [m]
    thrust_to_torque_m: float = 0.0           # kappa [m]
    motor_thrust_max_n: float = 0.0           # one motor at command 1 [N]
    motor_thrust_min_n: float = 0.0           # dead zone: less produces 0 (PWM 0) [N]
    thrust_min_n: float = 0.0                 # collective command clamp [N]
    thrust_max_n: float = 0.0                 # collective command clamp [N]
    plus_thrust_coeff: float = 0.0            # kT, "+" mixer [N s^2]
    plus_torque_coeff: float = 0.0            # kQ, "+" mixer [N m s^2]
    plus_arm_m: float = 0.0                   # l, "+" mixer [m]
    lambda1: Vec3 = _vec3()                   # [1/s]
    k1: Vec3 = _vec3()                        # [m/s^2]
    gain_l1: Vec3 = _vec3()                   # L1 [1/s]
    mu1: Vec3 = _vec3()                       # [m/s]
    lambda2: Vec3 = _vec3()                   # [1/s]
    k2: Vec3 = _vec3()                        # [rad/s^2]
    gain_l2: Vec3 = _vec3()                   # L2 [1/s]
    mu2: Vec3 = _vec3()                       # [rad/s]
    uz_min_mps2: float = 0.0                  # [m/s^2]
    tilt_max_rad: float = 0.0                 # [rad]
    ref_wn_radps: float = 0.0                 # reference filter wn [rad/s]
    eps1: float = 0.0                         # HGDO time constant, position [s]
    eps2: float = 0.0                         # HGDO time constant, attitude [s]
    dhat1_limit_mps2: float = 0.0             # 0 = no clamp [m/s^2]
    dhat2_limit_radps2: float = 0.0           # 0 = no clamp [rad/s^2]
    motor_tau_s: float = 0.0                  # observer's motor model, 0 = off [s]
    observer: str = "hgdo"                    # "hgdo" | "off" (SMC only) | "ude" | "ude_paper" | "eso"
    discretisation: str = "exact"             # "exact" | "euler"
    mixer: str = "x"                          # "x" | "plus_paper"
    tick_rate_hz: int = 1000
    outer_rate_hz: int = 100
    inner_rate_hz: int = 500
    fault_hold_ticks: int = 50

    @staticmethod
    def preset(name: str = "crazyflie") -> "Params":
        """The named preset: ``"paper"`` (Table 1, signs resolved) or ``"crazyflie"``."""
        return preset_params(name)  # the numbers live in the C core

    def replace(self, **changes) -> "Params":
        """A copy with some fields changed; unknown names raise ParamError."""
        names = {f.name for f in dataclasses.fields(self)}
        for key in changes:
            if key not in names:
                raise ParamError(key, f"no such parameter (known: {', '.join(sorted(names))})")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def coded(self) -> dict:
        """Field values as the C struct stores them (enumerations as integers).

        Raises ParamError for an unknown enumeration name or a wrongly shaped vector.
        """
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            table = {"observer": OBSERVERS, "discretisation": DISCRETISATIONS,
                     "mixer": MIXERS}.get(f.name)
            if table is not None:
                if value not in table:
                    raise ParamError(f.name, f"unknown value {value!r} (one of {sorted(table)})")
                value = table[value]
            elif f.type == "Vec3" or isinstance(value, (tuple, list)):
                try:
                    value = tuple(float(v) for v in value)
                except (TypeError, ValueError):
                    raise ParamError(f.name, f"expected 3 numbers, got {value!r}") from None
                if len(value) != 3:
                    raise ParamError(f.name, f"expected 3 numbers, got {len(value)}")
            elif f.type == "int":
                if isinstance(value, bool) or not float(value).is_integer():
                    raise ParamError(f.name, f"expected an integer, got {value!r}")
                value = int(value)
            else:
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ParamError(f.name, f"expected a number, got {value!r}") from None
            out[f.name] = value
        return out

    @staticmethod
    def from_coded(values: dict) -> "Params":
        """Inverse of :meth:`coded`."""
        decoded = dict(values)
        for name, table in (("observer", OBSERVERS), ("discretisation", DISCRETISATIONS),
                            ("mixer", MIXERS)):
            inverse = {v: k for k, v in table.items()}
            decoded[name] = inverse.get(int(decoded[name]), str(decoded[name]))
        for key, value in decoded.items():
            if isinstance(value, (list, tuple)):
                decoded[key] = tuple(float(v) for v in value)
        return Params(**decoded)

    def dt_outer(self) -> float:
        return 1.0 / self.outer_rate_hz

    def dt_inner(self) -> float:
        return 1.0 / self.inner_rate_hz


def is_finite_number(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


# ---- the C struct (hgdo_params_t) --------------------------------------------------------

def params_to_c(params: Params):
    """A new ``hgdo_params_t`` filled from ``params`` (types and shapes checked)."""
    if not isinstance(params, Params):
        raise TypeError(f"expected hgdo.Params, got {type(params).__name__}")
    c_params = ffi.new("hgdo_params_t *")
    for name, value in params.coded().items():
        try:
            if isinstance(value, tuple):
                getattr(c_params, name)[0:3] = list(value)
            else:
                setattr(c_params, name, value)
        except OverflowError:
            raise ParamError(name, f"value {value!r} does not fit the C field") from None
    return c_params


def params_from_c(c_params) -> Params:
    def shortest(x):
        # the shortest decimal that rounds to the same float32 (0.028, not 0.0280000008...)
        return float(str(np.float32(x))) if isinstance(x, float) else x

    values = {}
    for name, fld in ffi.typeof("hgdo_params_t").fields:
        value = getattr(c_params, name)
        if fld.type.kind == "array":
            values[name] = tuple(shortest(float(v)) for v in value)
        else:
            values[name] = shortest(value)
    return Params.from_coded(values)


def preset_params(name: str) -> Params:
    if name not in PRESETS:
        raise ParamError("preset", f"unknown preset {name!r} (one of {sorted(PRESETS)})")
    c_params = ffi.new("hgdo_params_t *")
    status = lib.hgdo_params_preset(c_params, PRESETS[name])
    if status != lib.HGDO_OK:  # pragma: no cover - PRESETS mirrors the C enum
        raise HgdoError(f"hgdo_params_preset({name!r}) failed: {STATUS_TEXT.get(status)}")
    return params_from_c(c_params)


def validate(params: Params) -> None:
    """Raise ParamError (naming the field) unless the C core accepts ``params``."""
    c_params = params_to_c(params)
    message = ffi.new("char[]", 160)
    if lib.hgdo_params_check(c_params, message, 160) != lib.HGDO_OK:
        text = ffi.string(message).decode()
        name, _, reason = text.partition(": ")
        raise ParamError(name, reason or text)
