"""Tests for hgdo.reference, the independent float64 model of the controller.

Two kinds: (1) the reference's own pieces against closed forms (observer pole, reference
filter step response, mixer round trips and desaturation, Euler-rate kinematics, the outer-loop
geometry), tolerances set by float64 rounding; (2) a short lockstep against the float32 C core
(hgdo.Controller.run_batch) on a synthetic flight with mode switches and faults, every output
field compared tick by tick with tolerances set by float32 rounding.
"""

import math

import numpy as np
import pytest

import hgdo
from hgdo.controller import reference as ref
from hgdo.controller.reference import OUTPUT_FIELDS, ReferenceController

G = 9.81


# ---------------------------------------------------------------- small helpers

def test_wrap_angle_maps_into_minus_pi_pi_rounding_half_away_from_zero():
    for x in np.linspace(-20.0, 20.0, 401):
        w = ref.wrap_angle(x)
        assert -math.pi <= w <= math.pi
        # same angle: the difference is a whole number of turns (float64 rounding ~1e-15)
        turns = (x - w) / (2 * math.pi)
        assert abs(turns - round(turns)) < 1e-12
    # exactly half a turn rounds away from zero: pi -> -pi, -pi -> pi
    assert ref.wrap_angle(math.pi) == pytest.approx(-math.pi, abs=1e-15)
    assert ref.wrap_angle(-math.pi) == pytest.approx(math.pi, abs=1e-15)
    assert ref.wrap_angle(0.0) == 0.0


def test_sat_is_unit_clamp():
    assert [ref.sat(z) for z in (-3.0, -1.0, -0.25, 0.0, 0.5, 1.0, 7.0)] == \
        [-1.0, -1.0, -0.25, 0.0, 0.5, 1.0, 1.0]


# ---------------------------------------------------------------- observer (SPEC 3)

def test_observer_coefficients_exact_and_euler():
    a, b, c = ref.observer_coefficients(0.01, 0.002, "exact")
    # direct formulas; a + b = 1 up to one rounding (b is computed as -expm1)
    assert a == pytest.approx(math.exp(-0.2), rel=1e-15)
    assert a + b == pytest.approx(1.0, abs=2e-16)
    assert c == pytest.approx(b / 0.002, rel=1e-15)
    assert ref.observer_coefficients(0.01, 0.002, "euler") == pytest.approx(
        (0.8, 0.2, 100.0), rel=1e-15)
    for eps in (0.0, -0.01, math.nan):
        with pytest.raises(ValueError):
            ref.observer_coefficients(eps, 0.002)


def test_observer_first_sample_only_stores():
    obs = ref.Observer(ref.observer_coefficients(0.01, 0.01))
    obs.update([1.0, 2.0, 3.0], [100.0, 100.0, 100.0])
    assert obs.initialised
    assert obs.dhat == [0.0, 0.0, 0.0]  # consistent start: no x/eps kick
    assert obs.x_prev == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("method", ["exact", "euler"])
def test_observer_constant_disturbance_converges_with_the_discrete_pole(method):
    # Plant x' = -w + d with constant w, d, sampled exactly: x[k+1] - x[k] = (d - w) dt. Then
    # dhat[k+1] - d = a (dhat[k] - d), so after n updates (past the storing one) the error is
    # -a^n d exactly, for both discretisations.
    eps, dt = 0.01, 0.002
    a, _, _ = ref.observer_coefficients(eps, dt, method)
    obs = ref.Observer(ref.observer_coefficients(eps, dt, method))
    d = np.array([0.7, -1.3, 2.5])
    w = np.array([0.0, 0.0, G])
    x = np.array([0.1, -0.2, 0.0])
    obs.update(x, w)
    for n in range(1, 201):
        x = x + (d - w) * dt
        obs.update(x, w)
        # float64 rounding: ~1e-16 relative per step on |x| and |w| ~ 10, fed through c = 1/eps
        # (100): ~1e-13 accumulated over 200 steps; bound 1e-11.
        np.testing.assert_allclose(np.array(obs.dhat) - d, -(a ** n) * d, rtol=0, atol=1e-11)
    assert np.max(np.abs(np.array(obs.dhat) - d)) < 1e-11  # converged (a^200 ~ 1e-18)


def test_clamp_estimate_reports_clamping_and_zero_limit_is_off():
    assert ref.clamp_estimate([1.0, -7.0, 3.0], 5.0) == ([1.0, -5.0, 3.0], True)
    assert ref.clamp_estimate([1.0, -4.0, 3.0], 5.0) == ([1.0, -4.0, 3.0], False)
    assert ref.clamp_estimate([1e6, -1e6, 0.0], 0.0) == ([1e6, -1e6, 0.0], False)


# ---------------------------------------------------------------- reference filter (SPEC 4)

def test_reference_filter_step_response_is_critically_damped():
    wn, dt = 40.0, 0.002
    filt = ref.RefFilter(wn, dt)
    value, rate, accel = filt.step([0.0, 0.0, 0.0])  # first call: starts at the command
    assert value == [0.0, 0.0, 0.0] and rate == [0.0] * 3 and accel == [0.0] * 3
    for k in range(1, 301):
        value, rate, accel = filt.step([1.0, -0.5, 0.25])
        t = k * dt
        e = math.exp(-wn * t)
        for i, r in enumerate((1.0, -0.5, 0.25)):
            # exact discretisation: the samples equal the continuous step response of
            # wn^2/(s + wn)^2 up to float64 rounding (~1e-16 per step, 300 steps): 1e-12.
            assert value[i] == pytest.approx(r * (1 - (1 + wn * t) * e), abs=1e-12)
            assert rate[i] == pytest.approx(r * wn * wn * t * e, abs=1e-10)
            assert accel[i] == pytest.approx(r * wn * wn * (1 - wn * t) * e, abs=1e-8)


def test_reference_filter_yaw_takes_the_short_way_across_pi():
    wn, dt = 40.0, 0.002
    filt = ref.RefFilter(wn, dt)
    filt.step([0.0, 0.0, 3.0])
    step = ref.wrap_angle(-3.0 - 3.0)  # +0.283 rad through +pi, not -6 rad
    for k in range(1, 301):
        value, _, _ = filt.step([0.0, 0.0, -3.0])
        t = k * dt
        expect = ref.wrap_angle(3.0 + step * (1 - (1 + wn * t) * math.exp(-wn * t)))
        assert -math.pi <= value[2] <= math.pi
        # float64 rounding plus the wrap (one rounding of 2 pi): 1e-12
        assert ref.wrap_angle(value[2] - expect) == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------- kinematics (eq:H, eq:3)

def test_euler_rates_invert_the_body_rate_map():
    # omega = W(eta) eta' with W = [[1, 0, -s(th)], [0, c(ph), s(ph) c(th)],
    # [0, -s(ph), c(ph) c(th)]]; H(eta) must be its inverse.
    rng = np.random.default_rng(3)
    for _ in range(200):
        phi, theta, psi = rng.uniform(-1.2, 1.2), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
        eta_dot = rng.normal(size=3)
        cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        w_mat = np.array([[1, 0, -sth], [0, cph, sph * cth], [0, -sph, cph * cth]])
        omega = w_mat @ eta_dot
        got = ref.euler_rates([phi, theta, psi], omega)
        # 1/cos(theta) <= 6 here: a few float64 roundings times 6 -> < 1e-13
        np.testing.assert_allclose(got, eta_dot, rtol=0, atol=1e-12)


def test_euler_rates_stay_finite_at_gimbal_lock():
    for theta in (math.pi / 2, -math.pi / 2, math.pi / 2 + 1e-5):
        x4 = ref.euler_rates([0.1, theta, 0.0], [0.3, 0.2, 0.1])
        assert all(math.isfinite(v) for v in x4)
        # |psi'| <= (|q| + |r|)/1e-3
        assert abs(x4[2]) <= (0.2 + 0.1) / 1e-3 + 1e-9


def test_thrust_direction_is_third_column_of_zyx_rotation():
    phi, theta, psi = 0.3, -0.2, 1.1
    cx, sx, cy, sy = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cz, sz = math.cos(psi), math.sin(psi)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    # a few float64 roundings
    np.testing.assert_allclose(ref.thrust_direction([phi, theta, psi]), (rz @ ry @ rx)[:, 2],
                               rtol=0, atol=1e-15)


# ---------------------------------------------------------------- position SMC (eq:s, eq:u)

def _cfg(name="paper", **changes):
    return ReferenceController(hgdo.Params.preset(name).replace(**changes)).cfg


def test_position_smc_at_hover_commands_level_weight():
    cfg = _cfg()
    s1, u1, eta_cmd, thrust, flags = ref.position_smc(
        cfg, [0, 0, 0.5], [0, 0, 0], [0, 0, 0.5], [0, 0, 0], [0, 0, 0], 7.0, [0, 0, 0])
    assert s1 == [0.0, 0.0, 0.0] and u1 == [0.0, 0.0, cfg.g]
    assert eta_cmd[:2] == [0.0, 0.0]
    assert eta_cmd[2] == pytest.approx(7.0 - 2 * math.pi, abs=1e-15)  # yaw wrapped
    assert thrust == pytest.approx(cfg.mass * cfg.g, rel=1e-15)
    assert flags == 0


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_position_smc_angles_point_thrust_along_u_and_respect_the_cone(yaw):
    cfg = _cfg()
    rng = np.random.default_rng(5)
    for _ in range(100):
        p = rng.uniform(-2, 2, size=3)
        v = rng.uniform(-1, 1, size=3)
        dhat = rng.uniform(-2, 2, size=3)
        s1, u1, eta_cmd, thrust, flags = ref.position_smc(cfg, p, v, [0, 0, 0.5], [0, 0, 0],
                                                          [0, 0, 0], yaw, dhat)
        u = np.array(u1)
        b = np.array(ref.thrust_direction(eta_cmd))
        # eq:u3 angle extraction: b(eta_cmd) is the unit vector of u (float64 trig, 1e-12)
        np.testing.assert_allclose(b, u / np.linalg.norm(u), rtol=0, atol=1e-12)
        tilt = math.acos(min(1.0, b[2]))
        assert tilt <= math.atan(cfg.tan_tilt_max) + 1e-12
        assert u[2] >= cfg.uz_min
        if flags & ref.F_TILT:  # scaled onto the cone: exactly at the limit
            assert tilt == pytest.approx(math.atan(cfg.tan_tilt_max), abs=1e-12)
        assert cfg.thrust_min <= thrust <= cfg.thrust_max


# ---------------------------------------------------------------- mixers (SPEC 5)

def _x_wrench(force, arm, kappa):
    f1, f2, f3, f4 = force
    return (f1 + f2 + f3 + f4,
            [arm * (-f1 - f2 + f3 + f4), arm * (-f1 + f2 + f3 - f4), kappa * (-f1 + f2 - f3 + f4)])


def test_x_mixer_round_trip_without_saturation():
    cfg = _cfg("crazyflie")
    rng = np.random.default_rng(7)
    for _ in range(500):
        force = rng.uniform(0.005, cfg.fmax - 0.005, size=4)
        thrust, torque = _x_wrench(force, cfg.arm, cfg.kappa)
        motor, t_app, tau_app, flags = ref.mix_x(thrust, torque, cfg.arm, cfg.kappa, cfg.fmax)
        assert flags == 0
        # the allocation is the exact inverse of the wrench map: float64 rounding only
        np.testing.assert_allclose(np.array(motor) * cfg.fmax, force, rtol=0, atol=1e-15)
        assert t_app == pytest.approx(thrust, abs=1e-15)
        np.testing.assert_allclose(tau_app, torque, rtol=0, atol=1e-17)


def test_x_mixer_desaturation_keeps_motors_in_range_and_roll_pitch_ratio():
    cfg = _cfg("crazyflie")
    rng = np.random.default_rng(8)
    for _ in range(500):
        thrust = rng.uniform(-0.1, 0.6)
        torque = [rng.normal() * 0.02, rng.normal() * 0.02, rng.normal() * 0.01]
        motor, t_app, tau_app, flags = ref.mix_x(thrust, torque, cfg.arm, cfg.kappa, cfg.fmax)
        assert all(0.0 <= m <= 1.0 for m in motor)
        force = np.array(motor) * cfg.fmax
        t_chk, tau_chk = _x_wrench(force, cfg.arm, cfg.kappa)  # reports what it applied
        assert t_app == pytest.approx(t_chk, abs=1e-15)
        np.testing.assert_allclose(tau_app, tau_chk, rtol=0, atol=1e-17)
        if flags & ref.F_RP_DESAT:
            # the roll/pitch direction is kept (rounding of one scale factor: 1e-12 relative)
            cross = abs(torque[0] * torque[1])
            assert tau_app[0] * torque[1] == pytest.approx(tau_app[1] * torque[0],
                                                           abs=1e-12 * cross + 1e-20)
            assert abs(tau_app[0]) <= abs(torque[0]) and abs(tau_app[1]) <= abs(torque[1])


def test_x_mixer_gives_up_yaw_before_roll_pitch_then_moves_collective():
    cfg = _cfg("crazyflie")
    torque = [0.001, -0.0015, 0.004]  # roll/pitch fit; this yaw does not
    motor, t_app, tau_app, flags = ref.mix_x(0.24, torque, cfg.arm, cfg.kappa, cfg.fmax)
    assert flags & ref.F_YAW_DESAT and not flags & ref.F_RP_DESAT
    # roll/pitch exact, yaw reduced with its sign kept (float64 rounding)
    np.testing.assert_allclose(tau_app[:2], torque[:2], rtol=1e-12)
    assert 0.0 < tau_app[2] < torque[2]
    assert all(0.0 <= m <= 1.0 for m in motor)
    # near full thrust the collective gives way and the torques are kept
    motor, t_app, tau_app, flags = ref.mix_x(0.47, [0.001, -0.0015, 0.0], cfg.arm, cfg.kappa,
                                             cfg.fmax)
    assert flags == ref.F_THRUST_DESAT
    assert t_app < 0.47 and max(motor) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(tau_app[:2], [0.001, -0.0015], rtol=1e-12)


def test_plus_mixer_round_trip_without_saturation_and_clip_flag():
    cfg = _cfg("paper", mixer="plus_paper")
    rng = np.random.default_rng(9)
    for _ in range(500):
        force = rng.uniform(0.005, cfg.fmax - 0.005, size=4)
        f1, f2, f3, f4 = force
        thrust = float(force.sum())
        torque = [cfg.plus_arm * (f4 - f2), cfg.plus_arm * (f3 - f1),
                  cfg.k_q / cfg.k_t * (f1 - f2 + f3 - f4)]
        motor, t_app, tau_app, flags = ref.mix_plus(thrust, torque, cfg.k_t, cfg.k_q,
                                                    cfg.plus_arm, cfg.fmax)
        assert flags == 0
        # rotor speeds squared ~1e6: float64 rounding 1e-10 relative of kT W^2 -> 1e-15 N
        np.testing.assert_allclose(np.array(motor) * cfg.fmax, force, rtol=0, atol=1e-14)
        assert t_app == pytest.approx(thrust, abs=1e-14)
        np.testing.assert_allclose(tau_app, torque, rtol=0, atol=1e-15)
    motor, _, _, flags = ref.mix_plus(0.6, [0.0, 0.0, 0.0], cfg.k_t, cfg.k_q, cfg.plus_arm,
                                      cfg.fmax)
    assert flags == ref.F_THRUST_DESAT and motor == [1.0] * 4


def test_mixers_dead_zone_zeroes_motors_below_the_minimum_and_reports_what_is_produced():
    cfg = _cfg("crazyflie")
    assert cfg.fmin == pytest.approx(0.0128, rel=1e-7)  # float32 of the firmware's THRUST_MIN
    # roll torque with A = 0.015 N on 0.025 N per motor: M1, M2 at 0.010 N are below the minimum
    torque = [4.0 * cfg.arm * 0.015, 0.0, 0.0]
    motor, t_app, tau_app, flags = ref.mix_x(0.1, torque, cfg.arm, cfg.kappa, cfg.fmax, cfg.fmin)
    assert motor[0] == 0.0 and motor[1] == 0.0 and flags & ref.F_DEAD_ZONE
    # float64 rounding only
    np.testing.assert_allclose(np.array(motor[2:]) * cfg.fmax, [0.04, 0.04], rtol=0, atol=1e-15)
    assert t_app == pytest.approx(0.08, abs=1e-15)
    np.testing.assert_allclose(tau_app, [cfg.arm * 0.08, 0.0, 0.0], rtol=0, atol=1e-17)
    # without a minimum nothing changes from the plain allocation
    motor, t_app, _, flags = ref.mix_x(0.1, torque, cfg.arm, cfg.kappa, cfg.fmax)
    assert not flags & ref.F_DEAD_ZONE and t_app == pytest.approx(0.1, abs=1e-15)
    pcfg = _cfg("paper", mixer="plus_paper")
    assert pcfg.fmin == 0.0  # the paper reproduction has no dead zone
    torque = [pcfg.plus_arm * 0.03, 0.0, 0.0]  # F2 = 0.025 - 0.015, F4 = 0.025 + 0.015
    motor, t_app, tau_app, flags = ref.mix_plus(0.1, torque, pcfg.k_t, pcfg.k_q, pcfg.plus_arm,
                                                pcfg.fmax, 0.0128)
    assert motor[1] == 0.0 and flags & ref.F_DEAD_ZONE
    # kT W^2 with W^2 ~ 1e6: float64 rounding 1e-15 N
    assert t_app == pytest.approx(0.09, abs=1e-14)
    assert tau_app[0] == pytest.approx(pcfg.plus_arm * 0.04, abs=1e-15)


def test_motor_model_coefficients():
    assert ref.motor_model_coefficients(0.0, 0.002) == (0.0, 0.0)
    lag_end, lag_mean = ref.motor_model_coefficients(0.03, 0.002)
    r = 0.002 / 0.03
    assert lag_end == pytest.approx(math.exp(-r), rel=1e-15)
    # lag_mean is the interval mean of exp(-t/tau): (1/dt) * integral_0^dt exp(-t/tau) dt
    ts = np.linspace(0.0, 0.002, 20001)
    assert lag_mean == pytest.approx(np.trapezoid(np.exp(-ts / 0.03), ts) / 0.002, rel=1e-9)


def test_invalid_parameters_raise_value_error():
    base = hgdo.Params.preset("paper")
    for change in ({"eps1": 0.0}, {"eps2": -1.0}, {"ref_wn_radps": 0.0},
                   {"outer_rate_hz": 300}, {"mu1": (1.0, 0.0, 1.0)}, {"observer": "magic"}):
        with pytest.raises(ValueError):
            ReferenceController(base.replace(**change))


# ---------------------------------------------------------------- the composite step

def test_step_returns_exactly_the_output_fields_and_off_mode_cuts():
    ctrl = ReferenceController(hgdo.Params.preset("paper"))
    out = ctrl.step(hgdo.Measurement(), hgdo.Setpoint.hover((0, 0, 0.5)), tick=10)
    assert list(out) == [name for name, _ in OUTPUT_FIELDS]
    assert out["motor"].shape == (4,) and out["dhat1_mps2"].shape == (3,)
    assert out["status"] == 0
    assert out["event_flags"] & ref.F_OUTER and out["event_flags"] & ref.F_INNER
    assert np.all(out["motor"] > 0)
    out = ctrl.step(hgdo.Measurement(), hgdo.Setpoint(mode="off"), tick=11)
    assert out["event_flags"] == ref.F_CUT and not np.any(out["motor"])
    out = ctrl.step(hgdo.Measurement(eta_rad=(math.nan, 0, 0)), hgdo.Setpoint.hover(), tick=12)
    assert out["status"] == ref.STATUS_ERR_INPUT and out["event_flags"] == ref.F_HOLD


# ---------------------------------------------------------------- lockstep against the C core

N_TICKS = 3000


def synthetic_inputs(n=N_TICKS, dt=1e-3):
    """A smooth made-up flight (not closed loop): sinusoidal measurements around the
    lemniscate setpoint x_d = [0.5 sin wt, sin wt cos wt, 0.5], w = 2 pi/40, with analytic
    velocity/acceleration feed-forward; then mode switches and faults:
    ticks 1001-1400 ATTITUDE (yaw command crossing +-pi), 2001-2100 OFF, a NaN roll on tick
    2502 (an inner tick, which reads it), a NaN position on tick 2601 (a tick that reads only
    the mode: no fault), and 60 bad gyro ticks 2700-2759 from an outer tick (past
    fault_hold_ticks = 50: hold, then cut)."""
    t = np.arange(1, n + 1) * dt
    w = 2 * np.pi / 40
    pos = np.stack([0.5 * np.sin(w * t) + 0.02 * np.sin(3 * t),
                    np.sin(w * t) * np.cos(w * t) + 0.01 * np.cos(2 * t),
                    0.5 + 0.03 * np.sin(1.3 * t)], 1)
    vel = np.stack([0.1 * np.cos(2.1 * t), -0.08 * np.sin(1.7 * t), 0.05 * np.cos(0.9 * t)], 1)
    eta = np.stack([0.1 * np.sin(2.3 * t), -0.08 * np.sin(1.9 * t + 0.3), 0.3 * np.sin(0.5 * t)], 1)
    gyro = np.stack([0.5 * np.cos(2.3 * t), -0.4 * np.cos(1.9 * t), 0.2 * np.sin(0.7 * t)], 1)
    pd = np.stack([0.5 * np.sin(w * t), np.sin(w * t) * np.cos(w * t), np.full(n, 0.5)], 1)
    vd = np.stack([0.5 * w * np.cos(w * t), w * np.cos(2 * w * t), np.zeros(n)], 1)
    ad = np.stack([-0.5 * w * w * np.sin(w * t), -2 * w * w * np.sin(2 * w * t), np.zeros(n)], 1)
    meas = hgdo.measurement_array(pos, vel, eta, gyro)
    sps = hgdo.setpoint_array(
        n, mode="position", position_m=pd, velocity_mps=vd, acceleration_mps2=ad,
        yaw_rad=0.2 * np.sin(0.3 * t),
        eta_rad=np.stack([0.05 * np.sin(t), 0.04 * np.cos(t), 3.0 + 0.5 * np.sin(t)], 1),
        thrust_n=0.25 + 0.05 * np.sin(t))
    sps["mode"][1000:1400] = hgdo.MODES["attitude"]
    sps["mode"][2000:2100] = hgdo.MODES["off"]
    meas["eta_rad"][2501, 0] = np.nan
    meas["position_m"][2600, 1] = np.nan
    meas["gyro_radps"][2699:2759, 2] = np.inf
    return meas, sps


# Per field: (rtol, floor as a fraction of the field's largest |value| over the run, absolute
# floor). tol = rtol |ref| + max(fraction * scale, absolute). float32 has a unit roundoff of
# 6e-8; rtol = 1e-5 (~170 ulp) covers rounding accumulated over a few dozen operations and the
# recursion of the observers/filter. The floor covers cancellation: a field computed as a sum
# of larger terms inherits their absolute rounding, which is a fraction of the *largest* term
# seen, not of the field's current value.
LOCKSTEP_TOL = {
    # direct functions of the float32 inputs and short recursions: the largest terms are the
    # field's own scale (angles ~3 rad, ref_dot ~40 rad/s, wn^2 offset ~4e3 rad/s^2);
    # measured <= 4e-7 of scale, allowed 4e-6.
    "s1": (1e-5, 4e-6, 0.0), "eta_dot_radps": (1e-5, 4e-6, 0.0),
    "eta_cmd_rad": (1e-5, 4e-6, 0.0), "eta_ref_rad": (1e-5, 4e-6, 0.0),
    "eta_ref_dot_radps": (1e-5, 4e-6, 0.0), "eta_ref_ddot_radps2": (1e-5, 4e-6, 0.0),
    "s2": (1e-5, 4e-6, 0.0), "torque_cmd_nm": (1e-5, 4e-6, 0.0),
    # observers: c (x - x_prev) with c = (1 - a)/dt up to 63 1/s amplifies the rounding of the
    # rate state, and w carries the applied thrust/torque rounding through 1/m, 1/J. SPEC 7's
    # lockstep targets are 1e-4 m/s^2 (dhat1) and 2e-3 rad/s^2 (dhat2); with this synthetic
    # input the motors saturate (the measured attitude does not follow the torque), where the
    # applied wrench, and hence w, is most sensitive: measured up to 2e-5 / 1.2e-5 of scale.
    "dhat1_mps2": (1e-5, 5e-5, 1e-4), "dhat2_radps2": (1e-5, 5e-5, 2e-3),
    "u1_mps2": (1e-5, 5e-5, 1e-4), "thrust_cmd_n": (1e-5, 5e-5, 0.0),
    # mixer outputs: when a clamp binds, the collective/yaw re-allocation turns the absolute
    # rounding of the largest torque term (~1e-8 N m on 0.1 N m) into motor differences of
    # up to 1.4e-5; allowed 5e-5 of scale.
    "motor": (1e-5, 5e-5, 0.0), "thrust_n": (1e-5, 5e-5, 0.0), "torque_nm": (1e-5, 5e-5, 0.0),
}

LOCKSTEP_CASES = {
    "paper": ("paper", {}),
    "crazyflie": ("crazyflie", {}),  # motor model on (tau 30 ms), dhat clamps on
    "paper-plus": ("paper", {"mixer": "plus_paper"}),
    "paper-smc-only": ("paper", {"observer": "off"}),
    "crazyflie-euler-plus": ("crazyflie", {"discretisation": "euler", "mixer": "plus_paper"}),
}


def _compare(c_out, r_out):
    """Max |difference| per field, and the list of fields that break their tolerance."""
    report, failures = {}, []
    n = len(r_out)
    for name, _ in OUTPUT_FIELDS:
        c = c_out[name].astype(np.float64).reshape(n, -1)
        r = r_out[name].astype(np.float64).reshape(n, -1)
        diff = np.abs(c - r)
        report[name] = float(diff.max())
        if name in ("status", "event_flags"):
            bad = np.nonzero(diff.max(1) != 0)[0]
            if bad.size:
                k = bad[0]
                failures.append(f"{name}: {bad.size} ticks differ, first tick index {k}: "
                                f"C {c[k]} vs ref {r[k]}")
            continue
        rtol, frac, absolute = LOCKSTEP_TOL[name]
        tol = rtol * np.abs(r) + max(frac * float(np.abs(r).max()), absolute)
        excess = diff - tol
        if np.any(excess > 0):
            k, j = np.unravel_index(np.argmax(excess), excess.shape)
            failures.append(f"{name}[{j}] at tick index {k}: C {c[k, j]!r} vs ref {r[k, j]!r} "
                            f"(|d| {diff[k, j]:.3g} > tol {tol[k, j]:.3g})")
    return report, failures


@pytest.mark.parametrize("case", list(LOCKSTEP_CASES))
def test_lockstep_against_c_core_on_synthetic_flight(case):
    preset, changes = LOCKSTEP_CASES[case]
    params = hgdo.Params.preset(preset).replace(**changes)
    meas, sps = synthetic_inputs()
    c_out = hgdo.Controller(params).run_batch(meas, sps, first_tick=1)
    r_out = ReferenceController(params).run(meas, sps, first_tick=1)
    report, failures = _compare(c_out, r_out)
    assert not failures, f"{case}: " + "; ".join(failures) + f"\nmax differences: {report}"
    # the run exercised what it claims to: both loops, attitude mode, OFF, hold and cut
    flags = np.bitwise_or.reduce(r_out["event_flags"])
    assert flags & ref.F_OUTER and flags & ref.F_INNER and flags & ref.F_HOLD and flags & ref.F_CUT
    assert np.count_nonzero(r_out["status"] == ref.STATUS_ERR_INPUT) == 61
    assert r_out["status"][2600] == 0 and r_out["status"][2501] == ref.STATUS_ERR_INPUT
    if params.motor_thrust_min_n > 0.0:
        # the crazyflie cases hit the dead zone (saturated torques push motors below 0.0128 N)
        assert flags & ref.F_DEAD_ZONE


@pytest.mark.parametrize("first_tick", [0, 7])
def test_lockstep_with_off_grid_start_and_step_api(first_tick):
    # Starting off the outer grid (tick 7: the outer loop runs at once, its observer only from
    # tick 10) and driving both through their one-tick APIs with hgdo.Measurement/Setpoint.
    params = hgdo.Params.preset("crazyflie")
    meas, sps = synthetic_inputs()
    meas, sps = meas[:400].copy(), sps[:400].copy()  # position mode only, no faults
    c_ctrl, r_ctrl = hgdo.Controller(params), ReferenceController(params)
    rows = []
    for k in range(400):
        m = hgdo.Measurement(*(meas[f][k].astype(np.float64) for f in
                               ("position_m", "velocity_mps", "eta_rad", "gyro_radps")))
        s = hgdo.Setpoint("position", sps["position_m"][k], sps["velocity_mps"][k],
                          sps["acceleration_mps2"][k], float(sps["yaw_rad"][k]))
        c = c_ctrl.step(m, s, first_tick + k)
        r = r_ctrl.step(m, s, first_tick + k)
        rows.append((c, r))
    c_out = np.array([c for c, _ in rows], dtype=hgdo.OUTPUT_DTYPE)
    r_out = np.zeros(400, dtype=ref.REFERENCE_OUTPUT_DTYPE)
    for k, (_, r) in enumerate(rows):
        for name, _ in OUTPUT_FIELDS:
            r_out[name][k] = r[name]
    _, failures = _compare(c_out, r_out)
    assert not failures, "; ".join(failures)
    # step() and run() of the reference agree exactly (same float64 arithmetic)
    again = ReferenceController(params).run(meas, sps, first_tick)
    for name, _ in OUTPUT_FIELDS:
        np.testing.assert_array_equal(again[name], r_out[name])
