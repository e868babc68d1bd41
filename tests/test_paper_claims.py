"""The paper's claims that should hold in simulation, asserted on shortened runs (10 s of the
40 s scenarios), every flight through controllerOutOfTree (hgdo.scenarios / hgdo.fastsim).

The claims that do *not* hold are asserted too, where the reason is ours to state (SPEC 9:
the paper's noise levels read as variances)."""
import dataclasses

import numpy as np
import pytest

from hgdo.simulation import scenarios as sc

SHORT_S = 10.0
EPS_SWEEP = ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")


def lineup(name, duration=SHORT_S):
    scn = sc.SCENARIOS[name]
    return {c.name: sc.fly(scn, c, duration) for c in scn.controllers}


def position_rms(flight):
    return flight.rms_position_error()


@pytest.mark.parametrize("name", ["sinusoid", "dryden", "lemniscate_fan_ideal",
                                  "hover_fan_ideal"])
def test_position_rms_is_ordered_by_eps_and_smc_only_is_worst(name):
    """Without noise, on every axis: eps 0.01 <= 0.04 <= 0.08 < SMC only (SPEC 9)."""
    f = lineup(name)
    rms = [position_rms(f[k]) for k in EPS_SWEEP + ("smc",)]
    assert np.all(rms[0] <= rms[1]) and np.all(rms[1] <= rms[2]), rms
    assert np.all(rms[2] < rms[3]), rms
    # and not by a hair: SMC only carries the disturbance as a steady error
    assert np.linalg.norm(rms[3]) > 5 * np.linalg.norm(rms[0])


@pytest.mark.parametrize("name", ["sinusoid", "sinusoid_rest", "dryden"])
@pytest.mark.parametrize("eps", [0.01, 0.04])
def test_ude_with_consistent_start_is_the_hgdo_with_eps_equal_tau(name, eps):
    """SPEC 3/8: a first-order UDE with tau = eps, started consistently, is the same
    estimator; the core computes it in its own state z = x - tau dhat, so the two differ only
    by float32 rounding (~1e-6 m/s^2 in the estimate, far below a micrometre in position)."""
    scn = sc.SCENARIOS[name]
    hgdo = sc.fly(scn, sc.ControllerSpec("h", "hgdo", eps), SHORT_S)
    ude = sc.fly(scn, sc.ControllerSpec("u", "ude", eps), SHORT_S)
    np.testing.assert_allclose(ude.dhat1, hgdo.dhat1, rtol=0, atol=1e-4)
    np.testing.assert_allclose(ude.dhat2, hgdo.dhat2, rtol=0, atol=1e-2)
    np.testing.assert_allclose(ude.position, hgdo.position, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ude.rms_position_error(), hgdo.rms_position_error(),
                               rtol=1e-4)


def test_paper_like_ude_start_is_the_overshoot_the_paper_shows():
    """Started at z(0) = 0 the UDE's first estimate is x(0)/tau (on the trajectory x(0) is
    the lemniscate's start velocity): the paper's "considerable overshoot at the start". After
    the transient its estimate is as good as the HGDO's (same estimator)."""
    scn = sc.SCENARIOS["sinusoid"]
    tau = 0.01
    paper = sc.fly(scn, sc.ControllerSpec("p", "ude_paper", tau), SHORT_S)
    hgdo = sc.fly(scn, sc.ControllerSpec("h", "hgdo", tau), SHORT_S)
    v0 = scn.trajectory.track(1).velocity[0]
    first = paper.dhat1[9]                  # the first position-loop update (tick 10)
    assert abs(first[1]) > 0.5 * v0[1] / tau > 5.0        # ~15 m/s^2 against ~0.4 true
    assert np.max(np.abs(hgdo.dhat1[:1000])) < 1.0
    late = paper.t > 5.0
    err_paper = np.sqrt(np.mean((paper.dhat1 - paper.d1_true)[late] ** 2))
    err_hgdo = np.sqrt(np.mean((hgdo.dhat1 - hgdo.d1_true)[late] ** 2))
    assert err_paper == pytest.approx(err_hgdo, rel=0.05)
    # from rest the first sample (tick 10) is a velocity of millimetres per second, so the
    # paper-like start is nearly consistent: a small kick, and the flights nearly agree
    rest = sc.SCENARIOS["sinusoid_rest"]
    a = sc.fly(rest, sc.ControllerSpec("p", "ude_paper", tau), 2.0)
    b = sc.fly(rest, sc.ControllerSpec("u", "ude", tau), 2.0)
    assert np.max(np.abs(a.dhat1[:1000])) < 0.1 * np.max(np.abs(paper.dhat1[:1000]))
    np.testing.assert_allclose(a.position, b.position, atol=2e-3)


def test_smaller_eps_estimates_the_sinusoid_better():
    f = lineup("sinusoid")
    late = f["hgdo_0.01"].t > 2.0
    err = [np.sqrt(np.mean((f[k].dhat1 - f[k].d1_true)[late] ** 2)) for k in EPS_SWEEP]
    assert err[0] < err[1] < err[2]
    # the eps bound of the observer: |d~| <~ (eps + 1.5 dt_outer) max|d'| (test_closed_loop)
    assert err[0] < 0.05


def test_paper_noise_read_as_variance_makes_eps_001_worse_than_smc_alone():
    """SPEC 9: the paper's 0.001 W as a variance on every state (sigma 32 mm, 32 mm/s,
    32 mrad, 32 mrad/s at 1 kHz) through eps = 0.01 drives the vehicle far off the path,
    while SMC alone and eps = 0.08 stay within centimetres: the paper's Fig. noise cannot have
    used this reading; realistic levels keep the HGDO ahead of SMC only."""
    stress = sc.SCENARIOS["noise_paper_0.001"]
    hgdo = sc.fly(stress, sc.ControllerSpec("h", "hgdo", 0.01), SHORT_S)
    slow = sc.fly(stress, sc.ControllerSpec("s", "hgdo", 0.08), SHORT_S)
    smc = sc.fly(stress, sc.controller("smc"), SHORT_S)
    assert np.linalg.norm(position_rms(hgdo)) > 5 * np.linalg.norm(position_rms(smc))
    assert np.linalg.norm(position_rms(slow)) < np.linalg.norm(position_rms(smc))
    real = sc.SCENARIOS["noise_crazyflie"]
    hgdo = sc.fly(real, sc.ControllerSpec("h", "hgdo", 0.01), SHORT_S)
    smc = sc.fly(real, sc.controller("smc"), SHORT_S)
    assert np.linalg.norm(position_rms(hgdo)) < 0.5 * np.linalg.norm(position_rms(smc))


def test_the_observer_absorbs_the_plant_mismatch():
    """Paper gains on the Crazyflie plant (m 29 g vs 28 g, Foerster J, 30 ms lag, drag): the
    HGDO keeps the tracking of the matched case within a factor 1.5; its estimate follows the
    lumped disturbance, not just the external one (the mass error alone is ~0.35 m/s^2)."""
    matched = sc.fly(sc.SCENARIOS["sinusoid"], sc.controller("hgdo"), SHORT_S)
    mismatch = sc.fly(sc.SCENARIOS["mismatch"], sc.controller("hgdo"), SHORT_S)
    assert np.linalg.norm(position_rms(mismatch)) < 1.5 * np.linalg.norm(
        position_rms(matched))
    late = mismatch.t > 2.0
    offset = np.mean((mismatch.dhat1 - mismatch.d1_true)[late, 2])
    assert offset == pytest.approx(9.81 * (1 - 0.029 / 0.028), abs=0.05)


def test_scenarios_are_declarative_copies():
    """Changing one field of a scenario changes that flight and nothing else."""
    base = sc.SCENARIOS["hover_fan_ideal"]
    stronger = dataclasses.replace(base, name="hover_fan_3mps", disturbances=(
        sc.FanRegion(dataclasses.replace(base.disturbances[0].fan, speed_mps=3.0),
                     base.disturbances[0].turbulence),))
    a = sc.fly(base, sc.controller("smc"), 5.0)
    b = sc.fly(stronger, sc.controller("smc"), 5.0)
    assert np.linalg.norm(position_rms(b)) > np.linalg.norm(position_rms(a))
    assert sc.SCENARIOS["hover_fan_ideal"] is base and base.disturbances[0].fan.speed_mps < 2
