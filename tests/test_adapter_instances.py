"""Adapter self-struct: independent instances of the firmware adapter in one process.

Each FirmwareController(own_instance=True) owns its whole adapter state (controller, applied
and staged params, tunables, logs, yaw target). Two with different params flown side by side,
tick by tick, must give exactly what each gives flown alone; the firmware's static instance
(controllerOutOfTree*) is untouched by them. Exact equality, no tolerance: the same C on the
same inputs is deterministic, so any difference is shared state.
"""
import math

import numpy as np

from hgdo import Params
from hgdo import firmware as fwm
from hgdo.core import Setpoint

# the crazyflie preset's eps1, the adapter's default (retuned presets move it)
CRAZYFLIE_EPS1 = np.float32(Params.preset("crazyflie").eps1)

TICKS = 1500
LOGS = ("hgdo.d1x", "hgdo.d1z", "hgdo.d2x", "hgdo.s1z", "hgdo.s2y", "hgdo.thrust", "hgdo.tqz",
        "hgdo.status", "hgdo.flags", "hgdo.nBadIn", "hgdo.nRejPar")


def make(own, eps1=None, preset="crazyflie"):
    fw = fwm.FirmwareController(preset, own_instance=own)
    if eps1 is not None:
        fw.set_param("hgdo.eps1", eps1)
        fw.set_param("hgdo.k1z", 0.6)
    return fw


def drive(fw, tick):
    """A deterministic flight-like stream: tilting, yawing, climbing, with a NaN burst."""
    t = tick / 1000.0
    eta = (0.1 * math.sin(3 * t), -0.08 * math.cos(2 * t), 0.5 * math.sin(0.7 * t))
    pos = (0.05 * math.sin(t), 0.0, 0.5 + 0.1 * math.sin(0.5 * t))
    vel = (0.05 * math.cos(t), 0.0, 0.05 * math.cos(0.5 * t))
    fwm.fill_state(fw.state, fw.sensors, pos, vel, eta, (0.3 * math.cos(3 * t), 0.1, 0.2))
    if 700 <= tick < 720:
        fw.state.position.x = float("nan")
    fwm.fill_setpoint(fw.setpoint, Setpoint.hover((0.0, 0.0, 0.6)))
    fw.step(tick)
    return (tuple(fw.control.normalizedForces), tuple(fw.get_log(n) for n in LOGS))


def fly_alone(eps1):
    fw = make(True, eps1)
    return [drive(fw, k) for k in range(1, TICKS + 1)], fw


def test_two_instances_side_by_side_equal_each_alone():
    alone_a, _ = fly_alone(None)
    alone_b, _ = fly_alone(0.09)
    assert alone_a != alone_b  # the params differ enough to change the flight
    a, b = make(True), make(True, 0.09)
    static = make(False, 0.07)  # the firmware's instance, written to and flown as well
    side_a, side_b = [], []
    for k in range(1, TICKS + 1):
        side_a.append(drive(a, k))
        drive(static, k)
        side_b.append(drive(b, k))
    assert side_a == alone_a
    assert side_b == alone_b
    assert a.applied_params().eps1 == CRAZYFLIE_EPS1
    assert b.applied_params().eps1 == np.float32(0.09)
    assert static.applied_params().eps1 == np.float32(0.07)  # applied, not reset by a or b
    assert a.nonfinite_count() == b.nonfinite_count() == 0
    # the NaN burst was seen by each on its own (20 bad ticks), not counted twice
    assert a.get_log("hgdo.nBadIn") == b.get_log("hgdo.nBadIn") == 20


def test_a_rejected_write_and_a_preset_change_stay_in_their_instance():
    a, b = make(True), make(True)
    a.set_param("hgdo.eps1", -1.0)  # rejected: restored, counted in a only
    b.set_param("hgdo.preset", fwm.PRESETS["paper"])
    for k in (1, 2):
        drive(a, k)
        drive(b, k)
    assert a.get_param("hgdo.eps1") == CRAZYFLIE_EPS1 and a.get_log("hgdo.nRejPar") == 1
    assert b.get_log("hgdo.nRejPar") == 0
    assert b.applied_params().eps1 == np.float32(0.01)  # the paper preset's eps1
    assert a.applied_params().eps1 == CRAZYFLIE_EPS1
    # the read-only airframe constants: the firmware's macros unless set_airframe changed them
    assert a.get_param("hgdo.thrustMax") == b.get_param("hgdo.thrustMax") == fwm.THRUST_MAX_N
