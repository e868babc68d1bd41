"""hgdo-sitl: the simulated Crazyflie answers CRTP as the firmware does, and behind it the real
adapter flies the plant.

Every test starts its own ``python -m hgdo.sitl --port 0`` (a fresh vehicle, a free port, its
own GIL) with ``--exit-after`` as a safety net, and every network wait has a timeout; a
faulthandler watchdog ends the test process if a test hangs anyway, so CI fails instead of
stalling. Raw-UDP tests need nothing but the standard library; the cflib tests are skipped
when cflib (pip install '.[fly]') is missing.
"""
from __future__ import annotations

import faulthandler
import queue
import random
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

WATCHDOG_S = 90          # per test: far above any test's run time, far below a CI timeout
START_TIMEOUT_S = 30     # a loaded CI machine imports numpy/cffi slowly


@pytest.fixture(autouse=True)
def watchdog():
    faulthandler.dump_traceback_later(WATCHDOG_S, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


class SitlProcess:
    """``python -m hgdo.sitl --port 0 ...`` in a subprocess; its output lines are collected by
    a reader thread and can be waited for."""

    def __init__(self, *args: str, exit_after_s: float = 80.0):
        cmd = [sys.executable, "-u", "-m", "hgdo.sitl", "--port", "0",
               "--exit-after", str(exit_after_s), *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self.lines: list = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        line = self.wait_for(r"listening on (udp://\S+)", START_TIMEOUT_S)
        if line is None:
            self.stop()
            raise RuntimeError("hgdo-sitl did not start:\n" + self.output())
        self.uri = re.search(r"listening on (udp://\S+)", line).group(1)
        host, port = self.uri[len("udp://"):].rsplit(":", 1)
        self.address = (host, int(port))

    def _read(self):
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, pattern: str, timeout_s: float, start: int = 0):
        """The first output line (from index ``start``) matching ``pattern``, or None."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for line in self.lines[start:]:
                    if rx.search(line):
                        return line
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    return None
                self._cond.wait(min(left, 0.2))

    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def stop(self) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._reader.join(5)
        return self.output()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class RawLink:
    """A bare UDP socket speaking CRTP (header byte + data) to the SITL."""

    def __init__(self, address, timeout_s: float = 2.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(timeout_s)
        self.sock.connect(address)

    def send(self, port: int, channel: int, data: bytes = b"") -> None:
        self.sock.send(bytes([(port << 4) | 0x0C | channel]) + bytes(data))

    def send_raw(self, raw: bytes) -> None:
        self.sock.send(raw)

    def recv(self, port: int, channel: int, prefix: bytes = b"", timeout_s: float = 2.0):
        """The next packet on (port, channel) whose data starts with ``prefix``."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no answer on port {port} channel {channel} {prefix!r}")
            self.sock.settimeout(left)
            try:
                raw = self.sock.recv(2048)
            except socket.timeout:
                continue
            if len(raw) >= 1 and raw[0] >> 4 == port and raw[0] & 3 == channel \
                    and raw[1:].startswith(prefix):
                return raw[1:]

    def ask(self, port: int, channel: int, data: bytes, prefix: bytes = None,
            timeout_s: float = 2.0) -> bytes:
        self.send(port, channel, data)
        return self.recv(port, channel, data[:1] if prefix is None else prefix, timeout_s)

    def close(self):
        self.sock.close()


def toc_items(link: RawLink, port: int) -> dict:
    """{group.name: (id, type byte)} of a TOC v2 (param: port 2, log: port 5)."""
    info = link.ask(port, 0, bytes([3]))
    count = struct.unpack("<H", info[1:3])[0]
    items = {}
    for ident in range(count):
        reply = link.ask(port, 0, bytes([2]) + struct.pack("<H", ident),
                         prefix=bytes([2]) + struct.pack("<H", ident))
        group, name = reply[4:].split(b"\0")[:2]
        items[f"{group.decode()}.{name.decode()}"] = (ident, reply[3])
    return items


# ---- raw CRTP ----------------------------------------------------------------------------------

def test_handshake_versions_and_tocs_answer_as_the_firmware():
    with SitlProcess("--noise", "none") as sitl:
        link = RawLink(sitl.address)
        try:
            # cflib's connection sequence: link source, then the protocol version
            assert link.ask(15, 1, b"\0", prefix=b"")[:18] == b"Bitcraze Crazyflie"
            assert link.ask(13, 1, b"\0") == b"\0" + struct.pack("<i", 12)
            assert link.ask(15, 0, b"ping") == b"ping"               # echo
            link.send_raw(b"\xff")                                   # UDP scan probe
            assert link.sock.recv(16) == b"\xff"
            params = toc_items(link, 2)
            logs = toc_items(link, 5)
            # our real groups with the firmware's types: uint8/float | PARAM_EXTENDED
            # (persistent), logs by their LOG_* codes
            assert params["hgdo.preset"][1] == 0x08 | 0x10
            assert params["hgdo.eps1"][1] == 0x06 | 0x10
            assert params["stabilizer.controller"][1] == 0x08 | 0x20  # core, not extended
            assert logs["hgdo.d1x"][1] == 7 and logs["hgdo.status"][1] == 4
            assert logs["hgdo.flags"][1] == 2 and logs["hgdo.cyc"][1] == 3
            assert {"stateEstimate.z", "ctrltarget.x", "supervisor.info"} <= set(logs)
            # persistent: extended type 1 through MISC_GET_EXTENDED_TYPE_V2
            ident = struct.pack("<H", params["hgdo.eps1"][0])
            assert link.ask(2, 3, bytes([7]) + ident) == bytes([7]) + ident + b"\0\x01"
            # read: [id, status 0, value]; stabilizer.controller is 6 after boot (auto -> OOT)
            ident = struct.pack("<H", params["stabilizer.controller"][0])
            assert link.ask(2, 1, ident, prefix=ident) == ident + b"\0\x06"
            # log TOC info: 16 blocks, 128 variables
            info = link.ask(5, 0, bytes([3]))
            assert info[7:9] == bytes([16, 128])
            # the trajectory memory: one memory, type 0x12, 4096 bytes
            assert link.ask(4, 0, bytes([1])) == bytes([1, 1])
            details = link.ask(4, 0, bytes([2, 0]))
            assert details[2] == 0x12 and struct.unpack("<I", details[3:7])[0] == 4096
        finally:
            link.close()
        out = sitl.stop()
    assert "error handling packet" not in out


def test_log_blocks_follow_the_firmwares_rules():
    with SitlProcess("--noise", "none") as sitl:
        link = RawLink(sitl.address)
        try:
            logs = toc_items(link, 5)
            assert link.ask(5, 1, bytes([5])) == bytes([5, 0, 0])           # reset
            floats = [logs[f"hgdo.d1{a}"][0] for a in "xyz"] + \
                     [logs[f"hgdo.d2{a}"][0] for a in "xyz"]
            settings = b"".join(struct.pack("<BH", 7, i) for i in floats)   # 6 floats: 24 B
            assert link.ask(5, 1, bytes([6, 1]) + settings) == bytes([6, 1, 0])
            assert link.ask(5, 1, bytes([6, 1]) + settings)[2] == 17          # EEXIST
            # a 7th float would make 28 bytes > 26: E2BIG
            assert link.ask(5, 1, bytes([7, 1]) + struct.pack("<BH", 7, floats[0]))[2] == 7
            assert link.ask(5, 1, bytes([6, 2]) + struct.pack("<BH", 7, 0xFFF0))[2] == 2
            assert link.ask(5, 1, bytes([3, 9, 1]))[2] == 2                  # ENOENT
            assert link.ask(5, 1, bytes([3, 1, 1])) == bytes([3, 1, 0])     # start, 10 ms
            stamps = []
            for _ in range(20):
                data = link.recv(5, 2, bytes([1]))
                assert len(data) == 4 + 24
                stamps.append(data[1] | data[2] << 8 | data[3] << 16)
            gaps = {b - a for a, b in zip(stamps, stamps[1:])}
            assert gaps == {10}, gaps
            assert link.ask(5, 1, bytes([4, 1])) == bytes([4, 1, 0])        # stop
            assert link.ask(5, 1, bytes([2, 1])) == bytes([2, 1, 0])        # delete
            assert link.ask(5, 1, bytes([2, 1]))[2] == 2                     # gone
        finally:
            link.close()


def test_malformed_packets_are_dropped_or_answered_never_fatal():
    with SitlProcess("--noise", "none") as sitl:
        link = RawLink(sitl.address)
        try:
            link.send_raw(b"")                         # empty datagram
            link.send_raw(bytes(40))                   # longer than a CRTP packet
            link.send(2, 1, b"\x01")                   # param read without its id
            link.send(2, 2, b"\x00\x00")               # param write without a value
            link.send(2, 3, b"\x00group-without-nul")  # set by name, no strings
            link.send(5, 1, b"")                       # log control, empty
            assert link.ask(5, 1, bytes([6, 3]) + b"\x09")[2] == 0  # 1 byte: no variable
            assert link.ask(4, 1, bytes([0]) + struct.pack("<I", 4090) + bytes([20]))[5] == 5
            assert link.ask(4, 2, bytes([7]) + struct.pack("<I", 0) + b"x")[5] == 5   # EIO
            assert link.ask(8, 0, bytes([99, 0, 0]))[3] == 8        # HL: ENOEXEC
            link.send(7, 0, bytes([8, 1, 2]))         # velocity setpoint of the wrong size
            link.send(3, 0, b"\x00" * 5)              # RPYT of the wrong size
            rng = random.Random(6)
            for _ in range(3000):                     # and random junk on every port
                link.send_raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 32))))
            time.sleep(0.3)
            # still answering
            assert link.ask(15, 1, b"\0", prefix=b"")[:18] == b"Bitcraze Crazyflie"
        finally:
            link.close()
        assert sitl.proc.poll() is None
        out = sitl.stop()
    assert "error handling packet" not in out
    assert re.search(r"dropped [1-9]\d*", out)


# ---- through unmodified cflib --------------------------------------------------------------

def _link(sitl):
    pytest.importorskip("cflib", reason="cflib 0.1.34 not installed (pip install '.[fly]')")
    from hgdo.crazyflie.link import CrazyflieLink, quiet_cflib_logging
    quiet_cflib_logging()
    link = CrazyflieLink(sitl.uri, cache_dir=None)
    link.connect(timeout_s=15.0)
    return link


def _collect(link, names, period_ms=10):
    """Start one block; returns a queue of (timestamp, values)."""
    q: "queue.Queue" = queue.Queue()
    link.start_logging([("test", names)], period_ms, lambda i, ts, d: q.put((ts, d)))
    return q


def _drain(q, seconds):
    end = time.monotonic() + seconds
    got = []
    while time.monotonic() < end:
        try:
            got.append(q.get(timeout=max(0.01, end - time.monotonic())))
        except queue.Empty:
            pass
    return got


def _until_vehicle_ms(q, until_ms, timeout_s=30.0):
    """Log rows from ``q`` until one is stamped at or after ``until_ms`` on the vehicle's
    clock: the phases of a test flight follow simulated time, so a loaded machine that makes
    the SITL lag (or slip) cannot shift them."""
    rows = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            ts, data = q.get(timeout=0.5)
        except queue.Empty:
            continue
        rows.append((ts, data))
        if ts >= until_ms:
            return rows
    raise TimeoutError(f"vehicle clock did not reach {until_ms} ms in {timeout_s} s")


def test_parameters_written_over_crtp_change_the_simulated_controller():
    # A constant push along x: with HGDO the vehicle holds its setpoint, with the observer
    # switched off (hgdo.observer = 0, written in flight) it drifts downwind towards the SMC
    # offset x - x_d = d / (lambda L') (86 mm with the crazyflie preset in hgdo.sim; about
    # 70 mm 4 s after the switch). Every phase is timed on the vehicle's clock (log stamps).
    with SitlProcess("--force", "0.01,0,0") as sitl:
        link = _link(sitl)
        try:
            from hgdo.crazyflie.link import float32
            assert float(link.read_param("hgdo.eps1")) > 0          # the preset's value
            q = _collect(link, ["stateEstimate.x", "ctrltarget.x", "hgdo.d1x",
                                "hgdo.nRejPar"])
            assert link.write_param("hgdo.eps1", 0.05) == str(float32(0.05))
            now = _until_vehicle_ms(q, 0)[-1][0]
            _until_vehicle_ms(q, now + 20)     # a controller step applies it
            assert float(link.read_param("hgdo.eps1")) == float32(0.05)
            link.write_param("hgdo.eps1", -1.0)           # invalid: the adapter rejects it
            now = _until_vehicle_ms(q, 0)[-1][0]
            assert _until_vehicle_ms(q, now + 50)[-1][1]["hgdo.nRejPar"] == 1
            assert float(link.read_param("hgdo.eps1")) == float32(0.05)
            link.arm(True)
            # the supervisor becomes "Ready to fly" on its next 25 Hz tick and unblocks the
            # high-level commander on the tick after (a take-off before that is answered
            # EBUSY, as on the firmware): wait for the state, then 100 ms of vehicle time
            assert sitl.wait_for(r"-> Ready to fly", 5.0, start=0) is not None, sitl.output()
            now = _until_vehicle_ms(q, 0)[-1][0]
            _until_vehicle_ms(q, now + 100)
            link.takeoff(0.5, 1.5)
            t0 = _until_vehicle_ms(q, 0)[-1][0]
            hgdo = [r for r in _until_vehicle_ms(q, t0 + 5000) if r[0] >= t0 + 4500]
            link.write_param("hgdo.observer", 0)
            t1 = _until_vehicle_ms(q, 0)[-1][0]
            smc = [r for r in _until_vehicle_ms(q, t1 + 4500) if r[0] >= t1 + 4000]
            link.land(0.0, 1.5)
            _until_vehicle_ms(q, t1 + 4500 + 1800)
            link.hl_stop()
        finally:
            link.close()
        assert sitl.wait_for(r"motors off", 5.0, start=0) is not None
        out = sitl.stop()

    def mean(rows, key):
        return sum(d[key] for _, d in rows) / len(rows)

    assert len(hgdo) >= 45 and len(smc) >= 45             # 0.5 s windows at 100 Hz
    err_hgdo = mean(hgdo, "stateEstimate.x") - mean(hgdo, "ctrltarget.x")
    err_smc = mean(smc, "stateEstimate.x") - mean(smc, "ctrltarget.x")
    assert abs(err_hgdo) < 0.015, out
    assert 0.04 < err_smc < 0.12, out
    assert abs(mean(hgdo, "hgdo.d1x") - 0.01 / 0.029) < 0.08       # F/m, logged


def test_logs_arrive_at_the_requested_rate():
    # rates on the vehicle's clock (the log stamps), not the wall clock: a loaded machine
    # that makes the SITL lag stretches both blocks alike
    with SitlProcess("--noise", "none") as sitl:
        link = _link(sitl)
        try:
            fast = _collect(link, ["hgdo.cyc", "hgdo.cycMax", "hgdo.cycMean",
                                   "stateEstimate.z"], period_ms=10)
            slow = _collect(link, ["supervisor.info"], period_ms=100)
            start = _until_vehicle_ms(fast, 0)[-1][0]
            got_fast = _until_vehicle_ms(fast, start + 2000)
            got_slow = _until_vehicle_ms(slow, start + 2000)
        finally:
            link.close()
    stamps = [ts for ts, _ in got_fast]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    # every 10 ms exactly (a packet lost on the way would show as 20)
    assert sum(g == 10 for g in gaps) >= 0.95 * len(gaps), gaps
    slow_stamps = [ts for ts, _ in got_slow]
    slow_gaps = [b - a for a, b in zip(slow_stamps, slow_stamps[1:])]
    assert len(slow_gaps) >= 15 and sum(g == 100 for g in slow_gaps) >= 0.95 * len(slow_gaps)
    # over the same stretch of vehicle time, ten fast packets per slow one (5 %: packets
    # lost on the way)
    a, b = max(slow_stamps[0], stamps[0]), min(slow_stamps[-1], stamps[-1])
    in_span = sum(a <= ts <= b for ts in stamps)
    assert abs(in_span - ((b - a) // 10 + 1)) <= 0.05 * in_span, (in_span, a, b)
    assert all(d["hgdo.cyc"] > 0 for _, d in got_fast)   # the cycle counter runs on the host


def test_persistent_parameters_survive_a_restart(tmp_path):
    storage = tmp_path / "eeprom.json"
    with SitlProcess("--storage", str(storage)) as sitl:
        link = _link(sitl)
        try:
            link.write_param("hgdo.eps2", 0.02)
            assert link.persistent_store("hgdo.eps2")
            stored, default, value = link.persistent_state("hgdo.eps2")
            assert stored and value == pytest.approx(0.02)
        finally:
            link.close()
    with SitlProcess("--storage", str(storage)) as sitl:      # a reboot
        link = _link(sitl)
        try:
            from hgdo.crazyflie.link import float32
            assert float(link.read_param("hgdo.eps2")) == float32(0.02)
            assert link.persistent_clear("hgdo.eps2")
            assert link.persistent_state("hgdo.eps2")[0] is False
        finally:
            link.close()


def test_the_sitl_also_runs_in_a_thread_of_the_test_process():
    # the adapter's statics are per process: the thread must be stopped before other tests
    # drive hgdo.firmware again, which the context manager does
    from hgdo.crazyflie.sitl import Sitl
    lines = []
    with Sitl("127.0.0.1", 0, emit=lines.append, noise=None) as sitl:
        link = RawLink((sitl.host, sitl.port))
        try:
            assert link.ask(15, 1, b"\0", prefix=b"")[:18] == b"Bitcraze Crazyflie"
            assert link.ask(13, 1, b"\0") == b"\0" + struct.pack("<i", 12)
        finally:
            link.close()
    assert not sitl.thread.is_alive()
    assert any("listening on" in line for line in lines)
    assert any(line.startswith("[t=") and "stopped:" in line for line in lines)


# ---- in the test process: decoding, argument checks, handler errors, overruns ----------

def _compress_quaternion(q):
    """The full-state packet's 32-bit quaternion, written from its description (largest
    component's index in the top two bits, the others as sign + 9-bit magnitude of
    |q|/sqrt(2), signs folded so that the largest is positive)."""
    largest = max(range(4), key=lambda i: abs(q[i]))
    negate = q[largest] < 0
    packed = largest
    for i in range(4):
        if i != largest:
            sign = (q[i] < 0) ^ negate
            magnitude = int(511 * abs(q[i]) / 0.7071067811865476 + 0.5)
            packed = (packed << 10) | (sign << 9) | magnitude
    return packed


def test_full_state_setpoints_decode_as_the_firmware():
    import math
    from hgdo.crazyflie.sitl import Sitl
    sitl = Sitl("127.0.0.1", 0, emit=lambda line: None, noise=None)
    try:
        v, lib = sitl.vehicle, sitl.vehicle.lib
        yaw = math.radians(30.0)
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        body = struct.pack("<9hI3h", 120, -340, 500, 250, -125, 10, 1500, -2000, 30,
                           _compress_quaternion(q), 100, -200, 300)
        sitl._port_generic(0, bytes([6]) + body)
        sp = v.commander_sp
        # millimetres (per second, per second squared) to SI, in float32
        assert (sp.position.x, sp.position.y, sp.position.z) == pytest.approx(
            (0.12, -0.34, 0.5), abs=1e-7)
        assert (sp.velocity.x, sp.velocity.y, sp.velocity.z) == pytest.approx(
            (0.25, -0.125, 0.01), abs=1e-7)
        assert (sp.acceleration.x, sp.acceleration.y, sp.acceleration.z) == pytest.approx(
            (1.5, -2.0, 0.03), abs=1e-7)
        # milliradians/s to deg/s
        assert sp.attitudeRate.roll == pytest.approx(math.degrees(0.1), rel=1e-6)
        assert sp.attitudeRate.yaw == pytest.approx(math.degrees(0.3), rel=1e-6)
        # 9-bit components: each within 0.71/511
        got = (sp.attitudeQuaternion.x, sp.attitudeQuaternion.y, sp.attitudeQuaternion.z,
               sp.attitudeQuaternion.w)
        assert got == pytest.approx(q, abs=0.0015)
        m = sp.mode
        assert (m.x, m.y, m.z, m.quat) == (lib.modeAbs,) * 4
        assert (m.roll, m.pitch, m.yaw) == (lib.modeDisable,) * 3
        # a wrong size is dropped (the firmware asserts), not taken as a stop
        before = sitl.stats["dropped"]
        sitl._port_generic(0, bytes([6]) + body[:-1])
        assert sitl.stats["dropped"] == before + 1
        assert v.commander_sp.position.z == pytest.approx(0.5)
    finally:
        sitl.sock.close()


@pytest.mark.parametrize("command, args, what", [
    (9, struct.pack("<Bf?f?f", 0, 0.5, False, 0.0, False, 1.4e-45), "velocity denormal"),
    (7, struct.pack("<Bff?f", 0, 0.5, float("-inf"), False, 2.0), "yaw -Inf"),
    (8, struct.pack("<Bff?f", 0, 0.0, float("nan"), False, 2.0), "land, yaw NaN"),
    (1, struct.pack("<Bff", 0, 0.5, float("inf")), "duration Inf"),
    (4, struct.pack("<BBfffff", 0, 0, 1e-40, 0.0, 0.5, 0.0, 2.0), "go_to x denormal"),
    (10, struct.pack("<Bf?f?f", 0, 0.0, False, 0.0, False, 1e-30), "plan of 1e29 s"),
])
def test_high_level_commands_with_unusable_arguments_answer_einval(command, args, what):
    import errno
    from hgdo.crazyflie.crtp_planner import HighLevelCommander
    hl = HighLevelCommander()
    reply = hl.handle(bytes([command]) + args, 1.0)
    assert reply[0] == command and reply[3] == errno.EINVAL, what
    assert hl.planner.is_disabled() or hl.planner.is_stopped()    # nothing planned
    ok = hl.handle(bytes([1]) + struct.pack("<Bff", 0, 0.5, 2.0), 1.0)   # a usable one plans
    assert ok[3] == 0 and not hl.planner.is_stopped()


def test_a_handler_exception_answers_the_client():
    import errno
    from hgdo.crazyflie.sitl import PORT_SETPOINT_HL, Sitl
    lines = []
    sitl = Sitl("127.0.0.1", 0, emit=lines.append, noise=None)
    sent = []
    try:
        sitl.send = lambda port, channel, data=b"": sent.append((port, channel, bytes(data)))

        def broken(data, t):
            raise OverflowError("a bug")

        sitl.vehicle.hl.handle = broken
        sitl._port_hl(0, bytes([1, 0, 0, 0]))
    finally:
        sitl.sock.close()
    assert sent == [(PORT_SETPOINT_HL, 0, bytes([1, 0, 0, errno.EIO]))]
    assert sitl.stats["errors"] == 1
    assert any("error handling high-level command" in line and "OverflowError" in line
               for line in lines)


def test_loop_overruns_are_reported_as_they_happen():
    from hgdo.crazyflie.sitl import Sitl
    lines = []
    sitl = Sitl("127.0.0.1", 0, emit=lines.append, noise=None)
    tick = sitl._tick
    count = [0]

    def slow_tick():
        count[0] += 1
        if count[0] == 200:
            time.sleep(0.06)          # one 60 ms stall: the loop is 60 ms behind
        tick()

    sitl._tick = slow_tick
    with sitl:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not any("overrun" in x for x in lines):
            time.sleep(0.05)
        seen_while_running = any("overrun" in x for x in lines)
    assert seen_while_running, lines
    line = next(x for x in lines if "overrun" in x)
    assert re.search(r"overrun: the 1 kHz loop is \d+ ms behind real time", line), line
