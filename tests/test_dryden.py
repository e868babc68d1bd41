"""Dryden turbulence (hgdo.dryden): MIL-F-8785C low-altitude scales, exact discretisation,
output variance sigma^2 per channel."""
import math

import numpy as np
import pytest

from hgdo.simulation.dryden import FT, Dryden, FirstOrderChannel, SecondOrderChannel


def test_low_altitude_scales_follow_mil_f_8785c():
    d = Dryden(height_m=10 * FT, w20_mps=10.0, airspeed_mps=2.0)
    s = d.scales()
    base = 0.177 + 0.000823 * 10.0
    assert s["L_w"] == pytest.approx(10 * FT)
    assert s["L_u"] == pytest.approx(10.0 / base ** 1.2 * FT)
    assert s["L_v"] == s["L_u"]
    assert s["sigma_w"] == pytest.approx(1.0)
    assert s["sigma_u"] == pytest.approx(1.0 / base ** 0.4)
    u, v, w = d.channels(0.01)
    assert isinstance(u, FirstOrderChannel) and isinstance(v, SecondOrderChannel)
    assert u.T == pytest.approx(s["L_u"] / 2.0) and w.T == pytest.approx(s["L_w"] / 2.0)


def test_output_standard_deviations_match_the_target_over_a_long_run():
    """300 000 samples at 0.1 s (8 h of turbulence, ~8000 correlation times of the slowest
    channel, so the sampling error of each std is ~1 %): every channel within 3 %. The exact
    discretisation makes the variance independent of the step, so the coarse step tests what
    the 1 ms flights use."""
    d = Dryden()
    s = d.scales()
    g = d.gusts(300_000, 0.1, seed=11)
    target = np.array([s["sigma_u"], s["sigma_v"], s["sigma_w"]])
    np.testing.assert_allclose(g.std(axis=0), target, rtol=0.03)
    np.testing.assert_allclose(g.mean(axis=0), 0.0, atol=0.03 * target.max())
    # correlation one step apart, against the closed forms
    T = [ch.T for ch in d.channels(0.1)]
    rho_u = np.corrcoef(g[:-1, 0], g[1:, 0])[0, 1]
    assert rho_u == pytest.approx(math.exp(-0.1 / T[0]), abs=0.01)
    for i in (1, 2):
        # the Dryden lateral/vertical autocorrelation R(tau)/sigma^2 = (1 - x/2) e^-x,
        # x = tau V/L, from the filter's own covariance and from the samples
        x = 0.1 / T[i]
        ch = d.channels(0.1)[i]
        model = float(ch.C @ ch.phi @ ch.P @ ch.C) / float(ch.C @ ch.P @ ch.C)
        assert model == pytest.approx((1.0 - 0.5 * x) * math.exp(-x), rel=1e-9)
        assert np.corrcoef(g[:-1, i], g[1:, i])[0, 1] == pytest.approx(model, abs=0.01)


@pytest.mark.parametrize("dt", [1e-3, 0.05, 2.0])
def test_second_order_channel_is_stationary_at_sigma_for_any_step(dt):
    ch = SecondOrderChannel(0.45, 0.25, dt)
    # stationary: P = Phi P Phi^T + Q, output variance C P C^T = sigma^2
    np.testing.assert_allclose(ch.phi @ ch.P @ ch.phi.T + ch.Q, ch.P, rtol=1e-9, atol=1e-15)
    assert float(ch.C @ ch.P @ ch.C) == pytest.approx(0.25 ** 2, rel=1e-12)
    fo = FirstOrderChannel(3.6, 0.5, dt)
    assert fo.a ** 2 * 0.25 + fo.q_std ** 2 == pytest.approx(0.25, rel=1e-12)


def test_wind_is_mean_plus_gusts_in_the_wind_axes():
    d = Dryden(mean_wind_mps=(0.0, 1.0, 0.0))
    axes = d.axes()
    np.testing.assert_allclose(axes, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-15)
    w = d.wind(1000, 1e-3, seed=1)
    g = d.gusts(1000, 1e-3, seed=1)
    np.testing.assert_allclose(w, np.array([0.0, 1.0, 0.0]) + g @ axes)
    np.testing.assert_array_equal(d.wind(10, 1e-3, seed=1), w[:10])   # seeded


@pytest.mark.parametrize("kwargs", [dict(height_m=0.0), dict(w20_mps=-1.0),
                                    dict(airspeed_mps=float("nan")),
                                    dict(mean_wind_mps=(1.0, 2.0))])
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValueError, match="dryden"):
        Dryden(**kwargs)
