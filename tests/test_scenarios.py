"""Every scenario flies with every controller of its lineup and the reproduction writes its
outputs (shortened flights; the 40 s numbers are in the README, "Results")."""
import csv
import json
import math

import numpy as np
import pytest

from hgdo.simulation import paper
from hgdo.simulation import scenarios as sc
from hgdo.controller.params import OBSERVERS


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """The whole `hgdo-sim paper` pipeline with 1.5 s flights on 2 processes."""
    out = tmp_path_factory.mktemp("paper")
    with open(out / "stdout.txt", "w") as stream:
        run_ = paper.reproduce(out, jobs=2, duration_s=1.5, stream=stream, progress=False)
    return run_, out


def test_scenario_names_and_definitions():
    # unique names; the envelope scenarios (hgdo-sim montecarlo) are not in the reproduction
    assert len(sc.SCENARIOS) == len(sc.SCENARIO_LIST) + len(sc.ENVELOPE_LIST)
    assert all(s.mismatch is None for s in sc.SCENARIO_LIST)
    tables = {s.paper_table for s in sc.SCENARIO_LIST if s.paper_table}
    assert tables == {2, 3, 4}
    assert {s.start for s in sc.SCENARIO_LIST if isinstance(s.trajectory, sc.Lemniscate)} \
        == {"on", "rest"}
    for s in sc.SCENARIO_LIST + sc.ENVELOPE_LIST:
        json.dumps(sc.describe(s))             # plain data, recorded next to the results
        assert isinstance(s.seed, int)
        for c in s.controllers:
            writes = c.param_writes()
            assert writes["hgdo.observer"] == OBSERVERS[c.observer]
    with pytest.raises(ValueError, match="unknown 'nope'"):
        sc.scenario("nope")
    with pytest.raises(ValueError, match="start"):
        sc.Scenario("x", "x", start="air")
    with pytest.raises(ValueError, match="eps"):
        sc.controller("hgdo", eps=-0.1)
    with pytest.raises(ValueError, match="SMC only has no observer"):
        sc.controller("smc", eps=0.04)


def test_every_scenario_and_controller_flies(short_run):
    run_, _ = short_run
    assert len(run_.flights) == sum(len(s.controllers) for s in sc.SCENARIO_LIST)
    for (name, ctrl), fs in run_.flights.items():
        assert fs.ticks_flown == 1500 or fs.diverged, (name, ctrl)
        if name == "noise_paper_0.1":        # the stress test may crash; nothing else does
            continue
        assert not fs.diverged, (name, ctrl)
        assert all(math.isfinite(v) for v in fs.rms.values()), (name, ctrl)
        if not name.startswith("noise_paper"):
            assert fs.rms["z"] < 0.5, (name, ctrl)
        assert fs.seed == sc.SCENARIOS[name].seed


def test_the_reproduction_writes_tables_csv_json_and_figures(short_run):
    run_, out = short_run
    for name in ("tables.txt", "tables.md", "rms.csv", "results.json"):
        assert (out / name).stat().st_size > 1000, name
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted(name for name, _ in paper.FIGURES)
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size < 400_000
    text = (out / "tables.txt").read_text()
    stdout = (out / "stdout.txt").read_text()
    assert text.strip() in stdout                 # what is printed is what is written
    for scn in sc.SCENARIO_LIST:
        assert f"== {scn.name}:" in text or scn.group == "noise"
    assert "Table 2: lemniscate" in text and "0.1110" in text      # the paper beside ours
    assert "== the paper's claims in simulation" in text
    doc = json.loads((out / "results.json").read_text())
    assert set(doc["scenarios"]) == {s.name for s in sc.SCENARIO_LIST}
    flight = doc["scenarios"]["dryden"]["flights"]["hgdo_0.01"]
    assert flight["seed"] == 1 and flight["duration_s"] == 1.5
    assert doc["scenarios"]["dryden"]["definition"]["seed"] == 1
    assert doc["paper_tables"]["4"]["z"][4] == 0.065
    with open(out / "rms.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 9 * len(run_.flights)
    paper_rows = [r for r in rows if r["paper_value"]]
    assert {r["scenario"] for r in paper_rows} >= {"lemniscate_fan", "ground_effect",
                                                   "hover_fan"}
    row = next(r for r in rows if r["scenario"] == "hover_fan" and r["controller"] == "smc"
               and r["metric"] == "x" and r["window"] == "all")
    assert float(row["paper_value"]) == 0.065


def test_same_seed_same_flight_other_seed_other_flight():
    scn = sc.SCENARIOS["hover_fan"]
    ctrl = sc.controller("hgdo")
    a = sc.fly(scn, ctrl, 0.5)
    b = sc.fly(scn, ctrl, 0.5)
    c = sc.fly(scn, ctrl, 0.5, seed=99)
    np.testing.assert_array_equal(a.position, b.position)
    assert not np.array_equal(a.position, c.position)


def test_ground_effect_and_fan_act_where_they_should():
    scn = sc.SCENARIOS["ground_effect_ideal"]
    ge = sc.fly(scn, sc.controller("smc"), 2.0)
    ratio = float(sc.GroundEffect().ratio(0.1))
    assert np.mean(ge.ge_ratio) == pytest.approx(ratio, rel=2e-4)
    # d1_z = (ratio - 1) T b_z / m - k_z v_z / m with the rotors' nominal thrust T (no lag:
    # what the mixer applied); the per-rotor ratios differ by the tilt, far below 1 %
    pp = scn.plant_params()
    b_z = np.cos(ge.eta[:, 0]) * np.cos(ge.eta[:, 1])
    expected = (ge.ge_ratio - 1) * ge.thrust * b_z / pp.mass - pp.k_z * ge.velocity[:, 2] / pp.mass
    np.testing.assert_allclose(ge.d1_true[:, 2], expected, rtol=0.01, atol=1e-4)
    assert np.mean(ge.d1_true[:, 2]) > 0.025
    hover = sc.fly(sc.SCENARIOS["hover_fan_ideal"], sc.controller("hgdo"), 20.0)
    at_target = hover.t > 10.0
    wind = hover.wind[at_target]
    assert np.mean(wind[:, 1]) == pytest.approx(4.0 / 3.6, rel=0.05)   # the paper's 4 km/h
    assert np.std(wind[:, 1]) > 0.02                                   # gusty
    early = hover.t < 1.0                                              # at the origin
    assert np.max(np.abs(hover.wind[early])) < 0.1
