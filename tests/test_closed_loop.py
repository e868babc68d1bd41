"""Closed loop: the float32 C controller flying the float64 rigid-body plant (SPEC 2) at 1 kHz.

Paper preset on the paper's vehicle (no motor lag, no drag), so the only disturbances are the
ones each test injects and the results can be compared with closed forms.
"""
import math

import numpy as np
import pytest

from hgdo import Params, sim
from hgdo.simulation.plant import PlantParams

PLANT = PlantParams.paper()
PAPER = Params.preset("paper")
PUSH = np.array([0.3, -0.2, 0.25])  # constant disturbance acceleration [m/s^2]


@pytest.fixture(scope="module")
def hover_push():
    """30 s hover at [0, 0, 0.5] under a constant force m * PUSH, with and without HGDO."""
    flights = {}
    for name, params in (("hgdo", PAPER), ("smc", PAPER.replace(observer="off"))):
        flights[name] = sim.fly(params, PLANT, 30.0, sim.hover((0.0, 0.0, 0.5)),
                                force_fn=sim.constant_force(PLANT.mass * PUSH))
    return flights


@pytest.fixture(scope="module")
def lemniscate_flights():
    """The paper's 40 s lemniscate with its sinusoidal disturbance, HGDO and SMC only."""
    return {name: sim.fly(params, PLANT, 40.0, sim.lemniscate,
                          force_fn=sim.sinusoidal_force(PLANT.mass))
            for name, params in (("hgdo", PAPER), ("smc", PAPER.replace(observer="off")))}


def steady_offset(flight, seconds=2.0):
    n = int(seconds * 1000)
    return (flight.position - flight.setpoint_position)[-n:].mean(axis=0)


def test_hgdo_removes_a_constant_disturbance(hover_push):
    offset = steady_offset(hover_push["hgdo"])
    # HGDO + SMC acts as PI on s (SPEC 3): no steady-state error. After 30 s the slowest mode
    # (lambda 0.34 1/s) has decayed to e^-10 of the ~0.1 m it would reach: < 1e-5 m.
    np.testing.assert_allclose(offset, 0.0, atol=1e-5)
    np.testing.assert_allclose(hover_push["hgdo"].dhat1[-1], PUSH, rtol=1e-4)


def test_smc_only_keeps_the_predicted_steady_state_error(hover_push):
    # s' = -k sat(s/mu) - L s - d  =>  s = -d/L' with L' = L + k/mu (inside the boundary
    # layer), and e' = 0  =>  x - x_d = d/(lambda L').
    lam = np.array(PAPER.lambda1)
    l_eff = np.array(PAPER.gain_l1) + np.array(PAPER.k1) / np.array(PAPER.mu1)
    predicted = PUSH / (lam * l_eff)
    offset = steady_offset(hover_push["smc"])
    # 1 %: the residual transient (e^-10) and the tilt-dependent thrust direction are far
    # smaller; a wrong gain sign or a missing k/mu term would be off by 30 % or more
    np.testing.assert_allclose(offset, predicted, rtol=0.01)
    assert np.all(np.abs(predicted) > 0.05)  # the comparison is not between two zeros


def max_disturbance_rate():
    """max |d'| of the paper's sinusoidal disturbance over a minute [m/s^3] (1 ms differences:
    the 4 Hz term changes by 2.5 % of its slope within a step)."""
    d = np.array([sim.paper_sinusoid(t) for t in np.arange(0.0, 60.0, 1e-3)])
    return np.max(np.abs(np.diff(d))) / 1e-3


def test_estimate_tracks_the_true_disturbance_within_the_eps_bound(lemniscate_flights):
    f = lemniscate_flights["hgdo"]
    # Bound on |d - dhat| after the initial transient (t > 50 eps):
    #   eps max|d'|        first-order filter lag (the paper's eq:finaldtildebound, pointwise)
    # + dt/2 max|d'|       the observer sees the mean of x' + w over each 10 ms outer step
    # + dt max|d'|         the estimate is held between outer steps (sampled here every 1 ms)
    dt_outer = 1.0 / PAPER.outer_rate_hz
    bound = (PAPER.eps1 + 1.5 * dt_outer) * max_disturbance_rate()
    sel = f.t > 0.5
    err = np.abs(f.dhat1 - f.d1_true)[sel]
    assert err.max() <= bound, (err.max(axis=0), bound)
    # and it is a real tracking result: the disturbance itself is ~10x larger than the error
    assert np.abs(f.d1_true[sel]).max() > 5 * err.max()


def test_lemniscate_rms_with_and_without_observer(lemniscate_flights):
    hgdo_rms = lemniscate_flights["hgdo"].rms_position_error(start_s=0.0)
    smc_rms = lemniscate_flights["smc"].rms_position_error(start_s=0.0)
    # Stated RMS for HGDO eps = 0.01 on this scenario: below 5 mm per axis (seen: 1.9, 2.8,
    # 0.3 mm). SMC only carries the disturbance's 0.2 m/s^2 mean as d/(lambda L') ~ 70 mm.
    assert np.all(hgdo_rms < 5e-3), hgdo_rms
    assert np.all(smc_rms > 40e-3), smc_rms
    assert np.all(lemniscate_flights["hgdo"].status == 0)


def test_rotational_observer_estimates_a_constant_torque():
    tau = np.array([2e-7, -1.5e-7, 1e-7])  # N m: ~0.014 rad/s^2 on the paper's inertia
    f = sim.fly(PAPER, PLANT, 3.0, sim.hover((0.0, 0.0, 0.5)), torque_fn=lambda t: tau)
    expected = tau / np.array(PAPER.inertia_kgm2)
    np.testing.assert_allclose(f.d2_true[-1], expected, rtol=1e-6)  # the plant's truth
    # 1 %: the estimate also carries eps times the slow drift of the lumped disturbance while
    # the position loop (time constant ~3 s) is still settling; seen 0.2 %
    np.testing.assert_allclose(f.dhat2[-1], expected, rtol=0.01)


def test_start_at_rest_at_the_origin_converges_onto_the_lemniscate():
    f = sim.fly(PAPER, PLANT, 40.0, sim.lemniscate, force_fn=sim.sinusoidal_force(PLANT.mass),
                start_on_setpoint=False)
    # starting 0.5 m below the path: the paper's slow gains (lambda ~0.36 1/s) need ~15 s;
    # over the last 10 s the error is back to the tracking level of the on-path start
    assert np.all(f.rms_position_error(start_s=30.0) < 5e-3)
    assert math.isfinite(float(np.abs(f.eta).max())) and np.abs(f.eta[:, :2]).max() < 0.6
