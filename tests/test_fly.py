"""hgdo-fly against hgdo-sitl: a short lemniscate end to end, and every failure path ends with
the motors stopped.

``python -m hgdo.fly`` and ``python -m hgdo.sitl`` run as subprocesses of this interpreter (so
the tests work before the console entry points are installed), each with a timeout; the SITL
processes come from ``test_sitl.SitlProcess`` (free port, output collected, ``--exit-after``).
cflib runs unmodified on the client side.
"""
from __future__ import annotations

import csv
import math
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from test_sitl import SitlProcess, watchdog  # noqa: F401  (the autouse watchdog fixture)

pytest.importorskip("cflib", reason="cflib 0.1.34 not installed (pip install '.[fly]')")

FAST = ["--estimator-settle", "0", "--settle", "0.5", "--no-plot"]


def fly_cmd(uri, tmp_path, *args):
    return [sys.executable, "-u", "-m", "hgdo.fly", "--uri", uri, "--cache",
            str(tmp_path / "cache"), "--out", str(tmp_path / "out"), *args]


def run_fly(uri, tmp_path, *args, timeout_s=60.0):
    proc = subprocess.run(fly_cmd(uri, tmp_path, *args), capture_output=True, text=True,
                          timeout=timeout_s)
    return proc.returncode, proc.stdout + proc.stderr


class FlyProcess:
    """hgdo-fly in the background, its output collected line by line."""

    def __init__(self, cmd):
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern, timeout_s):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(re.search(pattern, line) for line in self.lines):
                return True
            if self.proc.poll() is not None and not self._reader.is_alive():
                return False
            time.sleep(0.05)
        return False

    def finish(self, timeout_s):
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            raise
        self._reader.join(5)
        return code, "\n".join(self.lines)


def rms_row(output):
    m = re.search(r"^hgdo \(flown\)\s+([-\d.]+)\s+([-\d.]+)\s+([-\d.]+)\s+([-\d.]+)\s+"
                  r"([-\d.]+)\s+([-\d.]+)\s*$", output, re.M)
    assert m, output
    return [float(v) for v in m.groups()]


def final_z(sitl_output):
    m = re.findall(r"z = (-?[\d.]+) m", sitl_output)
    return float(m[-1]) if m else math.nan


# ---- the end-to-end flight ------------------------------------------------------------------

def test_fly_flies_and_logs_a_lemniscate_against_the_sitl(tmp_path):
    with SitlProcess() as sitl:
        # a session before the flight: cflib's close_link leaves a streamed (zero) setpoint
        # that outranks the high-level commander, which hgdo-fly must hand control back to
        listing = subprocess.run([sys.executable, "-m", "hgdo.fly", "params", "list", "--uri",
                                  sitl.uri, "--cache", ""], capture_output=True, text=True,
                                 timeout=40)
        assert listing.returncode == 0, listing.stdout + listing.stderr
        code, out = run_fly(sitl.uri, tmp_path, "--period", "6", "--set", "eps1=0.06",
                            "--preset", "crazyflie", *FAST[:-1], timeout_s=70)
        sitl_out = sitl.stop()
    assert code == 0, out + "\n--- sitl ---\n" + sitl_out
    assert "hgdo.preset = 1" in out and "hgdo.eps1 = 0.0599999" in out
    # the RMS table, as hgdo-sim prints it: a 6 s figure of eight of 0.5 m is tracked to a few
    # centimetres (period 6 s: up to 1 m/s), height to millimetres
    x, y, z, phi, theta, psi = rms_row(out)
    assert x < 30 and y < 60 and z < 10, out
    assert all(math.isfinite(v) for v in (phi, theta, psi))
    assert (tmp_path / "out" / "flight_lemniscate.png").stat().st_size > 10_000
    # the CSV: 100 Hz rows on the vehicle's clock with every logged variable
    with open(tmp_path / "out" / "flight.csv") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t_ms"]) for r in rows])
    assert np.median(np.diff(t)) == 10 and len(rows) > 900
    for name in ("hgdo.d1x", "hgdo.thrust", "hgdo.tqz", "hgdo.cycMean", "ctrltarget.y",
                 "stateEstimate.vz"):
        assert name in rows[0]
    flown = [r for r in rows if r["phase"] == "trajectory"]
    assert max(float(r["stateEstimate.y"]) for r in flown) > 0.4      # it did fly the eight
    assert all(int(r["hgdo.status"]) == 0 for r in flown)
    # the vehicle: took off, flew the uploaded trajectory, landed, motors off on the ground
    for pattern in (r"hl: takeoff", r"hl: trajectory 1: \d+ pieces", r"hl: land",
                    r"motors off \(controller output zero"):
        assert re.search(pattern, sitl_out), sitl_out
    assert "Exception, free fall" not in sitl_out.split("hl: land")[0]
    assert final_z(sitl_out) < 0.02


# ---- failure paths: motors stopped, nothing left flying ------------------------------------

def test_rejected_parameter_ends_the_run_before_arming(tmp_path):
    with SitlProcess() as sitl:
        code, out = run_fly(sitl.uri, tmp_path, "--set", "eps1=-1", *FAST)
        code2, out2 = run_fly(sitl.uri, tmp_path, "--set", "noSuchParam=1", *FAST)
        sitl_out = sitl.stop()
    assert code == 2, out
    assert "hgdo.eps1: rejected by the controller" in out and "not flying" in out
    assert code2 == 2 and "not in the Crazyflie's parameter table" in out2
    assert "hgdo: parameter write rejected" in sitl_out
    assert "arming request" not in sitl_out and "motors on" not in sitl_out


def test_ctrl_c_in_flight_lands_and_stops_the_motors(tmp_path):
    with SitlProcess() as sitl:
        fly = FlyProcess(fly_cmd(sitl.uri, tmp_path, "--period", "8", *FAST))
        assert fly.wait_for(r"trajectory uploaded", 40), "\n".join(fly.lines)
        time.sleep(1.0)
        fly.proc.send_signal(signal.SIGINT)
        code, out = fly.finish(30)
        sitl_out = sitl.stop()
    assert code == 130, out
    assert "interrupted (Ctrl-C): landing" in out and "landed, motors off" in out
    after = sitl_out.split("hl: trajectory")[1]
    assert re.search(r"hl: land", after) and re.search(r"motors off", after), sitl_out
    assert final_z(sitl_out) < 0.02
    assert "first" in out and rms_row(out)            # the RMS of the part flown


def test_link_drop_mid_flight_stops_the_motors(tmp_path):
    with SitlProcess("--fault-link-drop-after", "3.5") as sitl:
        code, out = run_fly(sitl.uri, tmp_path, "--period", "8", *FAST)
        stopped = sitl.wait_for(r"motors off \(supervisor: Exception, free fall\)", 5.0)
        sitl_out = sitl.stop()
    assert code == 3, out
    assert "link lost" in out and "emergency-stop watchdog stops the motors" in out
    assert stopped is not None, sitl_out
    # the watchdog fires 1 s (+ one 25 Hz supervisor period) after the last message
    drop = float(re.search(r"\[t=\s*([\d.]+)\] fault: link dropped", sitl_out).group(1))
    off = float(re.search(r"\[t=\s*([\d.]+)\] motors off \(supervisor", sitl_out).group(1))
    assert 0.9 < off - drop < 1.3, sitl_out
    assert sitl_out.rstrip().splitlines()[-1].count("motors off") == 1


def test_missing_controller_and_silent_link_are_reported(tmp_path):
    with SitlProcess("--stock-firmware") as sitl:
        code, out = run_fly(sitl.uri, tmp_path, *FAST)
    assert code == 2 and "does not carry the hgdo controller" in out and "cfloader" in out
    t0 = time.monotonic()
    code, out = run_fly("udp://127.0.0.1:9", tmp_path, "--connect-timeout", "2", *FAST)
    assert code == 2 and "hgdo-sitl" in out, out           # says what to check
    assert time.monotonic() - t0 < 20


def test_params_commands_list_set_and_store(tmp_path):
    storage = tmp_path / "eeprom.json"
    with SitlProcess("--storage", str(storage)) as sitl:
        base = [sys.executable, "-m", "hgdo.fly", "params"]
        link = ["--uri", sitl.uri, "--cache", ""]

        def params(*args):
            p = subprocess.run(base + list(args) + link, capture_output=True, text=True,
                               timeout=40)
            return p.returncode, p.stdout + p.stderr

        code, out = params("list")
        assert code == 0 and re.search(r"hgdo.eps1\s+float\s+RW\s+yes", out), out
        code, out = params("set", "eps2=0.012", "--store")
        assert code == 0 and "hgdo.eps2 = 0.0120000001" in out and "hgdo.eps2: stored" in out, out
        code, out = params("state", "eps2")
        assert code == 0 and "hgdo.eps2: stored 0.0120000001" in out, out
        code, out = params("get", "eps2")
        assert code == 0 and "hgdo.eps2 = 0.0120000001" in out, out
        code, out = params("set", "mass=-1")
        assert code == 2 and "rejected by the controller" in out, out


# ---- the trajectory hgdo-fly uploads is the lemniscate (no network) ----------------------------

def test_uploaded_pieces_fly_the_lemniscate_on_the_sitl_planner():
    from hgdo.crtp_planner import Piece, Trajectory
    from hgdo.fly import Lemniscate
    lem = Lemniscate(8.0, loops=2)
    pieces, err = lem.pieces()
    assert len(pieces) <= 31 and err < 1e-4
    packed = [Piece.unpack(Piece(c, d).pack()) for c, d in pieces]      # through float32
    traj = Trajectory(packed)
    for t in np.linspace(0.0, lem.duration, 301):
        ev = traj.eval(t)
        np.testing.assert_allclose(ev.pos, lem.position(t), atol=2e-4)
        np.testing.assert_allclose(ev.vel, lem.derivatives(t)[:3, 1], atol=2e-3)
    # starts and ends at rest
    assert np.allclose(traj.eval(0.0).vel, 0.0) and np.allclose(traj.eval(lem.duration).vel, 0)
    assert lem.phase(lem.duration)[0] == pytest.approx(2 * 2 * math.pi)
