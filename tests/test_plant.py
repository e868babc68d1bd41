"""Tests for hgdo.plant, the reference rigid-body plant of SPEC.md section 2.

Every tolerance says where it comes from: float64 rounding (about 1e-16 relative per
operation, accumulated over N steps), the RK4 truncation error, or a finite-difference step.
"""

import math

import numpy as np
import pytest

from hgdo.simulation.plant import Plant, PlantParams, eta_from_quat, quat_from_eta, rotor_wrench

G = 9.81


def rot_zyx(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), built from the elementary rotations (SPEC section 1)."""
    cx, sx = math.cos(phi), math.sin(phi)
    cy, sy = math.cos(theta), math.sin(theta)
    cz, sz = math.cos(psi), math.sin(psi)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


# ---------------------------------------------------------------- equilibrium and free fall

@pytest.mark.parametrize("params", [PlantParams.crazyflie(), PlantParams.paper(),
                                    PlantParams.paper(geometry="plus")],
                         ids=["crazyflie", "paper-x", "paper-plus"])
def test_hover_start_with_hover_command_stays_put(params):
    plant = Plant(params)
    plant.reset(p=[0.5, -0.2, 1.0])  # default rotor forces m g/4, level, at rest
    u = [params.hover_command] * 4
    for _ in range(2000):
        plant.step(u)
    # Only rounding of u * THRUST_MAX vs m g/4 (~1e-17 N, ~1e-15 m/s^2) acts: over 2 s that is
    # ~1e-15 m. 1e-9 m still fails for a real bias (1e-6 relative thrust error -> 2e-5 m).
    assert np.max(np.abs(plant.p - [0.5, -0.2, 1.0])) < 1e-9
    assert np.max(np.abs(plant.v)) < 1e-9
    # Equal rotor forces give exactly zero torque, so attitude and rates stay exactly zero.
    assert np.max(np.abs(plant.eta)) < 1e-14
    assert np.max(np.abs(plant.omega)) < 1e-14
    assert plant.t == pytest.approx(2.0, abs=1e-9)


@pytest.mark.parametrize("substeps", [1, 3])
def test_free_fall_matches_parabola(substeps):
    plant = Plant(PlantParams.paper(), dt=1e-3, substeps=substeps)
    v0 = np.array([0.3, -0.1, 2.0])
    plant.reset(p=[0.0, 0.0, 10.0], v=v0, rotor_forces=[0.0] * 4)
    n = 1000
    for _ in range(n):
        plant.step([0.0] * 4)
    t = n * 1e-3
    # RK4 is exact on this quadratic trajectory; what remains is rounding accumulated over
    # n * substeps additions (~1e-16 * |p| each, |p| ~ 10 m) -> ~1e-12 m. Bound 1e-10 m.
    expect = np.array([0.0, 0.0, 10.0]) + v0 * t + np.array([0.0, 0.0, -0.5 * G * t * t])
    assert np.allclose(plant.p, expect, rtol=0, atol=1e-10)
    assert np.allclose(plant.v, v0 + [0.0, 0.0, -G * t], rtol=0, atol=1e-10)
    assert np.allclose(plant.acceleration, [0.0, 0.0, -G], rtol=0, atol=1e-14)


# ---------------------------------------------------------------- translational disturbance

def test_constant_external_force_gives_d1_equal_force_over_mass():
    params = PlantParams.paper()
    plant = Plant(params)
    f_ext = np.array([0.01, -0.02, 0.005])
    plant.reset(eta=(0.1, -0.2, 0.7), omega=(0.5, -0.3, 0.2))
    u = [params.hover_command, 0.6, 0.55, params.hover_command]
    for _ in range(300):
        plant.step(u, force_ext_world=f_ext)
    # Drag is off in paper(), so d1 with the actual thrust is F_ext/m exactly, at any attitude.
    # Both sides are O(1) m/s^2 sums of a few terms: rounding ~1e-15, bound 1e-12.
    assert np.allclose(plant.d1_true(), f_ext / params.mass, rtol=0, atol=1e-12)
    expect_acc = (-np.array([0, 0, G]) + plant.R @ [0, 0, plant.thrust] / params.mass
                  + f_ext / params.mass)
    assert np.allclose(plant.acceleration, expect_acc, rtol=0, atol=1e-12)
    # Against a different model thrust the lumped value gains b (T - T_model)/m.
    t_model = 0.25
    lumped = f_ext / params.mass + plant.b * (plant.thrust - t_model) / params.mass
    assert np.allclose(plant.d1_true(thrust_model=t_model), lumped, rtol=0, atol=1e-12)
    assert np.allclose(plant.b, plant.R[:, 2], rtol=0, atol=1e-15)


def test_d1_with_motor_lag_against_commanded_thrust_holds_the_lag():
    params = PlantParams.crazyflie(k_xy=0.0, k_z=0.0)
    plant = Plant(params)
    plant.reset()
    plant.step([0.8] * 4)  # motors still spinning up after one step
    lag = plant.thrust - plant.thrust_cmd
    assert lag < -1e-3
    # Relative to the commanded thrust, d1 contains exactly the thrust the lag withholds.
    assert np.allclose(plant.d1_true(plant.thrust_cmd), plant.b * lag / params.mass,
                       rtol=0, atol=1e-12)
    assert np.allclose(plant.d1_true(), 0.0, atol=1e-12)


# ---------------------------------------------------------------- rotor geometry

def test_x_geometry_m1_alone_gives_negative_roll_pitch_yaw_torque():
    params = PlantParams.crazyflie(motor_tau=0.0)
    plant = Plant(params)
    plant.reset(rotor_forces=[0.0] * 4)
    plant.step([1.0, 0.0, 0.0, 0.0])
    tau = plant.torque
    # SPEC section 5: F1 = T/4 - tx/(4a) - ty/(4a) - tz/(4 kappa), so raising F1 alone means
    # tau_x, tau_y, tau_z all negative (front-right motor, its reaction torque is -z).
    a = 0.046 / math.sqrt(2)
    fmax = params.thrust_max_per_motor
    assert np.allclose(tau, [-a * fmax, -a * fmax, -0.0069929 * fmax], rtol=1e-14, atol=0)
    assert np.all(plant.angular_acceleration < 0) and np.all(plant.omega < 0)


def test_x_allocation_equals_lever_arm_cross_products_and_inverts_spec_mixer():
    params = PlantParams.crazyflie()
    a = params.arm_length / math.sqrt(2)
    kappa = params.kappa
    pos = np.array([[a, -a, 0], [-a, -a, 0], [-a, a, 0], [a, a, 0]])  # M1..M4 (SPEC 5)
    spin = np.array([-1, 1, -1, 1])                                       # yaw reaction sign
    rng = np.random.default_rng(1)
    for _ in range(20):
        f = rng.uniform(0, 0.12, 4)
        tau_fwd = sum(np.cross(pos[i], [0, 0, f[i]]) + [0, 0, spin[i] * kappa * f[i]]
                      for i in range(4))
        T, tau = rotor_wrench(params, f)
        plant = Plant(params)
        plant.reset(rotor_forces=f)
        # Sums of four products of ~1e-3 N m: rounding ~1e-19, bound 1e-16.
        assert np.allclose(tau, tau_fwd, rtol=0, atol=1e-16)
        assert np.allclose(plant.torque, tau_fwd, rtol=0, atol=1e-16)
        assert T == pytest.approx(f.sum(), rel=1e-15) and plant.thrust == pytest.approx(T)
        # The SPEC section 5 mixer formulas must recover the forces from (T, tau).
        tx, ty, tz = tau
        mixed = [T / 4 - tx / (4 * a) - ty / (4 * a) - tz / (4 * kappa),
                 T / 4 - tx / (4 * a) + ty / (4 * a) + tz / (4 * kappa),
                 T / 4 + tx / (4 * a) + ty / (4 * a) - tz / (4 * kappa),
                 T / 4 + tx / (4 * a) - ty / (4 * a) + tz / (4 * kappa)]
        assert np.allclose(mixed, f, rtol=0, atol=1e-15)


def test_plus_geometry_matches_paper_torque_model():
    params = PlantParams.paper(geometry="plus")
    l, r = params.l, params.kQ / params.kT
    pos = np.array([[l, 0, 0], [0, -l, 0], [-l, 0, 0], [0, l, 0]])  # rotors 1..4 (SPEC 5)
    spin = np.array([1, -1, 1, -1])  # tau_z = kQ (W1^2 - W2^2 + W3^2 - W4^2)
    f = np.array([0.05, 0.07, 0.02, 0.11])
    tau_fwd = sum(np.cross(pos[i], [0, 0, f[i]]) + [0, 0, spin[i] * r * f[i]]
                  for i in range(4))
    _, tau = rotor_wrench(params, f)
    assert np.allclose(tau, tau_fwd, rtol=0, atol=1e-16)
    assert np.allclose(tau, [l * (f[3] - f[1]), l * (f[2] - f[0]),
                             r * (f[0] - f[1] + f[2] - f[3])], rtol=0, atol=1e-16)


# ---------------------------------------------------------------- motor lag

def test_motor_lag_step_reaches_63_percent_after_motor_tau():
    params = PlantParams.crazyflie()  # motor_tau = 0.03 s
    plant = Plant(params, dt=1e-3)
    plant.reset(rotor_forces=[0.0] * 4)
    fmax = params.thrust_max_per_motor
    history = []
    for _ in range(60):
        plant.step([1.0] * 4)
        history.append(plant.rotor_forces[0])
    # The lag is integrated exactly under the held command, so after 30 steps of 1 ms the
    # force is (1 - e^-1) THRUST_MAX to rounding (~1e-17 N); bound 1e-14 N.
    assert history[29] == pytest.approx(fmax * (1 - math.exp(-1)), rel=0, abs=1e-14)
    assert history[28] < 0.632 * fmax < history[29]
    assert history[59] == pytest.approx(fmax * (1 - math.exp(-2)), rel=0, abs=1e-14)


def test_motor_lag_thrust_integrates_into_velocity_correctly():
    # Level, no rotation, no drag: v_z(t) = (4 Fmax/m)(t - tau (1 - e^(-t/tau))) - g t.
    tau_m = 0.03
    params = PlantParams.paper(motor_tau=tau_m)
    plant = Plant(params)
    plant.reset(rotor_forces=[0.0] * 4)
    for _ in range(100):
        plant.step([1.0] * 4)
    t = 0.1
    fmax = params.thrust_max_per_motor
    v_expect = 4 * fmax / params.mass * (t - tau_m * (1 - math.exp(-t / tau_m))) - G * t
    # RK4 on an exponential forcing with h/tau = 1/30: error ~ (h/tau)^4 * h * |a| per step
    # ~1e-9 m/s over 100 steps at most. Bound 1e-8 m/s (a stage-time bug gives ~1e-3).
    assert plant.v[2] == pytest.approx(v_expect, rel=0, abs=1e-8)


def test_zero_motor_tau_is_instant():
    params = PlantParams.paper()
    plant = Plant(params)
    plant.reset(rotor_forces=[0.0] * 4)
    plant.step([0.25, 0.5, 0.75, 1.0])
    assert np.allclose(plant.rotor_forces, np.array([0.25, 0.5, 0.75, 1.0]) * 0.12,
                       rtol=1e-15, atol=0)


# ---------------------------------------------------------------- rigid body

def test_torque_free_spin_conserves_momentum_and_energy():
    # Asymmetric body, omega off every principal axis: the body rate tumbles, but |J w|, the
    # kinetic energy and the world-frame angular momentum R J w are invariants.
    params = PlantParams.paper(inertia=(1.4e-5, 2.0e-5, 2.9e-5))
    J = np.array(params.inertia)
    drift = {}
    for substeps in (1, 2):
        plant = Plant(params, dt=1e-3, substeps=substeps)
        plant.reset(eta=(0.1, 0.2, 0.3), omega=(4.0, -3.0, 6.0), rotor_forces=[0.0] * 4)
        L0 = plant.R @ (J * plant.omega)
        E0 = 0.5 * np.dot(J * plant.omega, plant.omega)
        for _ in range(1000):
            plant.step([0.0] * 4)
        w = plant.omega
        assert np.max(np.abs(w - [4.0, -3.0, 6.0])) > 1.0  # really tumbling
        # RK4 local error ~ (h |w|)^5 = (1e-3 * 8)^5 ~ 3e-11 relative per step, i.e. at most
        # ~3e-8 over 1000 steps; measured ~1e-13. Bound 1e-9 relative.
        assert abs(np.linalg.norm(J * w) / np.linalg.norm(L0) - 1) < 1e-9
        assert abs(0.5 * np.dot(J * w, w) / E0 - 1) < 1e-9
        drift[substeps] = np.linalg.norm(plant.R @ (J * w) - L0) / np.linalg.norm(L0)
        assert drift[substeps] < 1e-9
    # Fourth order: halving the step cuts the drift by ~16 (8 leaves room for rounding).
    assert drift[1] / drift[2] > 8


def test_d2_is_external_torque_over_inertia_on_level_still_body():
    params = PlantParams.paper()
    plant = Plant(params)
    plant.reset()
    tau_ext = np.array([1e-6, -2e-6, 5e-7])
    J = np.array(params.inertia)
    # Uneven motors too: with the default (actual) torque model their torque cancels out.
    plant.set_inputs([0.7, 0.5, 0.6, 0.4], torque_ext_body=tau_ext)
    # Level and omega = 0: H = I, dH/dt = 0, f2 = 0, so d2 = tau_ext / J. Values ~0.1 rad/s^2,
    # from sums of a few terms: rounding ~1e-16; bound 1e-12.
    assert np.allclose(plant.d2_true(), tau_ext / J, rtol=0, atol=1e-12)
    assert np.allclose(plant.d2_true(torque_model=[0, 0, 0]),
                       (plant.torque + tau_ext) / J, rtol=0, atol=1e-9)
    assert np.allclose(plant.eta_ddot, plant.angular_acceleration, rtol=0, atol=1e-12)


def test_analytic_eta_derivatives_match_finite_differences():
    # A lagged, uneven command plus an external torque: a smooth tumbling trajectory that
    # stays far from theta = +-pi/2 over 0.3 s.
    params = PlantParams.crazyflie()
    h = 1e-3
    plant = Plant(params, dt=h, substeps=4)  # RK4 error (~h^4) far below the FD error
    plant.reset(eta=(0.2, -0.3, 1.0), omega=(1.0, -0.5, 2.0))
    u = [0.55, 0.62, 0.58, 0.60]
    tau_ext = [2e-6, -1e-6, 3e-7]
    eta, eta_d, eta_dd = [], [], []
    for _ in range(300):
        plant.step(u, torque_ext_body=tau_ext)
        eta.append(plant.eta)
        eta_d.append(plant.eta_dot)
        eta_dd.append(plant.eta_ddot)
    eta, eta_d, eta_dd = map(np.array, (eta, eta_d, eta_dd))
    assert np.max(np.abs(eta[:, 1])) < 1.2
    # Central difference: error <= h^2/6 max|x'''| plus rounding ~1e-16 |x| / h.
    fd_d = (eta[2:] - eta[:-2]) / (2 * h)
    fd_dd = (eta_d[2:] - eta_d[:-2]) / (2 * h)
    # The second difference of each series over h^2 estimates the derivative the FD error
    # needs (eta''' for eta, eta'''' for eta'); factor 2 covers that estimate's own error.
    tol_d = 2 * (h * h / 6 * np.max(np.abs(np.diff(eta_d, 2, axis=0))) / h**2
                 + 1e-16 * np.max(np.abs(eta)) / h)
    tol_dd = 2 * (h * h / 6 * np.max(np.abs(np.diff(eta_dd, 2, axis=0))) / h**2
                  + 1e-16 * np.max(np.abs(eta_d)) / h)
    # eta' = H(eta) omega with omega the BODY rate (checks H and the quaternion kinematics).
    err_d = np.max(np.abs(fd_d - eta_d[1:-1]))
    assert err_d < tol_d
    # eta'' analytic (dH/dt omega + H omega') against the FD of eta'.
    err_dd = np.max(np.abs(fd_dd - eta_dd[1:-1]))
    assert err_dd < tol_dd
    # Richardson: (4 D(h) - D(2h))/3 cancels the h^2 term, so against a correct eta'' the
    # residual must collapse (to O(h^4) + rounding ~1e-16 |eta'|/h); a formula error would
    # stay. Measured ~2e-4 of err_dd; bound 1e-2 of it.
    fd2_dd = (eta_d[4:] - eta_d[:-4]) / (4 * h)
    rich = (4 * fd_dd[1:-1] - fd2_dd) / 3
    err_rich = np.max(np.abs(rich - eta_dd[2:-2]))
    assert err_rich < 1e-2 * err_dd
    # The check has teeth: dropping the dH/dt omega term is far outside the tolerance.
    h_only = []
    for k in (50, 150, 250):
        plant2 = Plant(params, dt=h, substeps=4)
        plant2.reset(eta=(0.2, -0.3, 1.0), omega=(1.0, -0.5, 2.0))
        for _ in range(k + 1):
            plant2.step(u, torque_ext_body=tau_ext)
        phi, th, _ = plant2.eta
        H = np.array([[1, math.sin(phi) * math.tan(th), math.cos(phi) * math.tan(th)],
                      [0, math.cos(phi), -math.sin(phi)],
                      [0, math.sin(phi) / math.cos(th), math.cos(phi) / math.cos(th)]])
        h_only.append(np.max(np.abs(H @ plant2.angular_acceleration - eta_dd[k])))
    assert min(h_only) > 100 * tol_dd


# ---------------------------------------------------------------- drag and wind

def test_drag_pulls_velocity_toward_wind():
    params = PlantParams.paper(k_xy=5.7e-3, k_z=6.4e-3)
    plant = Plant(params)
    plant.reset()
    wind = np.array([1.0, -2.0, 0.5])
    u = [params.hover_command] * 4
    plant.set_inputs(u, wind_world=wind)
    k = np.array([5.7e-3, 5.7e-3, 6.4e-3])
    # At rest, drag k (wind - 0)/m is the whole acceleration (thrust balances gravity).
    assert np.allclose(plant.acceleration, k * wind / params.mass, rtol=1e-12, atol=1e-15)
    assert np.allclose(plant.d1_true(), k * wind / params.mass, rtol=1e-12, atol=1e-15)
    for _ in range(2000):
        plant.step(u, wind_world=wind)
    # Linear first-order approach v = wind (1 - e^(-k t/m)); attitude stays level because
    # drag acts at the centre of mass. RK4 on a linear ODE with h k/m ~ 2e-4: error ~1e-16.
    # Bound 1e-9 m/s (rounding in the hover balance, see the hover test).
    expect = wind * (1 - np.exp(-k * 2.0 / params.mass))
    assert np.allclose(plant.v, expect, rtol=0, atol=1e-9)
    assert np.all(np.abs(plant.v - wind) < np.abs(wind))


# ---------------------------------------------------------------- inputs and validation

def test_non_finite_motor_command_is_zero_and_counted():
    params = PlantParams.paper()
    plant = Plant(params)
    plant.reset()
    plant.step([math.nan, math.inf, -math.inf, 0.5])
    assert plant.nonfinite_cmd_count == 3
    assert np.array_equal(plant.rotor_forces_cmd, [0.0, 0.0, 0.0, 0.06])
    plant.step(np.array([0.5, 0.5, np.nan, 0.5]))
    assert plant.nonfinite_cmd_count == 4
    for value in (plant.p, plant.v, plant.quaternion, plant.omega, plant.rotor_forces,
                  plant.d1_true(), plant.d2_true()):
        assert np.all(np.isfinite(value))
    # Out-of-range finite commands are clipped, not counted.
    plant.step([-0.5, 1.5, 0.0, 1.0])
    assert plant.nonfinite_cmd_count == 4
    assert np.array_equal(plant.rotor_forces_cmd, [0.0, 0.12, 0.0, 0.12])
    plant.reset()
    assert plant.nonfinite_cmd_count == 0


@pytest.mark.parametrize("field, value", [
    ("mass", 0.0), ("mass", -1.0), ("mass", math.nan), ("inertia", (1e-5, -1e-5, 2e-5)),
    ("inertia", (1e-5, 1e-5)), ("gravity", -9.81), ("arm_length", 0.0), ("kappa", 0.0),
    ("kT", 0.0), ("kQ", -1.0), ("l", 0.0), ("thrust_max_per_motor", 0.0),
    ("motor_tau", -0.01), ("k_xy", -1.0), ("k_z", math.inf), ("geometry", "h"),
])
def test_bad_parameter_raises_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}:"):
        PlantParams.crazyflie(**{field: value})


@pytest.mark.parametrize("kwargs, name", [
    (dict(dt=0.0), "dt"), (dict(dt=-1e-3), "dt"), (dict(dt=math.nan), "dt"),
    (dict(substeps=0), "substeps"), (dict(substeps=1.5), "substeps"),
])
def test_bad_plant_argument_raises_value_error_naming_it(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        Plant(PlantParams.paper(), **kwargs)


def test_bad_state_or_external_input_raises_value_error_naming_it():
    plant = Plant(PlantParams.paper())
    with pytest.raises(ValueError, match="^p:"):
        plant.reset(p=[0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="^quaternion:"):
        plant.reset(quaternion=[0, 0, 0, 0])
    with pytest.raises(ValueError, match="^rotor_forces:"):
        plant.reset(rotor_forces=[0.1, -0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="^force_ext_world:"):
        plant.step([0.5] * 4, force_ext_world=[math.inf, 0, 0])
    with pytest.raises(ValueError, match="^motor_cmd:"):
        plant.step([0.5] * 3)


# ---------------------------------------------------------------- conventions

def test_attitude_conventions_match_spec():
    eta = (0.3, -0.4, 2.5)
    plant = Plant(PlantParams.paper())
    plant.reset(eta=eta)
    # Quaternion -> R and Euler -> R agree to rounding (~1e-16).
    assert np.allclose(plant.R, rot_zyx(*eta), rtol=0, atol=1e-14)
    assert np.allclose(plant.eta, eta, rtol=0, atol=1e-14)
    assert np.allclose(eta_from_quat(quat_from_eta(eta)), eta, rtol=0, atol=1e-14)
    # A quaternion given directly is normalised, and q and -q are the same attitude.
    q = quat_from_eta(eta)
    plant.reset(quaternion=-2.0 * q)
    assert np.allclose(plant.R, rot_zyx(*eta), rtol=0, atol=1e-14)


def test_named_parameter_sets():
    cf = PlantParams.crazyflie()
    assert (cf.mass, cf.arm_length, cf.kappa, cf.thrust_max_per_motor, cf.motor_tau) == \
        (0.029, 0.046, 0.0069929, 0.12, 0.03)
    assert cf.inertia == (16.571710e-6, 16.655602e-6, 29.261652e-6)
    assert (cf.k_xy, cf.k_z, cf.geometry) == (5.7e-3, 6.4e-3, "x")
    pp = PlantParams.paper()
    assert (pp.mass, pp.inertia, pp.kT, pp.kQ, pp.l) == \
        (0.028, (1.4e-5, 1.4e-5, 2.17e-5), 2.88e-8, 7.24e-10, 0.092)
    assert (pp.motor_tau, pp.k_xy, pp.k_z) == (0.0, 0.0, 0.0)
    assert cf.replace(mass=0.03).mass == 0.03
    with pytest.raises(Exception):
        cf.mass = 1.0  # frozen: a Plant's precomputed coefficients cannot go stale
