"""Lockstep: the float32 C core against the independent float64 reference (hgdo.reference),
tick by tick, on the recorded inputs of full 40 s, 1 kHz closed-loop flights.

The inputs are what the C controller saw while flying the plant (so the flight is realistic:
saturation, mode of operation, noise); the reference replays them open loop and every output
field of every tick is compared.
"""
import numpy as np
import pytest

from hgdo import Controller, Params, Setpoint, sim
from hgdo.controller.core import lib
from hgdo.simulation.plant import PlantParams
from hgdo.controller.reference import ReferenceController

DURATION_S = 40.0

# Absolute tolerances per output field, C (float32) vs reference (float64). float32 resolves
# 6e-8 relative. On replayed inputs HGDO + SMC is an integrator (the plant no longer closes the
# loop), so rounding in dhat1 random-walks slowly (~2e-6 m/s^2 per second here); the bounds
# hold for the 40 s flights. "seen" = max over both flights when the test was written.
TOLERANCE = {
    # motor = F/fmax: rounding of the allocation plus the thrust error below / (4 fmax);
    # seen 5.3e-6
    "motor": 2e-5,
    "thrust_n": 5e-6,            # m |u|: u1's error (below) times m = 0.028; seen 2.3e-6
    "torque_nm": 2e-8,           # J u2 with dhat2's error below times J ~1.4e-5; seen 1.1e-8
    "thrust_cmd_n": 5e-6,        # as thrust_n; seen 2.2e-6
    "torque_cmd_nm": 2e-8,       # as torque_nm; seen 1.1e-8
    # SPEC 3's figure, 1e-4 m/s^2: the increment c (x+ - x), c = 63 1/s, on velocities
    # resolved to ~1e-8 m/s, and the slow random walk above; seen 7.9e-5
    "dhat1_mps2": 1e-4,
    # SPEC 3's figure, 2e-3 rad/s^2: c = 316 1/s on Euler rates resolved to ~5e-8 rad/s,
    # plus the applied torque's rounding divided by J; seen 7.9e-4
    "dhat2_radps2": 2e-3,
    # e' + lambda e: one ulp of values up to ~0.5 m/s is 3e-8; seen 7.5e-9 (at |s1| = 0.17)
    "s1": 5e-8,
    "s2": 1e-5,                  # x3d' - x4 with rates resolved to 1e-7; seen 1.6e-6
    "u1_mps2": 2e-4,             # carries dhat1's error plus rounding of 9.81; seen 7.9e-5
    "eta_cmd_rad": 5e-6,         # atan2 of u1: at most u1's error / 9.81; seen 1.5e-7
    "eta_ref_rad": 5e-6,         # follows eta_cmd through a unit-gain filter; seen 1.3e-7
    "eta_ref_dot_radps": 2e-5,   # wn = 40 times the reference's error; seen 1.6e-6
    # wn^2 = 1600 times the float32 resolution of the filter offset (~3e-8 rad): 5e-5, and
    # the command's error above; seen 7.7e-5
    "eta_ref_ddot_radps2": 5e-4,
    "eta_dot_radps": 1e-6,       # H(eta) w with w ~1 rad/s: a few ulp; seen 7.4e-8
}


# The ESO stores the estimate of x itself and corrects with the innovation x - x_predicted,
# a cancellation float32 resolves to ~6e-8 rad/s, multiplied by l2 = 3.5 and integrated by
# l3 = 29 1/s (eps = 0.04 at 500 Hz): its estimates differ ~4x more (seen: dhat2 3.8e-3,
# dhat1 1.3e-4, torque 5.4e-8); everything downstream of them gets the same allowance.
ESO_SCALE = {name: 4.0 for name in ("dhat1_mps2", "dhat2_radps2", "u1_mps2", "torque_nm",
                                    "torque_cmd_nm", "thrust_n", "thrust_cmd_n", "motor")}
CASE_SCALE = {"eso": ESO_SCALE}


def record_flight(params, plant_params, **kwargs):
    flight = sim.fly(params, plant_params, DURATION_S, sim.lemniscate, record_inputs=True,
                     **kwargs)
    return flight


CASES = {
    # the paper's gains on the paper's vehicle, sinusoidal disturbance (the main scenario)
    "paper": lambda: (Params.preset("paper"), PlantParams.paper(),
                      dict(force_fn=sim.sinusoidal_force(PlantParams.paper().mass))),
    # the Crazyflie preset on the realistic plant: motor lag in the plant and in the
    # observer's motor model, drag, 100 Hz state estimate, sensor noise
    "crazyflie": lambda: (Params.preset("crazyflie"), PlantParams.crazyflie(),
                          dict(force_fn=sim.sinusoidal_force(PlantParams.crazyflie().mass),
                               state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=7)),
    # the baselines of SPEC 8 on the paper's scenario: the UDE with the paper's start (its
    # (x - z)/tau form carries float32 cancellation) and the extended-state observer
    "ude_paper": lambda: (Params.preset("paper").replace(observer="ude_paper", eps1=0.04,
                                                         eps2=0.04), PlantParams.paper(),
                          dict(force_fn=sim.sinusoidal_force(PlantParams.paper().mass))),
    "eso": lambda: (Params.preset("paper").replace(observer="eso", eps1=0.04, eps2=0.04),
                    PlantParams.paper(),
                    dict(force_fn=sim.sinusoidal_force(PlantParams.paper().mass))),
}


def assert_outputs_match(case, c_out, ref_out):
    """Statuses and flags equal on every tick, every other field within its tolerance (times
    the case's scale); prints the worst difference per field."""
    np.testing.assert_array_equal(c_out["status"], ref_out["status"])
    np.testing.assert_array_equal(c_out["event_flags"], ref_out["event_flags"])
    worst = {}
    for name in c_out.dtype.names:
        if name in ("status", "event_flags"):
            continue
        diff = np.abs(c_out[name].astype(np.float64) - ref_out[name])
        worst[name] = float(diff.max())
        tol = TOLERANCE[name] * CASE_SCALE.get(case, {}).get(name, 1.0)
        assert worst[name] <= tol, (
            f"{case}: {name} differs by {worst[name]:.3g} (tolerance {tol:g}) at tick "
            f"{int(np.unravel_index(diff.argmax(), diff.shape)[0]) + 1}")
    print(f"\nlockstep {case}: max |C - reference| per field over {len(c_out)} ticks")
    for name, value in worst.items():
        tol = TOLERANCE[name] * CASE_SCALE.get(case, {}).get(name, 1.0)
        print(f"  {name:<22s} {value:.3g}  (tolerance {tol:g})")


@pytest.mark.parametrize("case", sorted(CASES))
def test_c_matches_reference_over_a_40_s_flight(case):
    params, plant_params, kwargs = CASES[case]()
    flight = record_flight(params, plant_params, **kwargs)
    n = int(DURATION_S * params.tick_rate_hz)
    assert flight.measurements.shape == (n,)

    c_out = Controller(params).run_batch(flight.measurements, flight.setpoints, first_tick=1)
    # replaying the recorded inputs through the C batch reproduces the flight bit for bit
    np.testing.assert_array_equal(c_out["motor"], flight.motor.astype(np.float32))
    ref_out = ReferenceController(params).run(flight.measurements, flight.setpoints,
                                              first_tick=1)

    assert_outputs_match(case, c_out, ref_out)
    # the flight exercised the controller: both loops ran, the observer saw a real disturbance
    assert np.abs(ref_out["dhat1_mps2"]).max() > 0.1
    assert set(TOLERANCE) == set(c_out.dtype.names) - {"status", "event_flags"}


# ---- the position loop's clamps, engaged ----------------------------------------------------

# Jumps of 5-18 m between waypoints every 3 s from a hover at (0, 0, 0.5): far sideways (tilt
# cone), far above (thrust clamp), far below (u_z floor), mostly several at once. None of the
# flights above engages the floor or the cone at all. The first jump is at t = 0: a still hover
# replayed open loop turns float32 rounding into a bias that the HGDO + SMC integrator ramps
# (seen 7.5e-5 m/s^2 per second of hover with the motor dead zone of branch core-safety), which
# would measure the hover, not the clamps.
CLAMP_START = (0.0, 0.0, 0.5)
CLAMP_WAYPOINTS = [(5.0, -4.0, 0.5), (5.0, -4.0, 10.0), (-3.0, 2.0, -8.0), (3.0, 3.0, 6.0),
                   (-4.0, -2.0, -6.0), (0.0, 0.0, 0.5), (0.0, 0.0, 0.5)]
# the last waypoint is held for two periods: the crazyflie preset retuned for motor lag up to
# 150 ms (issue 13) comes back from 8.8 m away in about 5 s (0.43 m after 5 s, 0.1 m after 6 s)
CLAMP_PERIOD_S = 3.0
# s1 = e' + lambda e reaches |s1| = 45 m/s here, where one float32 ulp is 3.8e-6: the table's
# 5e-8 is stated for |s1| <= 0.5 m/s, so this case gets the same few-ulp budget at its own
# magnitude (x400 -> 2e-5; seen 5.7e-6). Every other field keeps the table's tolerance (the
# closest: eta_ref_ddot seen 3.8e-4 of 5e-4).
CASE_SCALE["clamps"] = {"s1": 400.0}
# fraction of outer (position-loop) ticks with each clamp engaged; seen: floor 0.352, cone
# 0.333, thrust clamp 0.363 (retuned preset). The bound asks for a good fraction, not the exact figure.
MIN_CLAMP_FRACTION = 0.10


def clamp_waypoints(t: float):
    index = min(int(t // CLAMP_PERIOD_S), len(CLAMP_WAYPOINTS) - 1)
    return Setpoint("position", position_m=CLAMP_WAYPOINTS[index])


def test_position_clamps_engage_in_lockstep_with_large_position_errors():
    params = Params.preset("crazyflie")
    duration = CLAMP_PERIOD_S * len(CLAMP_WAYPOINTS)
    flight = sim.fly(params, PlantParams.crazyflie(), duration, clamp_waypoints,
                     start_position=CLAMP_START, record_inputs=True)
    c_out = Controller(params).run_batch(flight.measurements, flight.setpoints, first_tick=1)
    ref_out = ReferenceController(params).run(flight.measurements, flight.setpoints,
                                              first_tick=1)
    assert_outputs_match("clamps", c_out, ref_out)

    flags = c_out["event_flags"]
    outer = (flags & lib.HGDO_FLAG_OUTER_RAN) != 0
    # every 10th tick, plus tick 1 (the first position-mode tick runs off the grid)
    assert outer.sum() == int(duration * params.outer_rate_hz) + 1
    fractions = {name: float(((flags & getattr(lib, f"HGDO_FLAG_{name}")) != 0)[outer].mean())
                 for name in ("UZ_FLOOR", "TILT_LIMIT", "THRUST_LIMIT")}
    print("fraction of outer ticks with the clamp engaged:", fractions)
    for name, fraction in fractions.items():
        assert fraction >= MIN_CLAMP_FRACTION, (name, fraction)
    # when engaged, the geometry holds on every such tick (C outputs; the reference agrees)
    u = c_out["u1_mps2"].astype(np.float64)
    floor = outer & ((flags & lib.HGDO_FLAG_UZ_FLOOR) != 0)
    np.testing.assert_array_equal(u[floor, 2], np.float32(params.uz_min_mps2))
    cone = outer & ((flags & lib.HGDO_FLAG_TILT_LIMIT) != 0)
    tilt = np.arctan2(np.hypot(u[cone, 0], u[cone, 1]), u[cone, 2])
    np.testing.assert_allclose(tilt, params.tilt_max_rad, atol=2e-6)  # float32 atan2/tan
    clamp = outer & ((flags & lib.HGDO_FLAG_THRUST_LIMIT) != 0)
    thrust = c_out["thrust_cmd_n"][clamp]
    assert np.all((thrust == np.float32(params.thrust_max_n))
                  | (thrust == np.float32(params.thrust_min_n)))
    # and the vehicle got back from 8.8 m away: within 0.5 m of the last waypoint after 6 s
    assert np.linalg.norm(flight.position[-1] - CLAMP_WAYPOINTS[-1]) < 0.5
