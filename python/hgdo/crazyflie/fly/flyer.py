"""The flight itself: take-off, the scenario, landing, aborts, the lost-link and
Ctrl-C handling (``Flyer``)."""
from __future__ import annotations

import math
import threading
import time
from typing import List, Optional, Tuple

import numpy as np

from .common import EXIT_FLIGHT_ERROR, EXIT_INTERRUPTED, EXIT_LINK_LOST, EXIT_OK, say
from .logs import Recorder
from .trajectory import Lemniscate, _smoothstep




# ---- the flight ------------------------------------------------------------------------------

class FlightAbort(Exception):
    """Something the monitor saw that ends the flight (tracking error): land."""


class LandingFailed(Exception):
    """The landing's own criterion failed (not descending): the one case for a cut."""


PROGRESS_EVERY_S = 10.0            # "time left" lines during a flight
LAND_MARGIN_S = 2.0                # after the planned landing time, to reach the ground
GROUND_M = 0.05                    # "landed": within this of the take-off height ...
TOUCH_M = 0.02                     # ... and closer still before the motors stop
SINK_MPS, SINK_DEPTH_M = 0.1, 0.2  # then the setpoint sinks below the ground, this far
TOUCH_TIMEOUT_S = 4.0


class Flyer:
    def __init__(self, args, link, recorder: Recorder):
        self.args = args
        self.link = link
        self.rec = recorder
        self.abort_reason: Optional[str] = None
        self.in_flight = threading.Event()        # between take-off and landed
        self.landing = False                       # the monitor's aborts no longer apply
        self.armed = False                         # an arming request was sent
        self.watchdog_on = threading.Event()
        self.stop_monitor = threading.Event()
        self.streaming = args.commander == "stream"
        self.full_state = self.streaming           # False: this firmware flies positions only
        self.sent = 0                              # streamed setpoints
        # the emergency-stop watchdog, once fed, locks the vehicle whenever it expires
        # (supervisor.c: it is never disarmed; only the Landed state ignores it, until the
        # landed timeout): fed only where nothing else stops a vehicle that lost its link,
        # i.e. high-level-commander flights. Streamed flights have the commander watchdog.
        self.use_watchdog = not self.streaming and not args.no_link_watchdog
        self.stream_sp = None                      # last streamed (position, velocity, acc)
        self.home = (0.0, 0.0, 0.0)
        self.window: Optional[Tuple[int, int]] = None   # vehicle ms of the scenario
        self.progress: Optional[list] = None       # [label, start, total, next report]
        self.monitor = threading.Thread(target=self._monitor, name="hgdo-fly-monitor",
                                        daemon=True)

    # ---- monitor: link silence, tracking error, the emergency-stop watchdog -------------------
    def _monitor(self) -> None:
        from ..link import LinkError
        far_since = None
        k = 0
        while not self.stop_monitor.wait(0.05):
            k += 1
            last = self.rec.last_rx
            if last is not None and time.monotonic() - last > self.args.link_timeout:
                self.link.declare_lost(f"no log data for {self.args.link_timeout:g} s")
            if self.watchdog_on.is_set() and k % 2 == 0:
                try:
                    self.link.emergency_stop_watchdog()
                except (LinkError, OSError, AttributeError):
                    pass
            position_mode = self.rec.value("hgdo.spKind", 0) == 1   # 1: position setpoint
            if self.in_flight.is_set() and self.abort_reason is None and position_mode \
                    and not self.landing:
                pos = np.array([self.rec.value(f"stateEstimate.{a}") for a in "xyz"])
                sp = np.array([self.rec.value(f"ctrltarget.{a}") for a in "xyz"])
                err = float(np.linalg.norm(pos - sp))
                if np.isfinite(err) and err > self.args.max_error:
                    far_since = far_since or time.monotonic()
                    if time.monotonic() - far_since > 0.3:
                        self.abort_reason = (f"tracking error {err:.2f} m > --max-error "
                                             f"{self.args.max_error:g} m")
                else:
                    far_since = None

    def wait(self, seconds: float) -> None:
        """Sleep, but raise at once if the link is lost or (except while landing) the monitor
        aborts."""
        from ..link import LinkLost
        end = time.monotonic() + seconds
        while True:
            if self.link.lost.is_set():
                raise LinkLost(self.link.lost_reason)
            if self.abort_reason is not None and self.in_flight.is_set() and not self.landing:
                raise FlightAbort(self.abort_reason)
            self._report_progress()
            left = end - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(0.02, left))

    def wait_until(self, predicate, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.wait(0.02)
        return predicate()

    def _start_progress(self, label: str, total_s: float) -> None:
        now = time.monotonic()
        self.progress = [label, now, total_s, now + PROGRESS_EVERY_S]

    def _report_progress(self) -> None:
        if self.progress is None:
            return
        label, start, total, due = self.progress
        now = time.monotonic()
        if now >= due and now - start < total - 1.0:
            say(f"{label}: {now - start:.0f} s of {total:.0f} s, {total - (now - start):.0f} s "
                "left")
            self.progress[3] = due + PROGRESS_EVERY_S

    def z(self) -> float:
        return float(self.rec.value("stateEstimate.z"))

    # ---- phases ------------------------------------------------------------------------------
    def preflight(self) -> None:
        from ..link import BIT_CRASHED, BIT_LOCKED, BIT_TUMBLED, LinkError
        if not self.wait_until(lambda: len(self.rec.rows) >= 5, 2.0):
            raise LinkError("no log data arrived within 2 s of starting the log blocks")
        vbat = float(self.rec.value("pm.vbat"))
        if math.isfinite(vbat) and vbat < self.args.min_vbat:
            raise LinkError(f"battery at {vbat:.2f} V, below --min-vbat {self.args.min_vbat:g}"
                            " V: charge it")
        bits = self.link.supervisor_bits()
        if bits is not None:
            for bit, what in ((BIT_LOCKED, "locked (after an emergency stop): restart it"),
                              (BIT_CRASHED, "crashed: recover or restart it"),
                              (BIT_TUMBLED, "tumbled: put it upright")):
                if bits >> bit & 1:
                    raise LinkError(f"the Crazyflie is {what}")
        if "kalman.resetEstimation" in self.link.param_names("kalman"):
            self.link.write_param("kalman.resetEstimation", 1)     # as cflib's examples
            time.sleep(0.1)
            self.link.write_param("kalman.resetEstimation", 0)
            self.wait_for_estimator()
        self.home = tuple(float(self.rec.value(f"stateEstimate.{a}")) for a in "xyz")

    def wait_for_estimator(self) -> None:
        """cflib's examples' test: the Kalman filter's position variances, sampled every
        100 ms, each vary by less than 0.001 over the last 10 samples."""
        from ..link import LinkError
        names = [f"kalman.var{a}" for a in ("PX", "PY", "PZ")]
        if not all(n in self.link.log_names("kalman") for n in names):
            say("no kalman variances in this firmware's log table: waiting 2 s instead")
            self.wait(2.0)
            return
        history: List[Tuple[float, float, float]] = []
        lock = threading.Lock()

        def on_data(index, ts, data):
            with lock:
                history.append(tuple(float(data[n]) for n in names))

        self.link.start_logging([("variance", names)], 100, on_data)

        def settled():
            with lock:
                window = history[-10:]
            return len(window) == 10 and all(
                max(v[i] for v in window) - min(v[i] for v in window) < 0.001
                for i in range(3))

        t0 = time.monotonic()
        if not self.wait_until(settled, self.args.estimator_timeout):
            raise LinkError(f"the position estimate did not settle within "
                            f"{self.args.estimator_timeout:g} s (Kalman variances "
                            f"{history[-1] if history else 'not logged'}): is the positioning "
                            "system seeing the Crazyflie?")
        say(f"position estimate settled in {time.monotonic() - t0:.1f} s")

    def arm(self) -> None:
        from ..link import BIT_CAN_FLY, LinkError
        if self.use_watchdog:
            self.watchdog_on.set()
        self.armed = True
        self.link.arm(True)

        def can_fly():
            bits = self.link.supervisor_bits()
            return bits is None or bool(bits >> BIT_CAN_FLY & 1)   # None: no supervisor port

        ok = self.wait_until(can_fly, 3.0)
        if not ok:
            raise LinkError("arming refused: the supervisor reports "
                            + self.link.describe_bits(self.link.supervisor_bits()))

    def takeoff(self) -> None:
        a = self.args
        self.rec.phase = "takeoff"
        self.in_flight.set()
        x0, y0, z0 = self.home
        if self.streaming:
            self._stream_segment(_ramp((x0, y0, z0), (x0, y0, z0 + a.height), a.takeoff_time),
                                 a.takeoff_time)
            self._stream_hold(a.settle)
        else:
            # a streamed setpoint outranks the high-level commander until this
            self.link.notify_setpoint_stop()
            time.sleep(0.02)
            self.link.takeoff(a.height + z0, a.takeoff_time)
            self.wait(a.takeoff_time + a.settle)
        if self.z() < z0 + 0.5 * a.height:
            raise FlightAbort(f"take-off failed: z = {self.z():.2f} m after "
                              f"{a.takeoff_time + a.settle:g} s")

    def fly_scenario(self) -> None:
        a = self.args
        if a.scenario == "hover":
            self.rec.phase = "hold"
            t0 = self.rec.vehicle_ms()
            self.window = (t0, t0 + int(a.duration * 1000))
            self._start_progress("hover", a.duration)
            if self.streaming:
                self._stream_hold(a.duration)
            else:
                self.wait(a.duration)
            self.progress = None
            return
        lem = Lemniscate(a.period, a.loops, a.ramp, a.size)
        origin = np.array((self.home[0], self.home[1], a.height + self.home[2]))
        if not self.streaming:
            pieces, err = lem.pieces()
            say(f"lemniscate: period {lem.period:g} s, {lem.loops} loop(s), ramps "
                f"{lem.ramp:g} s, {lem.duration:g} s in {len(pieces)} pieces "
                f"(fit error {err * 1e3:.3f} mm)")
            size = self.link.upload_trajectory(pieces)
            say(f"trajectory uploaded ({size} bytes)")
        else:
            say(f"lemniscate: period {lem.period:g} s, {lem.loops} loop(s), ramps "
                f"{lem.ramp:g} s, {lem.duration:g} s, streamed at 100 Hz as "
                + ("full-state setpoints" if self.full_state else "position setpoints"))
        self.rec.phase = "trajectory"
        t0 = self.rec.vehicle_ms()
        self.window = (t0, t0 + int(lem.duration * 1000))
        self._start_progress("lemniscate", lem.duration)
        if self.streaming:
            def along(u):
                d = lem.derivatives(u * lem.duration)
                return origin + d[:3, 0], d[:3, 1], d[:3, 2]
            self._stream_segment(along, lem.duration)
        else:
            self.link.start_trajectory(1, 1.0, relative=True)
            self.wait(lem.duration)
        self.progress = None
        self.rec.phase = "hold"
        if self.streaming:
            self._stream_hold(0.5)
        else:
            self.wait(0.5)

    def land(self) -> None:
        """Land and wait until down; the motors are off afterwards. The monitor's aborts do
        not apply any more (the landing is what an abort asks for); the landing fails only by
        its own criteria: LandingFailed when it stops descending above the ground, LinkLost
        when the link goes."""
        a = self.args
        self.landing = True
        self.rec.phase = "land"
        ground = self.home[2]
        if self.streaming:
            if self.stream_sp is not None:
                here = self.stream_sp[0]
            else:
                here = np.array([float(self.rec.value(f"stateEstimate.{c}")) for c in "xyz"])
            self._stream_segment(_ramp(here, (here[0], here[1], ground), a.land_time),
                                 a.land_time)
        else:
            self.link.land(ground, a.land_time)
            self.wait(a.land_time)
        self._touch_down(ground)
        if self.streaming:
            self.link.send_stop()
        else:
            self.link.hl_stop()
        self.in_flight.clear()                 # motors off from here on
        self.rec.phase = "landed"
        if self.streaming:
            self._stream_stop_until_landed()
        else:
            self._wait_not_flying()

    def _touch_down(self, ground: float) -> None:
        """After the planned landing: until within TOUCH_M of the ground, keep lowering the
        setpoint below it at SINK_MPS (a controller without its observer sits centimetres
        high in ground effect); LandingFailed if the height stops falling (by less than 1 cm
        in the last second) while still above GROUND_M, or after TOUCH_TIMEOUT_S."""
        start = time.monotonic()
        history: List[Tuple[float, float]] = []
        sink_from = None
        while True:
            now, z = time.monotonic(), self.z()
            if z < ground + TOUCH_M:
                return
            history.append((now, z))
            history = [(t, h) for t, h in history if now - t <= 1.0]
            stalled = now - start > 1.0 and history[0][1] - z < 0.01
            if (stalled and z > ground + GROUND_M) or now - start > TOUCH_TIMEOUT_S:
                if z < ground + GROUND_M:
                    return                      # down to within 5 cm: that is landed
                raise LandingFailed(f"not descending: z = {z:.2f} m, "
                                    f"{now - start:.1f} s after the planned landing ended")
            if self.streaming:
                if sink_from is None:
                    sink_from = now
                target = ground - min(SINK_DEPTH_M, SINK_MPS * (now - sink_from))
                x, y = self.stream_sp[0][:2]
                self._send((x, y, target), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                self.wait(0.01)
            else:
                if sink_from is None and now - start > 0.5:
                    sink_from = now
                    self.link.land(ground - SINK_DEPTH_M, SINK_DEPTH_M / SINK_MPS)
                self.wait(0.02)

    def stop_motors(self) -> None:
        """Motors off now: stop the high-level commander and send the stop setpoint."""
        for _ in range(3):
            try:
                self.link.hl_stop()
                self.link.send_stop()
            except Exception:
                pass
            time.sleep(0.02)
        self.in_flight.clear()

    def disarm(self) -> None:
        try:
            self.link.arm(False)
        except Exception:
            pass

    def _wait_not_flying(self) -> None:
        """The supervisor calls the vehicle flying for 2 s after the motors stop; closing the
        link before that would leave it to the commander watchdog."""
        from ..link import BIT_FLYING
        self.wait_until(lambda: not ((self.link.supervisor_bits() or 0) >> BIT_FLYING & 1),
                        4.0)

    # ---- streaming ----------------------------------------------------------------------------
    def _send(self, position, velocity, acceleration) -> None:
        if self.full_state:
            self.link.send_full_state(position, velocity, acceleration, 0.0)
        else:
            self.link.send_position(*(float(v) for v in position), 0.0)
        self.stream_sp = (np.array(position, dtype=float), np.array(velocity, dtype=float),
                          np.array(acceleration, dtype=float))
        self.sent += 1
        if self.full_state and self.sent == 20 and self.rec.value("hgdo.spKind", 0) == 3:
            # 3: the adapter flies it as unsupported (an older adapter): positions it flies
            self.full_state = False
            say("this firmware's adapter does not fly full-state setpoints (hgdo.spKind = 3): "
                "streaming position setpoints, without feed-forward")

    def _stream_segment(self, along, duration_s: float, sleep=None) -> None:
        """Stream setpoints at 100 Hz along ``along(u)`` = (position, velocity, acceleration),
        u = 0..1 over ``duration_s``."""
        sleep = sleep or self.wait
        start = time.monotonic()
        k = 0
        while True:
            u = min(1.0, k * 0.01 / duration_s) if duration_s > 0 else 1.0
            self._send(*along(u))
            if u >= 1.0:
                return
            k += 1
            sleep(max(0.0, start + k * 0.01 - time.monotonic()))

    def _stream_hold(self, duration_s: float, sleep=None) -> None:
        position = self.stream_sp[0]
        self._stream_segment(lambda u: (position, np.zeros(3), np.zeros(3)), duration_s,
                             sleep)

    def _stream_until(self, predicate, timeout_s: float) -> bool:
        """Hold the last setpoint until ``predicate()`` or the timeout."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self._stream_hold(0.05)
        return predicate()

    def _stream_stop_until_landed(self) -> None:
        from ..link import BIT_FLYING
        end = time.monotonic() + 4.0
        while time.monotonic() < end:
            self.link.send_stop()
            bits = self.link.supervisor_bits()
            if not ((bits or 0) >> BIT_FLYING & 1):
                break
            self.wait(0.1)
        self.link.notify_setpoint_stop()

    # ---- the whole flight, safe on every path -------------------------------------------------
    def run(self) -> int:
        from ..link import LinkError, LinkLost
        self.monitor.start()
        code = EXIT_OK
        try:
            self.arm()
            say(f"armed; taking off to {self.args.height:g} m")
            self.takeoff()
            say(f"flying: {self.args.scenario}")
            self.fly_scenario()
            say("landing")
            self.land()
            say("landed, motors off")
        except KeyboardInterrupt:
            say("interrupted (Ctrl-C): landing; press Ctrl-C again to stop the motors at once")
            code = self._safe_end(EXIT_INTERRUPTED)
        except LinkLost as exc:
            code = self._link_lost(str(exc))
        except LandingFailed as exc:
            self.stop_motors()
            say(f"landing failed ({exc}): motors stopped")
            code = EXIT_FLIGHT_ERROR
        except (FlightAbort, LinkError, Exception) as exc:   # anything: land, then report
            kind = "aborted" if isinstance(exc, FlightAbort) else "error"
            say(f"{kind}: {exc}; landing")
            code = self._safe_end(EXIT_FLIGHT_ERROR)
        finally:
            if not self.link.lost.is_set():
                self.disarm()
            self.stop_monitor.set()
        return code

    def _safe_end(self, code: int) -> int:
        from ..link import LinkLost
        if not self.in_flight.is_set():
            self.stop_motors()
            say("motors off (not flying)")
            return code
        try:
            self.land()
            say("landed, motors off")
        except KeyboardInterrupt:
            self.stop_motors()
            say("second Ctrl-C: motors stopped")
            return EXIT_INTERRUPTED
        except LinkLost as exc:
            return self._link_lost(str(exc))
        except LandingFailed as exc:
            self.stop_motors()
            say(f"landing failed ({exc}): motors stopped")
        except Exception as exc:
            self.stop_motors()
            say(f"landing failed (error: {exc}): motors stopped")
        return code

    def _link_lost(self, reason: str) -> int:
        """The logs went silent: the vehicle may still hear us (only the way back lost). Land
        it blind, as commanded landings, then stop streaming: no stop setpoint and no zero
        RPYT (cflib's disconnect) that would cut the motors of a vehicle still in the air."""
        a = self.args
        say(f"link lost ({reason}): landing blind in case the Crazyflie still hears us")
        if not self.in_flight.is_set():
            self.watchdog_on.clear()
            return EXIT_LINK_LOST
        try:
            if self.streaming:
                here = self.stream_sp[0] if self.stream_sp is not None else \
                    np.array((self.home[0], self.home[1], self.home[2] + a.height))
                ground = (here[0], here[1], self.home[2])
                self._stream_segment(_ramp(here, ground, a.land_time), a.land_time,
                                     sleep=time.sleep)
                self._stream_hold(1.0, sleep=time.sleep)           # settle on the ground
            else:
                for _ in range(3):
                    self.link.land(self.home[2], a.land_time)
                    time.sleep(0.02)
                time.sleep(a.land_time + 1.0)           # the watchdog feeds go on meanwhile
        except Exception:                               # best effort: the link is gone
            pass
        self.watchdog_on.clear()
        if self.streaming:
            what = ("if it did not hear the landing, its commander watchdog levels it after "
                    "0.5 s and stops the motors 2 s after the last setpoint")
        elif self.use_watchdog:
            what = ("if it did not hear the landing, its emergency-stop watchdog stopped the "
                    "motors 1 s after the last message from hgdo-fly (it is then locked: "
                    "restart it)")
        else:
            what = ("WARNING: --no-link-watchdog was given, so if it did not hear the landing "
                    "nothing on the vehicle stops it: it flies its last high-level command and "
                    "hovers")
        say(f"landing sent; {what}")
        self.in_flight.clear()
        return EXIT_LINK_LOST


def _ramp(start, end, duration_s: float):
    """A rest-to-rest septic smoothstep from ``start`` to ``end`` over ``duration_s``:
    along(u) = (position, velocity, acceleration)."""
    start = np.asarray(start, dtype=float)
    delta = np.asarray(end, dtype=float) - start
    T = max(duration_s, 1e-9)

    def along(u):
        _, s, ds, dds = _smoothstep(u)
        return start + delta * s, delta * ds / T, delta * dds / T ** 2

    return along
