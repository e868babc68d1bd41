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

from hgdo import Params

from test_sitl import SitlProcess, watchdog  # noqa: F401  (the autouse watchdog fixture)

pytest.importorskip("cflib", reason="cflib 0.1.34 not installed (pip install '.[fly]')")

FAST = ["--settle", "0.5", "--no-plot"]
ONBOARD = ["--commander", "onboard"]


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


def motors_off_z(sitl_output):
    """Height at which the SITL saw the motors stop, each time."""
    return [float(z) for z in re.findall(r"motors off \([^\n]*\); z = (-?[\d.]+) m",
                                         sitl_output)]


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
                            "--preset", "crazyflie", *ONBOARD, *FAST[:-1], timeout_s=70)
        sitl_out = sitl.stop()
    assert code == 0, out + "\n--- sitl ---\n" + sitl_out
    # values as a person reads them: enumerations by name, float32 at its shortest, units
    assert "hgdo.preset = crazyflie (1)" in out and "hgdo.eps1 = 0.06 s" in out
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
    # found by the host's run of the adapter's parameter check, before anything is written
    assert "hgdo.eps1: -1.0 would be rejected by the controller's parameter check" in out
    assert "not flying" in out
    assert code2 == 2 and "not in the Crazyflie's parameter table" in out2
    assert "hgdo: parameter write rejected" not in sitl_out
    assert "arming request" not in sitl_out and "motors on" not in sitl_out


def test_ctrl_c_in_flight_lands_and_stops_the_motors(tmp_path):
    with SitlProcess() as sitl:
        fly = FlyProcess(fly_cmd(sitl.uri, tmp_path, "--period", "8", *ONBOARD, *FAST))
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
        code, out = run_fly(sitl.uri, tmp_path, "--period", "8", *ONBOARD, *FAST)
        stopped = sitl.wait_for(r"motors off \(supervisor: Exception, free fall\)", 5.0)
        sitl_out = sitl.stop()
    assert code == 3, out
    assert "link lost" in out and "emergency-stop watchdog stopped the motors" in out
    assert stopped is not None, sitl_out
    # the watchdog fires 1 s (+ one 25 Hz supervisor period) after the last message it
    # counted, which came up to one client send interval before the drop: 0.1 s nominally,
    # measured 0.101 s on a loaded 2-core machine, so 0.75 s leaves room for a slower client
    drop = float(re.search(r"\[t=\s*([\d.]+)\] fault: link dropped", sitl_out).group(1))
    off = float(re.search(r"\[t=\s*([\d.]+)\] motors off \(supervisor", sitl_out).group(1))
    assert 0.75 < off - drop < 1.3, sitl_out
    assert sitl_out.rstrip().splitlines()[-1].count("motors off") == 1


@pytest.mark.parametrize("commander", ["stream", "onboard"])
def test_an_abort_lands_before_the_motors_stop(tmp_path, commander):
    # issue 10, item 1: a push of 0.12 N (4 m/s^2 on 29 g) with the observer off leaves SMC
    # about 0.8 m downwind, beyond --max-error 0.5 m: the abort must land, not cut (it cut at
    # 0.34 m: the abort's reason, never cleared, failed the landing's own wait)
    with SitlProcess("--force", "0.12,0,0") as sitl:
        code, out = run_fly(sitl.uri, tmp_path, "--scenario", "hover", "--duration", "5",
                            "--set", "observer=off", "--commander", commander, *FAST)
        again = None
        if commander == "onboard":
            # the emergency-stop watchdog fed in that flight locks the vehicle after it (the
            # firmware never disarms it); the next flight is refused and leaves no folder
            assert sitl.wait_for(r"-> Locked", 10.0), sitl.output()
            again = subprocess.run(fly_cmd(sitl.uri, tmp_path, *FAST, "--out",
                                           str(tmp_path / "again")),
                                   capture_output=True, text=True, timeout=60)
        sitl_out = sitl.stop()
    if again is not None:
        assert again.returncode == 2 and "the Crazyflie is locked" in again.stdout, \
            again.stdout
        assert not (tmp_path / "again").exists()
    assert code == 1, out
    assert re.search(r"aborted: tracking error 0\.\d+ m > --max-error 0.5 m; landing", out), out
    assert "landed, motors off" in out and "landing failed" not in out, out
    # the motors stopped once, on the ground (5 cm: the landing criterion), by our stop
    # setpoint, not by the supervisor
    assert motors_off_z(sitl_out) and motors_off_z(sitl_out)[0] < 0.05, sitl_out
    assert "motors off (controller output zero" in sitl_out, sitl_out
    landing = sitl_out.split("motors off")[0]
    assert "free fall" not in landing and "Locked" not in landing, sitl_out


def test_two_flights_in_a_row_without_restarting_the_vehicle(tmp_path):
    # issue 10, item 4: no emergency-stop watchdog on streamed flights, so a normal landing
    # leaves the vehicle ready (the firmware's watchdog, once fed, locks it when it expires)
    with SitlProcess() as sitl:
        code1, out1 = run_fly(sitl.uri, tmp_path, "--scenario", "hover", "--duration", "3",
                              *FAST, timeout_s=70)
        code2, out2 = run_fly(sitl.uri, tmp_path, "--scenario", "hover", "--duration", "2",
                              *FAST, timeout_s=70)
        sitl_out = sitl.stop()
    assert code1 == 0, out1 + "\n--- sitl ---\n" + sitl_out
    # item 6: the Kalman filter reset, then the variance test (the SITL's variances decay
    # as exp(-t / 0.1 s): ten samples 0.1 s apart within 0.001 take at least 0.9 s)
    settled = re.search(r"position estimate settled in ([\d.]+) s", out1)
    assert settled and float(settled.group(1)) >= 0.9, out1
    assert "kalman: estimator reset" in sitl_out
    assert code2 == 0, out2 + "\n--- sitl ---\n" + sitl_out
    assert "Locked" not in sitl_out and "free fall" not in sitl_out, sitl_out
    assert "emergency-stop watchdog" not in sitl_out
    assert sitl_out.count("motors on") == 2 and len(motors_off_z(sitl_out)) == 2, sitl_out
    assert max(motors_off_z(sitl_out)) < 0.05, sitl_out
    with open(tmp_path / "out" / "flight.csv") as f:      # the second flight's log
        rows = list(csv.DictReader(f))
    held = [r for r in rows if r["phase"] == "hold"]
    # it hovered at 0.5 m (the take-off's end still settling: the median, 2 cm)
    assert len(held) > 150
    assert abs(np.median([float(r["stateEstimate.z"]) for r in held]) - 0.5) < 0.02


def test_a_link_lost_in_a_streamed_flight_still_stops_the_vehicle(tmp_path):
    # both ways lost: nothing hgdo-fly sends arrives; the commander watchdog levels the
    # vehicle after 0.5 s and stops it 2 s after the last setpoint
    with SitlProcess("--fault-link-drop-after", "3") as sitl:
        code, out = run_fly(sitl.uri, tmp_path, "--scenario", "hover", "--duration", "8",
                            *FAST)
        stopped = sitl.wait_for(r"motors off \(supervisor: Exception, free fall\)", 5.0)
        sitl_out = sitl.stop()
    assert code == 3 and "link lost" in out, out
    assert stopped is not None, sitl_out
    drop = float(re.search(r"\[t=\s*([\d.]+)\] fault: link dropped", sitl_out).group(1))
    off = float(re.search(r"\[t=\s*([\d.]+)\] motors off \(supervisor", sitl_out).group(1))
    # 2 s of setpoint age + one 25 Hz supervisor period (+ a few ms of a loaded machine)
    assert 1.95 < off - drop < 2.3, sitl_out
    assert "Warning, level out" in sitl_out


@pytest.mark.parametrize("commander", ["stream", "onboard"])
def test_link_loss_lands(tmp_path, commander):
    # issue 10, item 3: only the way back is lost (hgdo-fly hears nothing, the vehicle still
    # hears it): hgdo-fly lands blind and then stops streaming without a stop setpoint or
    # cflib's zero RPYT, so the motors stop on the ground, not in the air
    with SitlProcess("--fault-downlink-drop-after", "2.5") as sitl:
        code, out = run_fly(sitl.uri, tmp_path, "--scenario", "hover", "--duration", "8",
                            "--commander", commander, *FAST)
        sitl.wait_for(r"motors off", 5.0)
        sitl_out = sitl.stop()
    assert code == 3, out
    assert "link lost" in out and "landing blind" in out and "landing sent" in out, out
    heights = motors_off_z(sitl_out)
    assert heights and heights[0] < 0.05, sitl_out       # the first stop is on the ground
    landing = sitl_out.split("fault: downlink dropped")[1]
    if commander == "onboard":
        assert re.search(r"hl: land to 0.00 m", landing), sitl_out


def test_a_bad_parameter_file_writes_nothing(tmp_path):
    # issue 10, item 5: the whole file is checked (names against the TOC, types, the core's
    # parameter check on the host) before the first write
    typo = tmp_path / "typo.yaml"
    typo.write_text("preset: crazyflie\neps1: 5e-2\nobserver: eso\nepss2: 0.01\n")
    invalid = tmp_path / "invalid.json"
    invalid.write_text('{"preset": "crazyflie", "eps1": 0.05, "mass": -1}')
    good = tmp_path / "good.yaml"
    good.write_text("hgdo:\n  eps1: 5e-2\n  observer: eso\n")
    with SitlProcess("--verbose") as sitl:
        code1, out1 = run_fly(sitl.uri, tmp_path, "--params", str(typo), *FAST)
        code2, out2 = run_fly(sitl.uri, tmp_path, "--params", str(invalid), *FAST)
        before_good = len(sitl.output().splitlines())
        listing = subprocess.run([sys.executable, "-m", "hgdo.fly", "params", "set", "--file",
                                  str(good), "--uri", sitl.uri, "--cache", ""],
                                 capture_output=True, text=True, timeout=40)
        sitl_out = sitl.stop()
    assert code1 == 2 and "hgdo.epss2: not in the Crazyflie's parameter table" in out1, out1
    assert code2 == 2 and "hgdo.mass: -1" in out2 and "checked on the host" in out2, out2
    writes_before = [line for line in sitl_out.splitlines()[:before_good]
                     if "param hgdo." in line]
    assert writes_before == [], sitl_out          # nothing written by either bad file
    assert "arming request" not in sitl_out and not (tmp_path / "out").exists()
    # the good file: 5e-2 is a number, observer by name
    assert listing.returncode == 0, listing.stdout + listing.stderr
    assert "hgdo.eps1 = 0.05 s" in listing.stdout and "hgdo.observer = eso (4)" in \
        listing.stdout, listing.stdout


def test_refused_flights_fly_nothing_and_leave_no_results(tmp_path):
    with SitlProcess("--verbose") as sitl:
        code1, out1 = run_fly(sitl.uri, tmp_path, "--min-vbat", "4.2", *FAST)
        code2, out2 = run_fly(sitl.uri, tmp_path, "--preset", "paper", *FAST)
        sitl_out = sitl.stop()
    assert code1 == 2 and "battery at 4.00 V, below --min-vbat 4.2 V" in out1, out1
    assert code2 == 2 and "refusing to fly the paper preset" in out2, out2
    assert "param hgdo.preset" not in sitl_out            # refused before writing it
    assert "arming request" not in sitl_out and "motors on" not in sitl_out
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, message", [
    (["--height", "5"], "--height 5 m is above the room limit --max-height 1.5 m"),
    (["--size", "2"], "--size 2 m is above the room limit --max-size 1 m"),
    (["--period", "3"], "the lemniscate reaches 2.34 m/s, above the room limit --max-speed"),
    (["--height", "1.2", "--takeoff-time", "1"], "the take-off reaches 2.25 m/s"),
    (["--height", "nan"], "--height must be a positive number"),
    (["--out", "/proc/version/x"], "--out /proc/version/x: /proc/version is a file"),
    (["--out", "/proc/hgdo"], "--out /proc/hgdo: cannot write in /proc"),
])
def test_flight_requests_beyond_the_room_or_unwritable_out_are_refused(capsys, argv, message):
    # checked before anything connects (the URI is a dead port)
    from hgdo.crazyflie import fly
    with pytest.raises(SystemExit) as exc:
        fly.fly_main(["--uri", "udp://127.0.0.1:9", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    # and the limits can be raised explicitly
    if argv[0] == "--height" and argv[1] == "5":
        with pytest.raises(SystemExit) as exc:
            fly.fly_main(["--uri", "udp://127.0.0.1:9", "--height", "5", "--max-height", "6",
                          "--takeoff-time", "8", "--land-time", "8", "--no-plot",
                          "--out", "/proc/hgdo"])
        assert "room limit" not in capsys.readouterr().err


def test_parameter_files_parse_numbers_enums_and_report_the_line(tmp_path, capsys):
    from hgdo.crazyflie.fly import load_param_file
    f = tmp_path / "p.yaml"
    f.write_text("eps1: 5e-2\ndhat1Max: 1e30\nobserver: eso\npreset: crazyflie\n"
                 "stabilizer:\n  controller: 6\n")
    assert load_param_file(f) == [("hgdo.preset", 1), ("hgdo.eps1", 0.05),
                                  ("hgdo.dhat1Max", 1e30), ("hgdo.observer", 4),
                                  ("stabilizer.controller", 6)]
    bad = tmp_path / "bad.yaml"
    bad.write_text("eps1: 0.05\neps2: [0.01\n")
    with pytest.raises(ValueError, match=r"bad.yaml:\d+: not valid YAML"):
        load_param_file(bad)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"eps1": 0.05,}')
    with pytest.raises(ValueError, match=r"bad.json: not valid JSON"):
        load_param_file(bad_json)
    # on the command line: one line naming the file and the line, nothing connects
    from hgdo.crazyflie import fly
    assert fly.fly_main(["--uri", "udp://127.0.0.1:9", "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "bad.yaml:2: not valid YAML" in err, err
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("observer: kalman\n")
    with pytest.raises(ValueError, match=r"hgdo.observer: one of \['eso', 'hgdo'"):
        load_param_file(unknown)


def test_no_crazyradio_is_one_line(tmp_path):
    code, out = run_fly("radio://0/80/2M/E7E7E7E7E7", tmp_path, "--connect-timeout", "3",
                        *FAST)
    assert code == 2 and "Traceback" not in out, out
    assert "cannot connect to radio://0/80/2M/E7E7E7E7E7" in out or "no answer" in out, out
    assert not (tmp_path / "out").exists()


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
        eps1 = np.float32(Params.preset("crazyflie").eps1)     # the default, as a person reads it
        assert code == 0 and re.search(rf"hgdo.eps1\s+{eps1!s} s\s+float\s+RW\s+yes", out), out
        assert re.search(r"hgdo.observer\s+hgdo \(1\)\s+uint8_t", out), out
        # no raw float32-as-double reprs (0.05999999865889549); the shortest float32 repr
        # has at most 9 significant digits (THRUST2TORQUE prints as 0.0069928947)
        assert not re.search(r"\.\d{12,}", out), out
        assert re.search(r"hgdo.thrustMin\s+0.012817578 N\s+float\s+RO\s+no", out), out
        code, out = params("set", "eps2=0.012", "--store")
        assert code == 0 and "hgdo.eps2 = 0.012 s" in out and "hgdo.eps2: stored" in out, out
        code, out = params("state", "eps2")
        assert code == 0 and "hgdo.eps2: stored 0.012 s" in out, out
        code, out = params("get", "eps2")
        assert code == 0 and "hgdo.eps2 = 0.012 s" in out, out
        code, out = params("set", "mass=-1")
        assert code == 2 and "rejected by the controller" in out, out
        assert "Traceback" not in out


# ---- the trajectory hgdo-fly uploads is the lemniscate (no network) ----------------------------

def test_uploaded_pieces_fly_the_lemniscate_on_the_sitl_planner():
    from hgdo.crazyflie.crtp_planner import Piece, Trajectory
    from hgdo.crazyflie.fly import Lemniscate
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
