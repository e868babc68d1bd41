"""The airframe the X mixer (csrc/hgdo_mixer.c) allocates for, as numbers an integrator can use.

Body frame: x forward, y left, z up (the firmware's). Motors in the firmware's order M1..M4,
clockwise seen from above: M1 front-right, M2 rear-right, M3 rear-left, M4 front-left, each at
(+-a, +-a) with a = arm_length_m / sqrt(2). M1 and M3 react -z (their rotors turn
counter-clockwise seen from above), M2 and M4 react +z (clockwise). The core's output
``motor[i]`` is a normalised force: ``motor[i] * motor_thrust_max_n`` newtons.
``tests/test_integration_api.py`` checks these constants against the wrench the C mixer
reports it applied.
"""
from __future__ import annotations

import math

import numpy as np

MOTOR_NAMES = ("M1", "M2", "M3", "M4")
# (x, y) of each motor in units of a = arm_length_m / sqrt(2)
MOTOR_XY_SIGN = ((+1.0, -1.0), (-1.0, -1.0), (-1.0, +1.0), (+1.0, +1.0))
# z of each rotor's reaction torque per newton of thrust, in units of kappa
# (thrust_to_torque_m): -1 = the rotor turns counter-clockwise seen from above
REACTION_YAW_SIGN = (-1.0, +1.0, -1.0, +1.0)


def motor_positions_m(arm_length_m: float) -> np.ndarray:
    """(4, 3) motor positions in the body frame [m], M1..M4."""
    a = arm_length_m / math.sqrt(2.0)
    return np.array([[sx * a, sy * a, 0.0] for sx, sy in MOTOR_XY_SIGN])


def motor_forces_n(motor, params) -> np.ndarray:
    """The core's normalised motor commands (``out.motor``) as forces [N]."""
    return np.asarray(motor, dtype=np.float64) * params.motor_thrust_max_n


def wrench_from_forces(forces_n, params):
    """(thrust [N], body torque [N m]) of four motor forces on the X airframe of ``params``:
    tau = sum r_i x (0, 0, F_i) + kappa sum yaw_sign_i F_i e_z."""
    forces = np.asarray(forces_n, dtype=np.float64)
    r = motor_positions_m(params.arm_length_m)
    torque = np.array([np.sum(r[:, 1] * forces), -np.sum(r[:, 0] * forces),
                       params.thrust_to_torque_m * np.dot(REACTION_YAW_SIGN, forces)])
    return float(forces.sum()), torque
