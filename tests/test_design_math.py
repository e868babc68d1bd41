"""The design checked from the mathematics alone, against both implementations.

hgdo.reference is a second implementation of the same formulation, so an error in the design
copied into both (a wrong ESO gain, a wrong filter coefficient) passes every lockstep test.
Here the expected values are derived with numpy from the models themselves, never from
csrc/ or reference.py:

- ESO (SPEC 8): the correction gains that put all three poles of the discrete error dynamics
  at p = exp(-dt/eps) are solved for from the characteristic polynomial (z - p)^3; the C gains
  and the reference's must equal them, the C error dynamics must have that triple pole, and
  the C transient after a disturbance step must follow the designed error recursion.
- HGDO (SPEC 3): for a constant and for a ramp disturbance the estimation error obeys
  e+ = a e + r dt (1 - b/2) with a = exp(-dt/eps), b = 1 - a, whose closed form is
  e_k = e_ss + (e_0 - e_ss) a^k; the C and the reference estimates must follow it.
- Reference filter (SPEC 4): r_f'' = -wn^2 (r_f - r) - 2 wn r_f' from rest has the critically
  damped step response r (1 - (1 + wn t) e^(-wn t)); the C and reference outputs (value, rate,
  acceleration) must equal it at every sample.
"""
import math

import numpy as np
import pytest

from hgdo.controller import reference
from hgdo.controller.core import ffi, lib

# (eps, dt): the Crazyflie preset's loops (eps1 0.06 at 100 Hz, eps2 0.01 at 500 Hz), the
# lockstep ESO case (0.04 at 500 Hz and at 100 Hz), and a slow pole.
CASES = [(0.06, 0.01), (0.01, 0.002), (0.04, 0.002), (0.04, 0.01), (0.2, 0.002)]


def _model_matrices(dt):
    """Discrete model of x' = d - w with d a ramp (d'' = 0): states [x, d, d'], exact over a
    step with w held (F), and the measured state x."""
    transition = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    measure = np.array([[1.0, 0.0, 0.0]])
    return transition, measure


def _eso_error_matrix(gains, dt):
    """Current-estimator form: predict with F, correct by L (x - x_pred), so the error
    e = state - estimate obeys e+ = (I - L H) F e."""
    transition, measure = _model_matrices(dt)
    gains = np.asarray(gains, dtype=np.float64).reshape(3, 1)
    return (np.eye(3) - gains @ measure) @ transition


def _designed_eso_gains(eps, dt):
    """L with det(zI - (I - L H) F) = (z - p)^3, p = exp(-dt/eps). The characteristic
    polynomial is affine in L (matrix determinant lemma), so three probes give the map."""
    p = math.exp(-dt / eps)
    target = np.poly([p, p, p])[1:]
    base = np.poly(_eso_error_matrix(np.zeros(3), dt))[1:]
    jac = np.column_stack([np.poly(_eso_error_matrix(np.eye(3)[i], dt))[1:] - base
                           for i in range(3)])
    return np.linalg.solve(jac, target - base)


def _c_coef(kind, eps, dt):
    k = ffi.new("hgdo_observer_coef_t *")
    assert lib.hgdo_observer_coef(k, kind, eps, dt, lib.HGDO_DISC_EXACT) == lib.HGDO_OK
    return k


@pytest.mark.parametrize("eps,dt", CASES)
def test_eso_gains_place_a_triple_pole_at_exp_minus_dt_over_eps(eps, dt):
    designed = _designed_eso_gains(eps, dt)
    k = _c_coef(lib.HGDO_OBSERVER_ESO, eps, dt)
    c_gains = np.array([k.eso_l1, k.eso_l2, k.eso_l3])
    ref_gains = np.array(reference.EsoObserver(eps, dt).gains)
    # float32 gains: 1e-6 relative is ~10 ulp (expm1f and a few products); l1 = 1 - p^3 with
    # p^3 ~ 1 resolved to 6e-8, hence its absolute 2e-7 (a 2 % gain error is 1e4 times more)
    np.testing.assert_allclose(c_gains[1:], designed[1:], rtol=1e-6)
    assert abs(c_gains[0] - designed[0]) <= 2e-7 + 1e-6 * designed[0]
    # float64; the numerical solve for the designed gains is conditioned to ~1e-10
    np.testing.assert_allclose(ref_gains, designed, rtol=1e-9)
    # the C gains' error dynamics: characteristic polynomial (z - p)^3 ...
    p = math.exp(-dt / eps)
    poly = np.poly(_eso_error_matrix(c_gains, dt))
    # (float32 gains: seen <= 1.7e-7; a 2 % error in l2 gives 6e-6 .. 2.6e-3)
    np.testing.assert_allclose(poly, np.poly([p, p, p]), rtol=0, atol=3e-6)
    # ... i.e. three eigenvalues at p. A triple root moves by the cube root of a perturbation
    # of the coefficients (1e-7 -> ~5e-3); seen <= 1.4e-3, so 5e-3 (2 % in l2: 4e-3 .. 8e-2)
    eig = np.linalg.eigvals(_eso_error_matrix(c_gains, dt))
    assert np.max(np.abs(eig - p)) < 5e-3, (eig, p)


def _run_c_observer(kind, eps, dt, xs, ws):
    """dhat after each update of the C observer fed x_k (three identical axes) and w_k."""
    k = _c_coef(kind, eps, dt)
    o = ffi.new("hgdo_observer_t *")
    lib.hgdo_observer_reset(o)
    dhat = []
    for x, w in zip(xs, ws):
        lib.hgdo_observer_update(o, k, [x] * 3, [w] * 3)
        assert o.dhat[0] == o.dhat[1] == o.dhat[2]
        dhat.append(o.dhat[0])
    return np.array(dhat)


def _run_reference_observer(kind, eps, dt, xs, ws):
    obs = reference.make_observer(kind, eps, dt, "exact")
    dhat = []
    for x, w in zip(xs, ws):
        obs.update([x] * 3, [w] * 3)
        dhat.append(obs.dhat[0])
    return np.array(dhat)


def _plant_samples(dt, n, d_of_k, w):
    """x_k of x' = d(t) - w sampled every dt, integrated exactly for a piecewise-linear d
    (trapezoid = exact for a ramp), starting at x = 0."""
    xs = [0.0]
    for k in range(n - 1):
        xs.append(xs[-1] + dt * (0.5 * (d_of_k(k) + d_of_k(k + 1)) - w))
    return np.array(xs)


@pytest.mark.parametrize("eps,dt", CASES)
def test_eso_transient_follows_the_designed_error_recursion_and_decays(eps, dt):
    d, w = 0.8, 0.3
    n = int(round(12 * eps / dt)) + 1
    xs = _plant_samples(dt, n, lambda k: d, w)
    ws = np.full(n, w)
    # designed: error [x - xhat, d - dhat, d' - dhat'] starts at [0, d, 0] after the first
    # sample (which only stores x) and evolves by the designed error matrix
    m = _eso_error_matrix(_designed_eso_gains(eps, dt), dt)
    error = np.zeros((n, 3))
    error[0] = [0.0, d, 0.0]
    for k in range(1, n):
        error[k] = m @ error[k - 1]
    expected_dhat = d - error[:, 1]
    c_dhat = _run_c_observer(lib.HGDO_OBSERVER_ESO, eps, dt, xs, ws)
    ref_dhat = _run_reference_observer("eso", eps, dt, xs, ws)
    # float32: x resolved to ~6e-8 relative; the innovation's rounding times l2 (~1.5/eps)
    # stays below 1e-5 of d = 0.8 here (seen <= 6.5e-6; a 2 % gain error: ~1e-2)
    np.testing.assert_allclose(c_dhat, expected_dhat, rtol=0, atol=5e-5)
    np.testing.assert_allclose(ref_dhat, expected_dhat, rtol=0, atol=1e-9)
    # and it decays: after 12 time constants the triple pole's k^2 p^k envelope is < 1e-2 d
    assert abs(d - c_dhat[-1]) < 1e-2 * d


@pytest.mark.parametrize("eps,dt", CASES)
@pytest.mark.parametrize("ramp", [0.0, 2.0], ids=["constant", "ramp"])
def test_hgdo_error_follows_the_closed_form(eps, dt, ramp):
    """dhat+ = a dhat + b w + c (x+ - x) on x' = d - w with d_k = d0 + ramp k dt and w held:
    x+ - x = dt (d_k + ramp dt/2 - w), so e = d - dhat obeys e+ = a e + ramp dt (1 - b/2)
    (a = exp(-dt/eps), b = 1 - a, c = b/dt); from e_0 = d0 (dhat = 0 at the first sample),
    e_k = e_ss + (d0 - e_ss) a^k with e_ss = ramp dt (1 - b/2)/b (-> ramp eps as dt -> 0)."""
    a = math.exp(-dt / eps)
    b = -math.expm1(-dt / eps)
    k_c = _c_coef(lib.HGDO_OBSERVER_HGDO, eps, dt)
    # the discrete pole and gains themselves, float32 of the exact values (~2 ulp)
    assert k_c.a == pytest.approx(a, rel=2e-7) and k_c.b == pytest.approx(b, rel=2e-7)
    assert k_c.c == pytest.approx(b / dt, rel=3e-7)

    d0, w = 0.5, -0.2
    n = int(round(8 * eps / dt)) + 1
    d_of_k = lambda k: d0 + ramp * k * dt  # noqa: E731
    xs = _plant_samples(dt, n, d_of_k, w)
    ws = np.full(n, w)
    e_ss = ramp * dt * (1.0 - b / 2.0) / b
    steps = np.arange(n)
    expected_dhat = np.array([d_of_k(k) for k in steps]) - (e_ss + (d0 - e_ss) * a ** steps)
    c_dhat = _run_c_observer(lib.HGDO_OBSERVER_HGDO, eps, dt, xs, ws)
    ref_dhat = _run_reference_observer("hgdo", eps, dt, xs, ws)
    # float32: x ~< 1 resolved to 6e-8, times c = b/dt <= 1/eps = 100 1/s, the rounding
    # summed with decay a: <= 6e-6/(1 - a) ~ 4e-5 bound; seen <= 4.4e-6 (1 % in a: ~5e-3)
    np.testing.assert_allclose(c_dhat, expected_dhat, rtol=0, atol=3e-5)
    np.testing.assert_allclose(ref_dhat, expected_dhat, rtol=0, atol=1e-10)
    if ramp:
        # the continuous limit of the lag: a ramp is tracked eps * ramp behind
        assert e_ss == pytest.approx(ramp * eps, rel=dt / eps)


def _analytic_step(r, wn, t):
    """Critically damped response from rest at 0 to a step r: value, rate, acceleration."""
    decay = np.exp(-wn * t)
    return (r * (1.0 - (1.0 + wn * t) * decay), r * wn * wn * t * decay,
            r * wn * wn * (1.0 - wn * t) * decay)


@pytest.mark.parametrize("wn,dt", [(40.0, 0.002), (40.0, 0.01), (10.0, 0.002), (200.0, 0.002)])
def test_reference_filter_equals_the_critically_damped_step_response(wn, dt):
    step = np.array([0.3, -0.2, 0.5])  # yaw 0.5 rad: no wrap involved
    n = int(round(8.0 / (wn * dt))) + 1
    t = np.arange(1, n + 1) * dt
    want = [np.column_stack([_analytic_step(r, wn, t)[j] for r in step]) for j in range(3)]

    k = ffi.new("hgdo_ref_coef_t *")
    assert lib.hgdo_ref_coef(k, wn, dt) == lib.HGDO_OK
    f = ffi.new("hgdo_ref_filter_t *")
    value, rate, accel = ffi.new("float[3]"), ffi.new("float[3]"), ffi.new("float[3]")
    lib.hgdo_ref_step(f, k, [0.0, 0.0, 0.0], value, rate, accel)  # starts at rest at 0
    got = np.zeros((3, n, 3))
    ref_filter = reference.RefFilter(wn, dt)
    ref_filter.step([0.0, 0.0, 0.0])
    ref_got = np.zeros((3, n, 3))
    for i in range(n):
        lib.hgdo_ref_step(f, k, step.tolist(), value, rate, accel)
        got[:, i] = [list(value), list(rate), list(accel)]
        ref_got[:, i] = ref_filter.step(step.tolist())
    # float32: values ~0.5 resolved to 3e-8 (a few ulp over the run); the rate scales that by
    # wn, the acceleration by wn^2 (the offset's rounding), so the tolerances scale alike;
    # seen <= 5e-7 * scale * wn^j, allowed 4e-6 (a 1 % error in wn gives ~1e-3)
    scale = np.abs(step).max()
    for j, tol in enumerate((1e-6, 1e-6 * wn, 1e-6 * wn * wn)):
        np.testing.assert_allclose(got[j], want[j], rtol=0, atol=tol * scale * 4)
        np.testing.assert_allclose(ref_got[j], want[j], rtol=0, atol=1e-9 * scale * wn ** j)
    # and it is the critically damped shape: no overshoot, settled after 8 / wn
    assert np.all(got[0] / step <= 1.0 + 1e-6)
    np.testing.assert_allclose(got[0][-1], step, atol=1e-2 * scale)
