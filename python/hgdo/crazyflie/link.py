"""The one place hgdo talks to cflib (pinned at 0.1.34).

``hgdo-fly`` and the tests use :class:`CrazyflieLink` only; nothing else in the package imports
cflib, so a later cflib (or cflib2, whose API is async) replaces this file and nothing else.

Every call that waits for the Crazyflie takes a timeout: cflib's own blocking helpers do not
(``SyncCrazyflie.open_link`` waits forever on a silent link, ``TrajectoryMemory.write_data_sync``
too), so this module drives cflib's callback API and waits on its own events instead.

Values read back from parameters are strings as cflib returns them (``str()`` of the value
unpacked from the firmware's bytes, so floats are float32-rounded): :func:`same_value` compares
a written value with what came back.
"""
from __future__ import annotations

import logging
import math
import os
import struct
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

try:
    import cflib
    import cflib.crtp
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.log import LogConfig
    from cflib.crazyflie.mem import MemoryElement, Poly4D
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("hgdo-fly needs cflib 0.1.34: pip install 'cflib==0.1.34' "
                      "(or pip install 'hgdo[fly]')") from exc

CFLIB_VERSION_PINNED = "0.1.34"
DEFAULT_URI = "radio://0/80/2M/E7E7E7E7E7"
CONTROLLER_OOT = 6                  # stabilizer.controller value of the out-of-tree controller
LOG_MAX_BYTES = 26                  # one log block's payload
LOG_MIN_PERIOD_MS = 10
SUPERVISOR_BITS = ("can be armed", "armed", "auto armed", "can fly", "flying", "tumbled",
                   "locked", "crashed", "HL control active", "HL trajectory finished",
                   "HL control disabled")
BIT_ARMED, BIT_CAN_FLY, BIT_FLYING, BIT_TUMBLED, BIT_LOCKED, BIT_CRASHED = 1, 3, 4, 5, 6, 7

_LOG_SIZES = {"uint8_t": 1, "int8_t": 1, "uint16_t": 2, "int16_t": 2, "uint32_t": 4,
              "int32_t": 4, "float": 4, "FP16": 2}
_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
               "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1),
               "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
               "int64_t": (-2**63, 2**63 - 1)}

_drivers_ready = False
_drivers_lock = threading.Lock()


class LinkError(Exception):
    """The link could not do what was asked; the message says what to do about it."""


class LinkLost(LinkError):
    """The link went away while connected."""


class ParamError(LinkError):
    """A parameter write or read failed (unknown name, wrong type, refused, rejected)."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"{name}: {reason}")
        self.name = name
        self.reason = reason


def default_uri() -> str:
    """``$CFLIB_URI``, as cflib's own examples read it, else the factory radio address."""
    return os.environ.get("CFLIB_URI", DEFAULT_URI)


def init_drivers() -> None:
    global _drivers_ready
    with _drivers_lock:
        if not _drivers_ready:
            cflib.crtp.init_drivers()
            _drivers_ready = True


def float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


def same_value(ctype: str, written, read_back: str) -> bool:
    """Whether the string cflib read back is the value written, after the firmware's type:
    floats compare after rounding to float32 (NaN equals NaN), integers exactly."""
    try:
        back = float(read_back)
    except (TypeError, ValueError):
        return False
    if ctype in ("float", "FP16", "double"):
        expected = float32(written) if ctype == "float" else float(written)
        if math.isnan(expected) or math.isnan(back):
            return math.isnan(expected) and math.isnan(back)
        return back == expected or abs(back - expected) <= 1e-7 * max(1.0, abs(expected))
    return back == int(written)


def check_value(ctype: str, value, name: str):
    """The value as the parameter's type takes it, or ParamError."""
    if ctype in ("float", "FP16", "double"):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(name, f"expected a number, got {value!r}") from None
        return v
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ParamError(name, f"expected an integer, got {value!r}") from None
    if isinstance(value, bool) or not f.is_integer():
        raise ParamError(name, f"expected an integer ({ctype}), got {value!r}")
    lo, hi = _INT_RANGES.get(ctype, (-2**63, 2**63))
    if not lo <= int(f) <= hi:
        raise ParamError(name, f"{int(f)} does not fit {ctype} ({lo}..{hi})")
    return int(f)


def log_blocks(names: Sequence[str], sizes: Dict[str, int]) -> List[List[str]]:
    """Split variables, in order, into blocks of at most 26 bytes."""
    blocks: List[List[str]] = [[]]
    used = 0
    for name in names:
        size = sizes[name]
        if used + size > LOG_MAX_BYTES and blocks[-1]:
            blocks.append([])
            used = 0
        blocks[-1].append(name)
        used += size
    return [b for b in blocks if b]


class CrazyflieLink:
    """A connection to one Crazyflie (or hgdo-sitl) through cflib 0.1.34."""

    def __init__(self, uri: Optional[str] = None, cache_dir: Optional[str] = None):
        self.uri = uri or default_uri()
        self.cache_dir = cache_dir
        self.cf: Optional[Crazyflie] = None
        self.lost = threading.Event()
        self.lost_reason = ""
        self._lost_callbacks: List[Callable[[str], None]] = []
        self._log_configs: List[LogConfig] = []
        self._log_errors: List[str] = []
        self._closing = False

    # ---- connection ------------------------------------------------------------------------
    def connect(self, timeout_s: float = 10.0) -> None:
        """Open the link and wait (at most ``timeout_s``) until the TOCs are in and every
        parameter value has been read once."""
        init_drivers()
        if self.cache_dir:
            os.makedirs(self.cache_dir, exist_ok=True)
        cf = Crazyflie(rw_cache=self.cache_dir)
        self.cf = cf
        connected = threading.Event()
        fully = threading.Event()
        failure: List[str] = []

        def on_connected(uri):
            connected.set()

        def on_fully(uri):
            fully.set()

        def on_failed(uri, msg):
            first = str(msg).strip().splitlines()[0] if str(msg).strip() else "failed"
            failure.append(first.replace("Couldn't load link driver: ", ""))
            connected.set()
            fully.set()

        cf.connected.add_callback(on_connected)
        cf.fully_connected.add_callback(on_fully)
        cf.connection_failed.add_callback(on_failed)
        cf.connection_lost.add_callback(self._on_lost)
        deadline = time.monotonic() + timeout_s
        # cflib logs a missing Crazyradio (or any driver failure) as a 25-line traceback
        # before connection_failed reaches us; we say it in one line below instead
        driver_log = logging.getLogger("cflib.crazyflie")
        level = driver_log.level
        driver_log.setLevel(logging.CRITICAL)
        try:
            cf.open_link(self.uri)
        finally:
            driver_log.setLevel(level)
        ok = connected.wait(max(0.0, deadline - time.monotonic()))
        if ok and not failure:
            ok = fully.wait(max(0.0, deadline - time.monotonic()))
        if failure or not ok:
            self._closing = True
            try:
                cf.close_link()
            except Exception:       # the link may be half open; nothing more to do
                pass
            if failure:
                raise LinkError(f"cannot connect to {self.uri}: {failure[0]}. "
                                + self._connect_advice())
            raise LinkError(f"no answer from {self.uri} within {timeout_s:g} s. "
                            + self._connect_advice())

    def _connect_advice(self) -> str:
        if self.uri.startswith("udp://"):
            return ("Is hgdo-sitl (python -m hgdo.sitl) running on that address and port?")
        if self.uri.startswith("radio://"):
            return ("Is the Crazyradio plugged in, the Crazyflie switched on, and the URI "
                    "its address (cfclient's scan shows it; set CFLIB_URI or --uri)?")
        return "Check the URI (radio://..., usb://..., udp://HOST:PORT)."

    def _on_lost(self, uri, msg):
        if not self._closing:
            self.lost_reason = str(msg).strip().splitlines()[0] if str(msg).strip() \
                else "connection lost"
            self.lost.set()
            for cb in list(self._lost_callbacks):
                cb(self.lost_reason)

    def on_lost(self, callback: Callable[[str], None]) -> None:
        self._lost_callbacks.append(callback)

    def declare_lost(self, reason: str) -> None:
        """Mark the link lost from outside (e.g. no log data for too long)."""
        if not self.lost.is_set():
            self.lost_reason = reason
            self.lost.set()
            for cb in list(self._lost_callbacks):
                cb(reason)

    def close(self) -> None:
        """Stop logging and close the link, without the zero RPYT setpoint cflib's
        ``close_link`` sends first: in the air that setpoint stops the motors (a best-effort
        landing after a link loss would end in a cut), and on the ground it would outrank the
        high-level commander of the next session."""
        if self.cf is None:
            return
        self._closing = True
        commander = self.cf.commander
        try:
            for conf in self._log_configs:
                try:
                    conf.stop()
                except Exception:
                    pass
            self._log_configs = []
            commander.send_setpoint = lambda *args, **kwargs: None
            self.cf.close_link()
        except Exception:
            pass
        finally:
            commander.__dict__.pop("send_setpoint", None)

    @property
    def protocol_version(self) -> int:
        return self.cf.platform.get_protocol_version()

    # ---- TOCs -------------------------------------------------------------------------------
    def param_groups(self) -> List[str]:
        return sorted(self.cf.param.toc.toc)

    def log_groups(self) -> List[str]:
        return sorted(self.cf.log.toc.toc)

    def param_names(self, group: str) -> List[str]:
        return [f"{group}.{n}" for n in self.cf.param.toc.toc.get(group, {})]

    def log_names(self, group: str) -> List[str]:
        return [f"{group}.{n}" for n in self.cf.log.toc.toc.get(group, {})]

    def param_info(self, name: str) -> dict:
        element = self.cf.param.toc.get_element_by_complete_name(name) if "." in name else None
        if element is None:
            raise ParamError(name, "not in the Crazyflie's parameter table")
        return {"name": name, "type": element.ctype, "read_only": element.access == 1,
                "persistent": element.is_persistent()}

    def log_type(self, name: str) -> str:
        element = self.cf.log.toc.get_element_by_complete_name(name) if "." in name else None
        if element is None:
            raise KeyError(f"{name}: not in the Crazyflie's log table")
        return element.ctype

    def cached_value(self, name: str) -> Optional[str]:
        group, short = name.split(".", 1)
        return self.cf.param.values.get(group, {}).get(short)

    # ---- parameters -------------------------------------------------------------------------
    def _wait_update(self, name: str, action: Callable[[], None], timeout_s: float) -> str:
        group, short = name.split(".", 1)
        got: List[str] = []
        event = threading.Event()

        def cb(complete_name, value):
            if complete_name == name and not event.is_set():
                got.append(value)
                event.set()

        self.cf.param.add_update_callback(group=group, name=short, cb=cb)
        try:
            action()
            if not event.wait(timeout_s):
                if self.lost.is_set():
                    raise LinkLost(f"link lost ({self.lost_reason})")
                raise ParamError(name, f"no answer within {timeout_s:g} s")
        finally:
            self.cf.param.remove_update_callback(group=group, name=short, cb=cb)
        return got[0]

    def write_param(self, name: str, value, timeout_s: float = 2.0) -> str:
        """Write and wait for the firmware's echo; returns the echoed value (a string)."""
        info = self.param_info(name)
        if info["read_only"]:
            raise ParamError(name, "read-only")
        v = check_value(info["type"], value, name)

        def send():
            try:
                self.cf.param.set_value(name, v)
            except struct.error as exc:
                raise ParamError(name, f"cannot encode {value!r} as {info['type']}: {exc}")
            except (KeyError, AttributeError) as exc:
                raise ParamError(name, str(exc))

        return self._wait_update(name, send, timeout_s)

    def read_param(self, name: str, timeout_s: float = 2.0) -> str:
        """Ask the firmware for the current value (not cflib's cache)."""
        self.param_info(name)
        return self._wait_update(name, lambda: self.cf.param.request_param_update(name),
                                 timeout_s)

    def _misc_request(self, call, name: str, timeout_s: float):
        result: List = []
        event = threading.Event()

        def cb(complete_name, value):
            result.append(value)
            event.set()

        call(name, cb)
        if not event.wait(timeout_s):
            raise ParamError(name, f"no answer within {timeout_s:g} s")
        return result[0]

    def persistent_store(self, name: str, timeout_s: float = 3.0) -> bool:
        if not self.param_info(name)["persistent"]:
            raise ParamError(name, "not a persistent parameter")
        return bool(self._misc_request(self.cf.param.persistent_store, name, timeout_s))

    def persistent_clear(self, name: str, timeout_s: float = 3.0) -> bool:
        if not self.param_info(name)["persistent"]:
            raise ParamError(name, "not a persistent parameter")
        return bool(self._misc_request(self.cf.param.persistent_clear, name, timeout_s))

    def persistent_state(self, name: str, timeout_s: float = 3.0):
        """(is_stored, default_value, stored_value or None), or None."""
        if not self.param_info(name)["persistent"]:
            raise ParamError(name, "not a persistent parameter")
        state = self._misc_request(self.cf.param.persistent_get_state, name, timeout_s)
        if state is None:
            return None
        return (bool(state.is_stored), state.default_value, state.stored_value)

    # ---- logging ------------------------------------------------------------------------------
    def start_logging(self, blocks: Sequence[Tuple[str, Sequence[str]]], period_ms: int,
                      callback: Callable[[int, int, dict], None],
                      timeout_s: float = 3.0) -> None:
        """Start one log block per (name, variables) at ``period_ms`` (>= 10 ms);
        ``callback(block_index, timestamp_ms, values)`` runs in cflib's receive thread."""
        if period_ms < LOG_MIN_PERIOD_MS:
            raise LinkError(f"log period {period_ms} ms: cflib's minimum is "
                            f"{LOG_MIN_PERIOD_MS} ms")
        started: Dict[int, threading.Event] = {}
        for index, (block_name, names) in enumerate(blocks):
            try:
                size = sum(_LOG_SIZES[self.log_type(n)] for n in names)
            except KeyError as exc:
                raise LinkError(f"log block {block_name}: {exc.args[0]}") from None
            if size > LOG_MAX_BYTES:
                raise LinkError(f"log block {block_name}: {size} bytes, more than "
                                f"{LOG_MAX_BYTES}")
            conf = LogConfig(name=block_name, period_in_ms=period_ms)
            for n in names:
                conf.add_variable(n)
            event = threading.Event()
            started[index] = event

            def on_data(ts, data, logconf, index=index):
                callback(index, ts, data)

            def on_started(logconf, is_started, event=event):
                if is_started:
                    event.set()

            def on_error(logconf, msg):
                self._log_errors.append(f"{logconf.name}: {msg}")

            conf.data_received_cb.add_callback(on_data)
            conf.started_cb.add_callback(on_started)
            conf.error_cb.add_callback(on_error)
            try:
                self.cf.log.add_config(conf)
            except (KeyError, AttributeError) as exc:
                raise LinkError(f"log block {block_name}: {exc}") from None
            self._log_configs.append(conf)
            conf.start()
        deadline = time.monotonic() + timeout_s
        for index, event in started.items():
            if not event.wait(max(0.0, deadline - time.monotonic())):
                detail = "; ".join(self._log_errors) or "no answer"
                raise LinkError(f"log block {blocks[index][0]} did not start ({detail})")

    def stop_logging(self) -> None:
        for conf in self._log_configs:
            try:
                conf.stop()
                conf.delete()
            except Exception:
                pass
        self._log_configs = []

    # ---- supervisor ---------------------------------------------------------------------------
    def supervisor_bits(self) -> Optional[int]:
        """The supervisor's state bitfield (None if the firmware has no supervisor port)."""
        if self.protocol_version < 12:
            return None
        return self.cf.supervisor.read_bitfield()

    @staticmethod
    def describe_bits(bits: Optional[int]) -> str:
        if bits is None:
            return "unknown (firmware older than CRTP protocol 12)"
        names = [n for i, n in enumerate(SUPERVISOR_BITS) if bits >> i & 1]
        return ", ".join(names) if names else "none"

    def arm(self, do_arm: bool) -> None:
        self.cf.supervisor.send_arming_request(do_arm)

    def emergency_stop(self) -> None:
        self.cf.supervisor.send_emergency_stop()

    def emergency_stop_watchdog(self) -> None:
        """Feed the firmware's emergency-stop watchdog: once fed, the Crazyflie stops its
        motors (and locks) when no feed arrives for 1 s."""
        self.cf.supervisor.send_emergency_stop_watchdog()

    # ---- high-level commander -----------------------------------------------------------------
    def takeoff(self, height_m: float, duration_s: float) -> None:
        self.cf.high_level_commander.takeoff(height_m, duration_s)

    def land(self, height_m: float, duration_s: float) -> None:
        self.cf.high_level_commander.land(height_m, duration_s)

    def go_to(self, x, y, z, yaw_rad, duration_s, relative=False) -> None:
        self.cf.high_level_commander.go_to(x, y, z, yaw_rad, duration_s, relative)

    def hl_stop(self) -> None:
        self.cf.high_level_commander.stop()

    def upload_trajectory(self, pieces: Sequence[Tuple[Sequence[Sequence[float]], float]],
                          trajectory_id: int = 1, timeout_s: float = 10.0) -> int:
        """Write ``pieces`` ((x, y, z, yaw coefficient lists of 8, ascending powers), duration)
        to the trajectory memory at offset 0 and define them as ``trajectory_id``; returns the
        bytes written."""
        mems = self.cf.mem.get_mems(MemoryElement.TYPE_TRAJ)
        if not mems:
            raise LinkError("this Crazyflie has no trajectory memory (high-level commander)")
        mem = mems[0]
        mem.trajectory = [Poly4D(float(duration),
                                 Poly4D.Poly([float(c) for c in coeffs[0]]),
                                 Poly4D.Poly([float(c) for c in coeffs[1]]),
                                 Poly4D.Poly([float(c) for c in coeffs[2]]),
                                 Poly4D.Poly([float(c) for c in coeffs[3]]))
                          for coeffs, duration in pieces]
        done = threading.Event()
        outcome: List[bool] = []

        def ok(mem_, addr):
            outcome.append(True)
            done.set()

        def failed(mem_, addr):
            outcome.append(False)
            done.set()

        size = mem.write_data(ok, failed)
        if size > mem.size:
            raise LinkError(f"trajectory of {size} bytes does not fit the {mem.size}-byte "
                            "memory")
        if not done.wait(timeout_s):
            raise LinkError(f"trajectory upload: no answer within {timeout_s:g} s")
        if not outcome[0]:
            raise LinkError("trajectory upload refused by the Crazyflie")
        self.cf.high_level_commander.define_trajectory(trajectory_id, 0, len(pieces))
        return size

    def start_trajectory(self, trajectory_id: int = 1, time_scale: float = 1.0,
                         relative: bool = True) -> None:
        self.cf.high_level_commander.start_trajectory(trajectory_id, time_scale,
                                                      relative_position=relative)

    # ---- streamed setpoints -----------------------------------------------------------------
    def send_position(self, x: float, y: float, z: float, yaw_deg: float = 0.0) -> None:
        self.cf.commander.send_position_setpoint(x, y, z, yaw_deg)

    def send_full_state(self, position, velocity, acceleration, yaw_rad: float = 0.0) -> None:
        """A full-state setpoint: position [m], velocity [m/s] and acceleration [m/s^2] as
        feed-forward, the attitude a yaw-only quaternion. Raises ValueError for a value the
        packet's int16 millimetre fields cannot carry (|v| > 32.7) or a non-finite one."""
        values = [float(v) for v in (*position, *velocity, *acceleration)]
        if not all(math.isfinite(v) and abs(v) < 32.7 for v in values) or \
                not math.isfinite(yaw_rad):
            raise ValueError(f"full-state setpoint out of range: {values}, yaw {yaw_rad}")
        half = 0.5 * float(yaw_rad)
        quaternion = (0.0, 0.0, math.sin(half), math.cos(half))      # x, y, z, w
        self.cf.commander.send_full_state_setpoint(values[0:3], values[3:6], values[6:9],
                                                   quaternion, 0.0, 0.0, 0.0)

    def send_stop(self) -> None:
        """The stop setpoint: motors off now (streamed-setpoint priority)."""
        self.cf.commander.send_stop_setpoint()

    def notify_setpoint_stop(self) -> None:
        """Hand the setpoint back to the high-level commander."""
        self.cf.commander.send_notify_setpoint_stop()


def quiet_cflib_logging() -> None:
    """cflib logs every TOC-cache miss as a warning; keep only errors."""
    logging.getLogger("cflib").setLevel(logging.ERROR)


__all__ = ["CrazyflieLink", "LinkError", "LinkLost", "ParamError", "default_uri",
           "same_value", "check_value", "log_blocks", "CONTROLLER_OOT", "float32"]
