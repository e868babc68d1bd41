"""Lockstep: the float32 C core against the independent float64 reference (hgdo.reference),
tick by tick, on the recorded inputs of full 40 s, 1 kHz closed-loop flights.

The inputs are what the C controller saw while flying the plant (so the flight is realistic:
saturation, mode of operation, noise); the reference replays them open loop and every output
field of every tick is compared.
"""
import numpy as np
import pytest

from hgdo import Controller, Params, sim
from hgdo.plant import PlantParams
from hgdo.reference import ReferenceController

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
    print(f"\nlockstep {case}: max |C - reference| per field over {n} ticks")
    for name, value in worst.items():
        tol = TOLERANCE[name] * CASE_SCALE.get(case, {}).get(name, 1.0)
        print(f"  {name:<22s} {value:.3g}  (tolerance {tol:g})")
    # the flight exercised the controller: both loops ran, the observer saw a real disturbance
    assert np.abs(ref_out["dhat1_mps2"]).max() > 0.1
    assert set(TOLERANCE) == set(c_out.dtype.names) - {"status", "event_flags"}
