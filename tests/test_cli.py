"""hgdo-sim: the default run, `paper`, `list`, `bench`, single runs and every error path."""
import importlib.metadata
import json
import subprocess
import sys

import pytest

from hgdo.simulation import scenarios as sc
from hgdo import sim


def run(capsys, *argv):
    assert sim.main(list(argv)) == 0
    return capsys.readouterr().out


def test_console_script_is_installed_for_main():
    eps = importlib.metadata.entry_points(group="console_scripts")
    script = next(e for e in eps if e.name == "hgdo-sim")
    assert script.value == "hgdo.cli.sim:main"


def test_default_run_prints_the_table_and_writes_the_figure(capsys, tmp_path):
    out = run(capsys, "--duration", "2", "--out", str(tmp_path))
    assert "through controllerOutOfTree" in out
    assert "HGDO eps=0.01" in out and "SMC only" in out and "x [mm]" in out
    assert (tmp_path / "default_lemniscate.png").stat().st_size > 10_000
    out = run(capsys, "--duration", "1", "--eps", "0.04", "--no-plot", "--out",
              str(tmp_path / "none"))
    assert "HGDO eps=0.04" in out and not (tmp_path / "none").exists()


def test_paper_command_writes_its_files(capsys, tmp_path):
    out = run(capsys, "paper", "--duration", "0.5", "--jobs", "1", "--no-plot", "--seed", "4",
              "--out", str(tmp_path))
    assert "== hover_fan:" in out and "Table 4" in out
    assert "the paper's claims in simulation" in out
    for name in ("tables.txt", "tables.md", "rms.csv", "results.json"):
        assert (tmp_path / name).exists()
    assert not list(tmp_path.glob("*.png"))
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["scenarios"]["hover_fan"]["flights"]["smc"]["seed"] == 4


def test_list_names_every_scenario_and_controller(capsys):
    out = run(capsys, "list")
    for name in sc.SCENARIOS:
        assert name in out
    for kind in sc.CONTROLLER_KINDS:
        assert kind in out


def test_single_run_with_every_option(capsys, tmp_path):
    out = run(capsys, "--scenario", "hover_fan", "--controller", "hgdo", "--controller", "smc",
              "--controller", "eso", "--eps", "0.04", "--seed", "3", "--duration", "1",
              "--plot", "--out", str(tmp_path))
    assert "HGDO eps=0.04" in out and "ESO eps=0.04" in out and "SMC only" in out
    assert "seed 3" in out and "|| " in out          # the paper's Table 4 beside it
    assert (tmp_path / "hover_fan.png").exists()
    out = run(capsys, "--scenario", "dryden", "--duration", "0.5")
    assert "UDE tau=0.01, paper start" in out        # the scenario's own lineup


def test_bench_reports_the_wall_time(capsys):
    out = run(capsys, "bench", "--repeat", "1")
    assert "40 s flight at 1 kHz" in out and "ns per tick" in out


@pytest.mark.parametrize("argv, message", [
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["--scenario", "nope"], "scenario: unknown 'nope'"),
    (["--controller", "pid"], "controller: unknown 'pid'"),
    (["--controller", "hgdo", "--eps", "0"], "--eps: must be a finite number > 0"),
    (["--controller", "hgdo", "--eps", "-1"], "--eps: must be a finite number > 0"),
    (["--eps", "fast"], "--eps: expected a number, got 'fast'"),
    (["--duration", "nan"], "--duration: must be a finite number > 0"),
    (["--duration", "1e6"], "--duration: must be at most 600"),
    (["--seed", "-1"], "--seed: must be >= 0"),
    (["--seed", "1.5"], "--seed: expected an integer"),
    (["--seed", "2"], "--seed: the default run has no random input"),
    (["--controller", "smc", "--eps", "0.04"], "SMC only has no observer"),
    (["--scenario", "dryden", "--eps", "0.04"], "--eps needs --controller"),
    (["--controller", "hgdo", "--controller", "hgdo"], "names one controller twice"),
    (["paper", "--scenario", "dryden"], "paper flies every scenario"),
    (["paper", "--jobs", "0"], "--jobs must be >= 1"),
    (["--plot", "--no-plot"], "contradict"),
])
def test_bad_arguments_exit_with_a_clear_message(capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        sim.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert err.startswith("usage: hgdo-sim")


def test_module_entry_point_runs():
    done = subprocess.run([sys.executable, "-m", "hgdo.sim", "list"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and "hover_fan" in done.stdout
    bad = subprocess.run([sys.executable, "-m", "hgdo.sim", "--scenario", "x"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown 'x'" in bad.stderr


def test_ctrl_c_in_paper_ends_at_once_without_traceback_or_partial_results(tmp_path):
    # Ctrl-C while the figures are written (the longest phase): the child drawing them is
    # ended, nothing reaches --out, one line instead of a traceback per worker
    import signal
    import time
    out = tmp_path / "paper"
    proc = subprocess.Popen([sys.executable, "-u", "-m", "hgdo.sim", "paper", "--duration",
                             "0.5", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if "writing figures" in line:
            break
    assert any("writing figures" in x for x in lines), "".join(lines)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    rest, _ = proc.communicate(timeout=30)
    ended_s = time.monotonic() - t0
    text = "".join(lines) + rest
    assert proc.returncode == 130, text
    # it was 12 s; well under 1 s on an idle machine, 5 s leaves room for a loaded one
    assert ended_s < 5.0, ended_s
    assert "Traceback" not in text and "interrupted (Ctrl-C)" in text, text
    assert not out.exists() and not list(tmp_path.glob(".paper.incomplete-*"))


def test_out_that_cannot_be_written_is_refused_before_running(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exc:
        sim.main(["paper", "--out", str(blocker / "paper")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"{blocker} is a file, not a folder" in err and "Traceback" not in err


def test_main_dispatches_through_one_table():
    # a new subcommand is a name in COMMANDS and a handler in COMMAND_HANDLERS
    assert set(sim.COMMANDS) | {None} == set(sim.COMMAND_HANDLERS)
