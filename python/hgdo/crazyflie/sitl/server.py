"""The UDP server of the simulated Crazyflie (``Sitl``): the socket, the link (port 15) and
platform (port 13) services, the 1 kHz real-time loop; the other services are its mixins."""
from __future__ import annotations

import select
import socket
import struct
import threading
import time
from typing import Callable, Dict, Optional, Tuple

from .constants import (CRTP_MAX_DATA, CRTP_PROTOCOL_VERSION, DEVICE_TYPE_NAME, FIRMWARE_VERSION,
                        OVERRUN_REPORT_MS, PORT_LINK, PORT_LOG, PORT_MEM, PORT_PARAM, PORT_PLATFORM,
                        PORT_SETPOINT, PORT_SETPOINT_GENERIC, PORT_SETPOINT_HL, PORT_SUPERVISOR,
                        STATE_NAMES, S_FLYING, S_WARNING_LEVEL_OUT, crtp_header)
from .commander import CommanderService
from .param_log import LogBlock, ParamLogService
from .vehicle import Vehicle


class Sitl(ParamLogService, CommanderService):
    """The UDP server and the real-time loop around a :class:`Vehicle`."""
    def __init__(self, host: str = "127.0.0.1", port: int = 19850,
                 vehicle: Optional[Vehicle] = None, emit: Callable[[str], None] = None,
                 link_drop_after_s: Optional[float] = None,
                 downlink_drop_after_s: Optional[float] = None,
                 exit_after_s: Optional[float] = None, **vehicle_kwargs):
        self._print = emit or (lambda msg: print(msg, flush=True))
        self.vehicle = vehicle or Vehicle(emit=self._print, **vehicle_kwargs)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.host, self.port = self.sock.getsockname()
        self.client: Optional[Tuple[str, int]] = None
        self.link_drop_after_s = link_drop_after_s
        self.exit_after_s = exit_after_s
        self.link_dead = False
        self.downlink_drop_after_s = downlink_drop_after_s
        self.downlink_dead = False          # the vehicle hears the client but cannot answer
        self._overrun_reported = 0.0
        self.flying_since: Optional[int] = None
        self.stop_event = threading.Event()
        self.thread: Optional[threading.Thread] = None
        self.stats = {"rx": 0, "tx": 0, "dropped": 0, "errors": 0, "late_ticks": 0,
                      "slips": 0, "max_lag_ms": 0.0}
        self.log_blocks: Dict[int, LogBlock] = {}
        self.ports = {
            PORT_LINK: self._port_link, PORT_PLATFORM: self._port_platform,
            PORT_PARAM: self._port_param, PORT_LOG: self._port_log, PORT_MEM: self._port_mem,
            PORT_SETPOINT_HL: self._port_hl, PORT_SETPOINT_GENERIC: self._port_generic,
            PORT_SETPOINT: self._port_rpyt, PORT_SUPERVISOR: self._port_supervisor,
        }

    @property
    def uri(self) -> str:
        return f"udp://{self.host}:{self.port}"

    def emit(self, message: str) -> None:
        self.vehicle.emit(message)

    # ---- transport ---------------------------------------------------------------------------
    def send(self, port: int, channel: int, data: bytes = b"") -> None:
        if self.client is None or self.link_dead or self.downlink_dead:
            return
        if len(data) > CRTP_MAX_DATA:
            raise ValueError(f"CRTP packet of {len(data)} bytes")  # a bug of ours
        try:
            self.sock.sendto(bytes([crtp_header(port, channel)]) + bytes(data), self.client)
            self.stats["tx"] += 1
        except OSError:
            pass                       # the client went away: as a radio, keep running

    def _receive_all(self) -> None:
        for _ in range(200):           # bounded: the loop must get back to the ticks
            try:
                raw, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.link_dead:
                continue
            if addr != self.client:
                self.client = addr
                self.emit(f"client udp://{addr[0]}:{addr[1]}")
            self.stats["rx"] += 1
            try:
                self.handle(raw)
            except Exception as exc:   # never let a client's packet stop the vehicle
                self.stats["errors"] += 1
                self.emit(f"error handling packet {raw.hex()}: {exc!r}")

    def handle(self, raw: bytes) -> None:
        if len(raw) == 0 or len(raw) > 1 + CRTP_MAX_DATA:
            self.stats["dropped"] += 1
            return
        if raw == b"\xff":                              # null packet: cflib's UDP scan probe
            if self.client is not None and not (self.link_dead or self.downlink_dead):
                self.sock.sendto(b"\xff", self.client)
            return
        port, channel = raw[0] >> 4, raw[0] & 0x03
        handler = self.ports.get(port)
        if handler is None:
            self.stats["dropped"] += 1
            return
        handler(channel, bytes(raw[1:]))

    def drop(self) -> None:
        self.stats["dropped"] += 1

    # ---- port 15 -----------------------------------------------------------------------------
    def _port_link(self, channel: int, data: bytes) -> None:
        if channel == 0:
            self.send(PORT_LINK, 0, data)
        elif channel == 1:
            self.send(PORT_LINK, 1, b"Bitcraze Crazyflie".ljust(CRTP_MAX_DATA, b"\0"))

    # ---- port 13 -----------------------------------------------------------------------------
    def _port_platform(self, channel: int, data: bytes) -> None:
        if not data:
            return self.drop()
        if channel == 0:
            cmd = data[0]
            if cmd == 1:                               # deprecated arming request
                ok = len(data) > 1 and self.vehicle.supervisor.request_arming(bool(data[1]))
                self.send(PORT_PLATFORM, 0, bytes([1, int(ok),
                                                   int(self.vehicle.supervisor.armed)]))
            elif cmd == 2:
                ok = self.vehicle.supervisor.request_crash_recovery(True)
                self.send(PORT_PLATFORM, 0,
                          bytes([2, int(ok), int(not self.vehicle.supervisor.crashed)]))
            elif cmd == 3:
                self.send(PORT_PLATFORM, 0, b"")
            else:
                self.send(PORT_PLATFORM, 0, data)
        elif channel == 1:
            cmd = data[0]
            if cmd == 0:
                self.send(PORT_PLATFORM, 1, bytes([0]) + struct.pack("<i", CRTP_PROTOCOL_VERSION))
            elif cmd == 1:
                self.send(PORT_PLATFORM, 1, bytes([1]) + FIRMWARE_VERSION.encode()[:29])
            elif cmd == 2:
                self.send(PORT_PLATFORM, 1, bytes([2]) + DEVICE_TYPE_NAME.encode()[:29])

    # ---- port 2: parameters ------------------------------------------------------------------

    def _tick(self) -> None:
        v = self.vehicle
        v.step()
        self._run_log_blocks()
        sup_flying = v.supervisor.state in (S_FLYING, S_WARNING_LEVEL_OUT)
        if sup_flying and self.flying_since is None:
            self.flying_since = v.tick
        if (self.link_drop_after_s is not None and not self.link_dead
                and self.flying_since is not None
                and v.tick - self.flying_since >= self.link_drop_after_s * 1000):
            self.link_dead = True
            self.emit(f"fault: link dropped {self.link_drop_after_s:g} s after take-off "
                      "(nothing is received or sent from now on)")
        if (self.downlink_drop_after_s is not None and not self.downlink_dead
                and self.flying_since is not None
                and v.tick - self.flying_since >= self.downlink_drop_after_s * 1000):
            self.downlink_dead = True
            self.emit(f"fault: downlink dropped {self.downlink_drop_after_s:g} s after "
                      "take-off (the vehicle still hears the client; nothing is sent)")

    def serve_forever(self) -> None:
        t0 = time.monotonic()
        done = 0
        start = t0
        self.emit(f"listening on {self.uri}")
        while not self.stop_event.is_set():
            now = time.monotonic()
            if self.exit_after_s is not None and now - start > self.exit_after_s:
                self.emit(f"exit: --exit-after {self.exit_after_s:g} s reached")
                break
            self._receive_all()
            behind = int((now - t0) * 1000.0) - done
            if behind > 2:
                self.stats["late_ticks"] += 1
                self.stats["max_lag_ms"] = max(self.stats["max_lag_ms"], float(behind))
            if behind > OVERRUN_REPORT_MS and now - self._overrun_reported > 1.0:
                self._overrun_reported = now    # live, at most once a second
                self.emit(f"overrun: the 1 kHz loop is {behind} ms behind real time "
                          f"({self.stats['late_ticks']} late loops so far"
                          + (", catching up" if behind <= 250 else
                             ", letting simulated time slip") + ")")
            if behind > 250:                        # hopelessly behind: let time slip
                t0 += (behind - 1) / 1000.0
                self.stats["slips"] += 1
                behind = 1
            for _ in range(min(behind, 20)):
                self._tick()
                done += 1
            if behind > 20:
                continue                            # catching up: packets, then more ticks
            timeout = t0 + (done + 1) / 1000.0 - time.monotonic()
            if timeout > 0:
                try:
                    select.select([self.sock], [], [], timeout)
                except (OSError, ValueError):
                    break
        self.emit(self.summary())
        self.vehicle.save_storage()

    def summary(self) -> str:
        v = self.vehicle
        s = self.stats
        return (f"stopped: {v.tick / 1000.0:.1f} s simulated; packets in {s['rx']}, out "
                f"{s['tx']}, dropped {s['dropped']}, handler errors {s['errors']}; "
                f"late loops {s['late_ticks']} (max lag {s['max_lag_ms']:.0f} ms, "
                f"{s['slips']} slips); supervisor {STATE_NAMES[v.supervisor.state]}; motors "
                f"{'on' if v.motors_on else 'off'}; z = {v.plant.p[2]:.3f} m; max altitude "
                f"{v.max_altitude:.3f} m")

    def start(self) -> "Sitl":
        """Run the loop in a daemon thread (for tests); returns self."""
        self.thread = threading.Thread(target=self.serve_forever, name="hgdo-sitl",
                                       daemon=True)
        self.thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join(timeout)
        self.sock.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
