"""The closed loop in C (sim/hgdo_sim.c via hgdo.fastsim) against the Python references: its
plant against plant.py, its flights against sim.fly(driver=FirmwareDriver(...)), and the
position-dependent additions (ground effect, fan, drag moment) against their formulas."""
import math

import numpy as np
import pytest

from hgdo import fastsim, scenarios, sim
from hgdo.simulation.plant import Plant, PlantParams, Sensing

PLANTS = {
    "paper": PlantParams.paper(),
    "crazyflie": PlantParams.crazyflie(),                 # motor lag, drag
    "plus_substeps": PlantParams.paper(geometry="plus", motor_tau=0.02, k_xy=5.7e-3),
    # dead zone, battery sag (fast enough to cap within the 3 s), per-motor spread
    "realistic": PlantParams.crazyflie_realistic(battery_sag_per_s=0.05,
                                                 motor_scale=(1.05, 0.95, 1.0, 0.9)),
}


def random_inputs(pp, n, seed):
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.standard_normal((n, 4)), axis=0) * 0.003
    motor = np.clip(pp.hover_command + walk + 0.02 * rng.standard_normal((n, 4)), 0.0, 1.0)
    return (motor, 0.01 * rng.standard_normal((n, 3)), 1e-6 * rng.standard_normal((n, 3)),
            rng.standard_normal((n, 3)))


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_c_plant_matches_plant_py(name):
    """Same motor commands, force, torque and wind in: the C plant's states, rotor forces and
    true disturbances equal plant.py's to 1e-9 relative over 3 s (same equations in the same
    order; the C build has -ffp-contract=off, so in practice they agree bit for bit)."""
    pp = PLANTS[name]
    substeps = 2 if name == "plus_substeps" else 1
    n = 3000
    motor, force, torque, wind = random_inputs(pp, n, seed=len(name))
    start = dict(p=(0.1, -0.2, 0.5), v=(0.2, 0.0, -0.1), eta=(0.1, -0.2, 0.3),
                 omega=(0.5, -0.3, 0.2))
    plant = Plant(pp, substeps=substeps)
    plant.reset(**start)
    ref = np.zeros((n, 17))
    d1, d2 = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        plant.step(motor[k], force[k], torque[k], wind[k])
        ref[k] = np.concatenate([plant.p, plant.v, plant.quaternion, plant.omega,
                                 plant.rotor_forces])
        d1[k], d2[k] = plant.d1_true(), plant.d2_true()
    states, c1, c2 = fastsim.run_plant(pp, motor, force, torque, wind, substeps=substeps,
                                       **start)
    assert np.all(np.isfinite(states))
    for got, want in ((states, ref), (c1, d1), (c2, d2)):
        scale = np.maximum(np.abs(want), 1.0)
        assert np.max(np.abs(got - want) / scale) < 1e-9
    assert np.ptp(ref[:, 2]) > 0.01 and np.ptp(ref[:, 13]) > 0.001  # it moved
    if name == "realistic":   # the non-idealities were exercised, not only switched on
        cmd = np.clip(motor, 0.0, 1.0) * pp.thrust_max_per_motor
        t = np.arange(n) * 1e-3
        cap = (1.0 - pp.battery_sag_per_s * t - pp.battery_sag_load * np.clip(
            motor, 0.0, 1.0).mean(axis=1)) * pp.thrust_max_per_motor
        assert np.mean(cmd > cap[:, None]) > 0.05    # the battery capped the motors


def test_dead_zone_battery_cap_and_motor_scale_act_on_the_rotor_force():
    """One step without lag: a command below THRUST_MIN gives 0 N, one above the battery's
    cap gives the cap, and each rotor gets its factor; the C plant agrees with plant.py."""
    pp = PlantParams.crazyflie_realistic(motor_tau=0.0, motor_scale=(1.0, 1.1, 1.0, 0.9))
    u = np.array([[0.05, 0.5, 0.99, 1.0]])      # 0.006 N is inside the 0.0128 N dead zone
    states, _, _ = fastsim.run_plant(pp, u)
    mean_u = float(u.mean())
    cap = (1.0 - pp.battery_sag_load * mean_u) * pp.thrust_max_per_motor
    expected = [0.0, 0.5 * 0.12 * 1.1, cap, cap * 0.9]
    np.testing.assert_allclose(states[0, 13:17], expected, rtol=1e-12)
    plant = Plant(pp)
    plant.step(u[0])
    np.testing.assert_allclose(plant.rotor_forces, expected, rtol=1e-12)
    with pytest.raises(ValueError, match="motor_scale"):
        PlantParams.crazyflie(motor_scale=(1.0, 1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="battery_sag_load"):
        PlantParams.crazyflie(battery_sag_load=1.0)


@pytest.mark.parametrize("preset, pp, kwargs", [
    ("paper", PlantParams.paper(), {}),
    ("crazyflie", PlantParams.crazyflie(),
     dict(state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=7)),
], ids=["paper", "crazyflie-100Hz-noise"])
def test_fast_flight_matches_the_python_loop_through_the_adapter(preset, pp, kwargs):
    """The same 2 s flight twice: hgdo.sim.fly with FirmwareDriver (Python loop, plant.py,
    firmware.fill_state/fill_setpoint/power_distribution) and fastsim.fly (all in C). The
    controller sees float32-rounded inputs either way; the noise is drawn in the same order
    from the same seed. Trajectories agree to 1e-9 m over the first second and the RMS
    errors to 1e-6 relative (they are in fact identical on this machine)."""
    force = sim.sinusoidal_force(pp.mass)
    slow = sim.fly(None, pp, 2.0, sim.lemniscate, force_fn=force,
                   driver=sim.FirmwareDriver(preset), **kwargs)
    fast = fastsim.fly(pp, 2.0, sim.lemniscate, preset=preset, force=force, **kwargs)
    first = slow.t <= 1.0
    for name in ("position", "velocity", "eta", "omega"):
        np.testing.assert_allclose(getattr(fast, name)[first], getattr(slow, name)[first],
                                   rtol=0, atol=1e-9, err_msg=name)
    for name in ("motor", "dhat1", "dhat2", "eta_cmd", "thrust"):
        np.testing.assert_allclose(getattr(fast, name)[first], getattr(slow, name)[first],
                                   rtol=0, atol=1e-6, err_msg=name)
    np.testing.assert_allclose(fast.rms_position_error(), slow.rms_position_error(),
                               rtol=1e-6)
    np.testing.assert_allclose(fast.rms_attitude(), slow.rms_attitude(), rtol=1e-6,
                               atol=1e-9)
    np.testing.assert_array_equal(fast.status, slow.status)
    np.testing.assert_allclose(fast.d1_true, slow.d1_true, rtol=0, atol=1e-6)
    assert not fast.diverged and fast.ticks_flown == 2000


def test_fast_flight_matches_the_python_loop_with_the_vehicle_non_idealities():
    """The realistic plant (dead zone, battery sag, per-motor spread) and sensing chain
    (estimate lagging 20 ms, 80 Hz gyro low-pass) flown both ways: the same tolerances as
    the flight test above (the same operations in the same order in C and Python)."""
    pp = PlantParams.crazyflie_realistic(motor_scale=(1.03, 0.97, 1.0, 1.02))
    kwargs = dict(state_rate_hz=100, noise=sim.SensorNoise.crazyflie(), seed=3,
                  sensing=fastsim.SensorModel.crazyflie())
    force = sim.sinusoidal_force(pp.mass)
    slow = sim.fly(None, pp, 1.5, sim.lemniscate, force_fn=force,
                   driver=sim.FirmwareDriver("crazyflie"), **kwargs)
    fast = fastsim.fly(pp, 1.5, sim.lemniscate, preset="crazyflie", force=force, **kwargs)
    for name in ("position", "velocity", "eta", "omega"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0,
                                   atol=1e-9, err_msg=name)
    for name in ("motor", "dhat1", "dhat2", "thrust"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0,
                                   atol=1e-6, err_msg=name)
    # and the sensing changed the flight (it is not a no-op)
    plain = fastsim.fly(pp, 1.5, sim.lemniscate, preset="crazyflie", force=force,
                        **dict(kwargs, sensing=None))
    assert np.max(np.abs(plain.motor - fast.motor)) > 1e-3


def test_sensing_filters_lag_and_low_pass():
    """The estimate's first-order lag reaches 63 % of a step after tau; the gyro biquad has
    unit DC gain and -3 dB at its cut-off (Butterworth), checked on the filter itself."""
    model = fastsim.SensorModel(estimate_tau_s=0.02, gyro_lpf_hz=80.0)
    sens = Sensing(model, 1e-3, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for _ in range(20):
        p, _ = sens.estimate((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert p[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    b0, b1, b2, a1, a2 = model.gyro_biquad(1e-3)
    assert (b0 + b1 + b2) / (1.0 + a1 + a2) == pytest.approx(1.0, rel=1e-12)
    z = np.exp(-2j * np.pi * 80.0 * 1e-3)
    gain = abs((b0 + b1 * z + b2 * z * z) / (1.0 + a1 * z + a2 * z * z))
    assert gain == pytest.approx(1.0 / math.sqrt(2.0), rel=1e-9)
    with pytest.raises(ValueError, match="gyro_lpf_hz"):
        fastsim.SensorModel(gyro_lpf_hz=600.0)


def test_vector_lemniscate_equals_sim_lemniscate():
    track = scenarios.Lemniscate().track(4000)
    for k in (0, 1, 1234, 3999):
        sp = sim.lemniscate(k * 1e-3)
        np.testing.assert_allclose(track.position[k], sp.position_m, atol=1e-15)
        np.testing.assert_allclose(track.velocity[k], sp.velocity_mps, atol=1e-15)
        np.testing.assert_allclose(track.acceleration[k], sp.acceleration_mps2, atol=1e-15)
    force = scenarios.PaperSinusoid().force(4000, 0.028)
    np.testing.assert_allclose(force[1234], sim.sinusoidal_force(0.028)(1.234), rtol=1e-12)


def test_ground_effect_thrust_ratio_is_cheeseman_bennett():
    """Level at rest at 0.1 m with hover forces: d1_z = (T_IGE/T_OGE - 1) T/m."""
    pp = PlantParams.paper()
    ge = fastsim.GroundEffect()
    n = 1
    motor = np.full((n, 4), pp.hover_command)
    _, d1, _ = fastsim.run_plant(pp, motor, p=(0.0, 0.0, 0.1), ground_effect=ge)
    ratio = 1.0 / (1.0 - (0.0225 / (4 * 0.1)) ** 2)
    assert ratio == pytest.approx(float(ge.ratio(0.1)))
    assert d1[0, 2] == pytest.approx((ratio - 1.0) * pp.gravity, rel=1e-4)
    assert abs(d1[0, 0]) < 1e-12
    # clamped near the ground: finite, at the ratio of height_min
    _, d1, _ = fastsim.run_plant(pp, motor, p=(0.0, 0.0, -0.5), ground_effect=ge)
    assert d1[0, 2] == pytest.approx((float(ge.ratio(0.0)) - 1.0) * pp.gravity, rel=1e-3)
    # rolled: the lower rotors push harder, a restoring roll torque appears in d2
    _, _, d2 = fastsim.run_plant(pp, motor, p=(0.0, 0.0, 0.05), eta=(0.2, 0.0, 0.0),
                                 ground_effect=ge)
    assert d2[0, 0] < -1.0


def test_fan_region_wind_follows_its_profile():
    fan = fastsim.Fan(origin_m=(0.0, 0.0, 0.5), direction=(0.0, 2.0, 0.0), speed_mps=2.0,
                      radius_m=0.1, length_m=1.0)
    assert float(fan.profile((0.0, 1.0, 0.5))) == pytest.approx(0.5)
    assert float(fan.profile((0.1, 0.0, 0.5))) == pytest.approx(math.exp(-0.5))
    assert float(fan.profile((0.0, -0.1, 0.5))) == 0.0          # behind the fan
    pp = PlantParams.paper(k_xy=5.7e-3, k_z=6.4e-3)
    track = scenarios.HoverAt(target_m=(0.05, 0.5, 0.5), start_m=(0.05, 0.5, 0.5)).track(500)
    f = fastsim.fly(pp, 0.5, track, fan=fan)
    start = np.vstack([track.position[:1], f.position[:-1]])   # held over each tick
    expected = fan.profile(start)[:, None] * 2.0 * np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(f.wind, expected, atol=1e-12)
    assert f.wind[0, 1] == pytest.approx(2.0 * math.exp(-0.5 * 0.25) / 1.5, rel=1e-9)


def test_drag_moment_arm_turns_wind_into_a_roll_torque():
    """Level, at rest, in a 1 m/s wind along +y: F_drag = k_xy [0, 1, 0] N in the body frame,
    tau = [0, 0, h] x F = [-h k_xy, 0, 0]; d2_x = tau_x / Jx."""
    pp = PlantParams.paper(k_xy=5.7e-3, k_z=6.4e-3)
    motor = np.full((1, 4), pp.hover_command)
    _, _, d2 = fastsim.run_plant(pp, motor, wind=np.array([[0.0, 1.0, 0.0]]),
                                 cp_height_m=0.002)
    assert d2[0, 0] == pytest.approx(-0.002 * 5.7e-3 / pp.inertia[0], rel=1e-3)
    assert abs(d2[0, 1]) < 1e-6


def test_a_crash_stops_the_loop_and_leaves_nan():
    pp = PlantParams.paper()
    n = 2000
    force = np.tile([0.0, 0.0, 100.0], (n, 1))                # 3600 m/s^2 upwards
    f = fastsim.fly(pp, 2.0, scenarios.Lemniscate().track(n), force=force)
    assert f.diverged and f.ticks_flown < n
    assert np.all(np.isnan(f.position[f.ticks_flown:]))
    assert np.all(np.isfinite(f.position[:f.ticks_flown]))
    assert np.all(np.isnan(scenarios.rms(f)["x"]))


def test_bad_inputs_are_refused():
    pp = PlantParams.paper()
    with pytest.raises(ValueError, match="duration_s"):
        fastsim.fly(pp, 0.0, sim.lemniscate)
    with pytest.raises(ValueError, match="force"):
        fastsim.fly(pp, 0.1, sim.lemniscate, force=np.zeros((5, 3)))
    with pytest.raises(ValueError, match="finite"):
        fastsim.fly(pp, 0.01, sim.lemniscate, wind=np.full((10, 3), np.nan))
    with pytest.raises(ValueError, match="rejected"):
        fastsim.fly(pp, 0.01, sim.lemniscate, param_writes={"hgdo.eps1": -1.0})
