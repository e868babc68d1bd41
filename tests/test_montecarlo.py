"""hgdo-sim montecarlo: per-flight seeding (the same flights however they are distributed:
in this process, on local worker processes, on a Dask LocalCluster), the plant sampled from
the seed (a re-flight reproduces it), the summary, and the command line's failure paths."""
import dataclasses
import json
import sys

import numpy as np
import pytest

from hgdo.simulation import montecarlo as mc
from hgdo.simulation import scenarios as sc
from hgdo import sim

# A small envelope: 24 flights of 4 s (a few seconds in all), lag up to 150 ms.
FLIGHTS = 24
DURATION_S = 4.0
SCN = sc.scenario("envelope")


def small_run(ex, batch=None):
    return mc.run(SCN, FLIGHTS, duration_s=DURATION_S, ex=ex, batch=batch)


@pytest.fixture(scope="module")
def reference():
    """The run in this process, one flight per batch."""
    return small_run(mc.LocalExecutor(1), batch=1)


def test_flight_seeds_depend_only_on_base_seed_and_index():
    seeds = [mc.flight_seed(100, i) for i in range(50)]
    assert len(set(seeds)) == 50 and all(0 <= s < 2 ** 31 for s in seeds)
    assert mc.flight_seed(100, 7) == seeds[7] and mc.flight_seed(101, 7) != seeds[7]


def test_local_processes_and_batching_give_identical_json(reference):
    other = small_run(mc.LocalExecutor(2), batch=5)
    assert json.dumps(other.to_json(), sort_keys=True) == \
        json.dumps(reference.to_json(), sort_keys=True)
    assert [f["index"] for f in reference.flights] == list(range(FLIGHTS))
    # the flights differ from each other (each has its own plant and weather)
    rms = [f["rms_3d_m"] for f in reference.flights if not f["diverged"]]
    assert len(set(rms)) == len(rms)


def test_dask_local_cluster_gives_identical_json(reference):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = small_run(mc.DaskExecutor(client), batch=4)
    assert res.executor.startswith("dask")
    assert json.dumps(res.to_json(), sort_keys=True) == \
        json.dumps(reference.to_json(), sort_keys=True)


def test_a_reflight_by_seed_reproduces_the_plant_and_the_flight(reference):
    """What `hgdo-sim --scenario envelope --seed S` flies (scenarios.fly with the seed) is the
    Monte Carlo flight: same sampled plant, same RMS (bit for bit: same inputs, same C)."""
    rec = reference.flights[5]
    f = sc.fly(SCN, SCN.controllers[0], DURATION_S, rec["seed"])
    assert sc.describe_plant(SCN.plant_params(rec["seed"]), SCN.nominal_plant()) == rec["plant"]
    np.testing.assert_array_equal(f.rms_position_error(),
                                  [rec["rms_x_m"], rec["rms_y_m"], rec["rms_z_m"]])


def test_mismatch_samples_stay_in_their_ranges_and_keep_their_draws():
    mm = sc.Mismatch()
    nominal = SCN.nominal_plant()
    plants = [mm.sample(nominal, s)[0] for s in range(300)]
    lag = np.array([p.motor_tau for p in plants])
    mass = np.array([p.mass / nominal.mass - 1 for p in plants])
    assert lag.min() >= 0.02 and lag.max() <= 0.15 and np.ptp(lag) > 0.12
    assert np.abs(mass).max() <= 0.2 and np.ptp(mass) > 0.35
    # a different lag range moves only the lag
    a = mm.sample(nominal, 3)[0]
    b = dataclasses.replace(mm, motor_tau_s=(0.0, 0.01)).sample(nominal, 3)[0]
    assert a.mass == b.mass and a.inertia == b.inertia and a.motor_tau != b.motor_tau
    with pytest.raises(ValueError, match="motor_tau_s"):
        sc.Mismatch(motor_tau_s=(0.1, 0.05))


def test_summary_counts_divergence_and_names_the_worst():
    """The paper preset with a 150 ms motor lag loses the vehicle (issue 13: it diverges
    from about 65 ms); those flights are counted, have no RMS and come first in the worst."""
    scn = dataclasses.replace(sc.scenario("envelope_paper"),
                              mismatch=sc.Mismatch(motor_tau_s=(0.0, 0.15)))
    res = mc.run(scn, 12, duration_s=6.0, ex=mc.LocalExecutor(1))
    s = res.summary()
    div = [f for f in res.flights if f["diverged"]]
    assert 0 < s["diverged"] == len(div) < 12
    assert all(f["rms_3d_m"] is None for f in div)
    assert s["diverged_lag_min_s"] == min(f["plant"]["motor_tau_s"] for f in div)
    worst = res.worst(len(div) + 1)
    assert all(f["diverged"] for f in worst[:len(div)]) and not worst[-1]["diverged"]
    text = mc.format_summary(res)
    assert f"{s['diverged']} diverged" in text


def test_cli_writes_json_and_figures(tmp_path, capsys):
    out = tmp_path / "mc"
    assert sim.main(["montecarlo", "--flights", "4", "--duration", "2", "--jobs", "1",
                     "--lag", "0.03:0.05", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads((out / "envelope.json").read_text())
    assert data["summary"]["flights"] == 4 and len(data["flights"]) == 4
    assert all(0.03 <= f["plant"]["motor_tau_s"] <= 0.05 for f in data["flights"])
    for name in ("rms_cdf", "lag_mass", "worst"):
        assert (out / f"envelope_{name}.png").stat().st_size > 10_000
    # custom ranges: the re-flight command carries them
    assert "--lag 0.03:0.05" in text and "--seeds" in text


@pytest.mark.parametrize("argv, message", [
    (["--lag", "0.1"], "LOW:HIGH"),
    (["--lag", "0.1:0.05"], "motor_tau_s"),
    (["--mass", "2"], "0.9"),
    (["--scenario", "nope"], "unknown 'nope'"),
    (["--flights", "0"], ">= 1"),
    (["--param", "eps1"], "NAME=VALUE"),
])
def test_cli_mistakes_get_one_clear_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        mc.main(argv + ["--no-plot", "--flights", "1"] if "--flights" not in argv
                else argv + ["--no-plot"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_rejected_parameter_write_is_one_line(capsys, tmp_path):
    with pytest.raises(SystemExit):
        mc.main(["--flights", "1", "--duration", "1", "--jobs", "1", "--no-plot",
                 "--param", "eps1=-1", "--out", str(tmp_path)])
    assert "rejected" in capsys.readouterr().err


def test_scheduler_without_dask_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)     # import distributed fails
    with pytest.raises(SystemExit):
        mc.main(["--scheduler", "tcp://127.0.0.1:1", "--no-plot"])
    assert "pip install 'hgdo[cluster]'" in capsys.readouterr().err


def test_the_realistic_envelope_has_every_non_ideality_on():
    """The envelope scenarios fly the realistic vehicle (dead zone at THRUST_MIN, battery sag)
    and sensing (lagged estimate, 80 Hz gyro filter); the plain one is the rigid body."""
    from hgdo.simulation.plant import THRUST_MIN_N
    for name in ("envelope", "envelope_hover"):
        scn = sc.scenario(name)
        pp = scn.nominal_plant()
        assert pp.thrust_min_per_motor == THRUST_MIN_N == 0.0128
        assert pp.battery_sag_per_s > 0 and pp.battery_sag_load > 0
        assert scn.sensing.estimate_tau_s > 0 and scn.sensing.gyro_lpf_hz == 80.0
        assert scn.mismatch == sc.Mismatch()
    plain = sc.scenario("envelope_plain")
    assert plain.sensing is None and plain.nominal_plant().thrust_min_per_motor == 0.0
