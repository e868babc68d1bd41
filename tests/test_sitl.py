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
    from hgdo.crazyflie_link import CrazyflieLink, quiet_cflib_logging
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


def test_parameters_written_over_crtp_change_the_simulated_controller():
    # A constant push along x: with HGDO the vehicle holds its setpoint, with the observer
    # switched off (hgdo.observer = 0, written in flight) it drifts downwind towards the SMC
    # offset x - x_d = d / (lambda L') (86 mm with the crazyflie preset in hgdo.sim; about
    # 70 mm 4 s after the switch).
    with SitlProcess("--force", "0.01,0,0") as sitl:
        link = _link(sitl)
        try:
            from hgdo.crazyflie_link import float32
            assert float(link.read_param("hgdo.eps1")) > 0          # the preset's value
            assert link.write_param("hgdo.eps1", 0.05) == str(float32(0.05))
            time.sleep(0.01)          # one controller step applies it (else the next write
            #                           and this one are judged together, as on the vehicle)
            assert float(link.read_param("hgdo.eps1")) == float32(0.05)
            link.write_param("hgdo.eps1", -1.0)           # invalid: the adapter rejects it
            time.sleep(0.05)
            assert float(link.read_param("hgdo.eps1")) == float32(0.05)
            q = _collect(link, ["stateEstimate.x", "ctrltarget.x", "hgdo.d1x",
                                "hgdo.nRejPar"])
            assert _drain(q, 0.2)[-1][1]["hgdo.nRejPar"] == 1
            link.arm(True)
            link.takeoff(0.5, 1.5)
            time.sleep(4.5)
            hgdo = _drain(q, 0.5)
            link.write_param("hgdo.observer", 0)
            time.sleep(4.0)
            smc = _drain(q, 0.5)
            link.land(0.0, 1.5)
            time.sleep(1.8)
            link.hl_stop()
        finally:
            link.close()
        assert sitl.wait_for(r"motors off", 5.0, start=0) is not None
        out = sitl.stop()

    def mean(rows, key):
        return sum(d[key] for _, d in rows) / len(rows)

    err_hgdo = mean(hgdo, "stateEstimate.x") - mean(hgdo, "ctrltarget.x")
    err_smc = mean(smc, "stateEstimate.x") - mean(smc, "ctrltarget.x")
    assert abs(err_hgdo) < 0.015, out
    assert 0.04 < err_smc < 0.12, out
    assert abs(mean(hgdo, "hgdo.d1x") - 0.01 / 0.029) < 0.08       # F/m, logged


def test_logs_arrive_at_the_requested_rate():
    with SitlProcess("--noise", "none") as sitl:
        link = _link(sitl)
        try:
            fast = _collect(link, ["hgdo.cyc", "hgdo.cycMax", "hgdo.cycMean",
                                   "stateEstimate.z"], period_ms=10)
            slow = _collect(link, ["supervisor.info"], period_ms=100)
            t0 = time.monotonic()
            got_fast, got_slow = _drain(fast, 2.0), []
            while True:
                try:
                    got_slow.append(slow.get_nowait())
                except queue.Empty:
                    break
            wall = time.monotonic() - t0
        finally:
            link.close()
    stamps = [ts for ts, _ in got_fast]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    # the vehicle's clock says every 10 ms exactly (a packet lost on the way shows as 20)
    assert sum(g == 10 for g in gaps) >= 0.95 * len(gaps)
    # and they arrive in real time (a loaded CI machine may lag by a few percent)
    assert len(got_fast) >= 0.8 * wall * 100
    assert 0.8 * wall * 10 <= len(got_slow) <= 1.2 * wall * 10 + 1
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
            from hgdo.crazyflie_link import float32
            assert float(link.read_param("hgdo.eps2")) == float32(0.02)
            assert link.persistent_clear("hgdo.eps2")
            assert link.persistent_state("hgdo.eps2")[0] is False
        finally:
            link.close()


def test_the_sitl_also_runs_in_a_thread_of_the_test_process():
    # the adapter's statics are per process: the thread must be stopped before other tests
    # drive hgdo.firmware again, which the context manager does
    from hgdo.sitl import Sitl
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
