"""The supervisor (port 9's state): supervisor.c + supervisor_state_machine.c of the firmware,
written anew, on the SITL's millisecond tick."""
from __future__ import annotations

from typing import Callable


from .. import crtp_planner

from .constants import (EMERGENCY_STOP_WATCHDOG_MS, IS_FLYING_HYSTERESIS_MS, STATE_NAMES, S_ARMING,
                        S_CRASHED, S_FLYING, S_FREE_FALL, S_LANDED, S_LOCKED, S_NOT_INITIALIZED,
                        S_PREFLIGHT_NOT_PASSED, S_PREFLIGHT_PASSED, S_READY, S_RESET,
                        S_WARNING_LEVEL_OUT, TUMBLE_TILT_ACCZ, TUMBLE_TILT_MS,
                        TUMBLE_UPSIDE_DOWN_ACCZ, TUMBLE_UPSIDE_DOWN_MS, WDT_SHUTDOWN_MS,
                        WDT_STABILIZE_MS)


class Supervisor:
    """supervisor.c + supervisor_state_machine.c, on the SITL's millisecond tick."""
    def __init__(self, auto_arm: bool, emit: Callable[[str], None]):
        self.auto_arm = auto_arm
        self.emit = emit
        self.state = S_NOT_INITIALIZED
        self.armed = False
        self.crashed = False
        self.can_fly_flag = False
        self.is_flying = False
        self.is_tumbled = False
        self.latest_thrust_tick = 0
        self.initial_tumble_tick = 0
        self.latest_arming_tick = 0
        self.latest_landing_tick = 0
        self.emergency_requested = False
        self.watchdog_tick = 0
        self.param_emergency_stop = 0        # stabilizer.stop
        self.preflight_timeout_ms = 30000    # supervisor.prefltTimeout
        self.landed_timeout_ms = 3000        # supervisor.landedTimeout
        self.tumble_check = 1                # supervisor.tmblChckEn
        self.reason = ""

    # ---- queries -------------------------------------------------------------------------
    def can_arm(self) -> bool:
        return self.state == S_PREFLIGHT_PASSED

    def can_fly(self) -> bool:
        self.can_fly_flag = self.state in (S_READY, S_FLYING, S_WARNING_LEVEL_OUT, S_LANDED)
        return self.can_fly_flag

    def motors_allowed(self) -> bool:
        return self.state in (S_ARMING, S_READY, S_FLYING, S_WARNING_LEVEL_OUT, S_LANDED)

    def bitfield(self, hl_state: int, hl_finished: bool) -> int:
        bits = 0
        if self.can_arm():
            bits |= 0x0001
        if self.armed:
            bits |= 0x0002
        if self.auto_arm:
            bits |= 0x0004
        if self.can_fly():
            bits |= 0x0008
        if self.is_flying:
            bits |= 0x0010
        if self.is_tumbled:
            bits |= 0x0020
        if self.state == S_LOCKED:
            bits |= 0x0040
        if self.crashed:
            bits |= 0x0080
        if hl_state & crtp_planner.STATE_FLYING:
            bits |= 0x0100
        if hl_finished:
            bits |= 0x0200
        if hl_state == crtp_planner.STATE_DISABLED:
            bits |= 0x0400
        return bits

    # ---- requests ------------------------------------------------------------------------
    def request_arming(self, do_arm: bool) -> bool:
        if do_arm == self.armed:
            return True
        if do_arm and not self.can_arm():
            return False
        self.armed = do_arm
        return True

    def request_crash_recovery(self, do_recover: bool) -> bool:
        if not do_recover:
            self.crashed = True
            return True
        if self.is_tumbled:
            return False
        self.crashed = False
        return True

    # ---- the 25 Hz update ----------------------------------------------------------------
    def update(self, tick: int, acc_g, motors, setpoint_timestamp: int) -> None:
        if any(m > 0.0 for m in motors):          # idle thrust 0 (no arming required)
            self.latest_thrust_tick = tick
        flying = self.latest_thrust_tick != 0 and \
            (tick - self.latest_thrust_tick) < IS_FLYING_HYSTERESIS_MS
        tumbled = self._tumbled(tick, acc_g) and bool(self.tumble_check)
        age = tick - setpoint_timestamp
        wdt_warning = age > WDT_STABILIZE_MS
        wdt_timeout = age > WDT_SHUTDOWN_MS
        emergency = (self.emergency_requested or bool(self.param_emergency_stop)
                     or (self.watchdog_tick > 0
                         and tick >= self.watchdog_tick + EMERGENCY_STOP_WATCHDOG_MS))
        preflight_timeout = (self.latest_arming_tick != 0
                             and tick - self.latest_arming_tick > self.preflight_timeout_ms)
        landing_timeout = (self.latest_landing_tick != 0
                           and tick - self.latest_landing_tick > self.landed_timeout_ms)
        s = self.state
        new = s
        why = ""
        if s == S_NOT_INITIALIZED:
            new = S_PREFLIGHT_NOT_PASSED
        elif s == S_PREFLIGHT_NOT_PASSED:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif not tumbled:
                new = S_PREFLIGHT_PASSED
        elif s == S_PREFLIGHT_PASSED:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif tumbled:
                new, why = S_PREFLIGHT_NOT_PASSED, "tumbled"
            elif self.armed:
                new = S_ARMING
        elif s == S_ARMING:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif tumbled or not self.armed:
                new, why = S_PREFLIGHT_NOT_PASSED, "tumbled" if tumbled else "disarmed"
            else:
                new = S_READY                      # no DSHOT: RPM check always passes
        elif s == S_READY:
            if emergency:
                new, why = S_FREE_FALL, "emergency stop"
            elif tumbled or preflight_timeout or not self.armed:
                new, why = S_PREFLIGHT_NOT_PASSED, ("tumbled" if tumbled else
                                                    "pre-flight timeout" if preflight_timeout
                                                    else "disarmed")
            elif flying:
                new = S_FLYING
        elif s == S_FLYING:
            if wdt_timeout or emergency:
                new, why = S_FREE_FALL, ("commander watchdog: no setpoint for 2 s"
                                         if wdt_timeout else "emergency stop")
            elif tumbled:
                new, why = S_CRASHED, "tumbled"
            elif not self.armed:
                new, why = S_RESET, "disarmed"
            elif wdt_warning:
                new, why = S_WARNING_LEVEL_OUT, "commander watchdog: no setpoint for 0.5 s"
            elif not flying:
                new = S_LANDED
        elif s == S_LANDED:
            if landing_timeout or not self.armed:
                new, why = S_RESET, "landed timeout" if landing_timeout else "disarmed"
            elif flying:
                new = S_FLYING
        elif s == S_RESET:
            new = S_PREFLIGHT_NOT_PASSED
        elif s == S_WARNING_LEVEL_OUT:
            if wdt_timeout or tumbled or emergency:
                new, why = S_FREE_FALL, ("commander watchdog: no setpoint for 2 s"
                                         if wdt_timeout else "tumbled" if tumbled
                                         else "emergency stop")
            elif not wdt_warning:
                new = S_FLYING
        elif s == S_FREE_FALL:
            new = S_LOCKED
        elif s == S_CRASHED:
            if emergency:
                new, why = S_LOCKED, "emergency stop"
            elif not self.crashed and not tumbled:
                new = S_PREFLIGHT_NOT_PASSED
        if new != s:
            self.state = new
            self.reason = why
            self.emit(f"supervisor: {STATE_NAMES[s]} -> {STATE_NAMES[new]}"
                      + (f" ({why})" if why else ""))
            self._post_transition(s, new, tick)
        self.is_flying = self.state in (S_FLYING, S_WARNING_LEVEL_OUT)
        self.is_tumbled = tumbled
        self.can_fly()

    def _post_transition(self, old: int, new: int, tick: int) -> None:
        if new == S_READY:
            self.latest_arming_tick = tick
        if new == S_LANDED:
            self.latest_landing_tick = tick
        if new == S_CRASHED:
            self.request_crash_recovery(False)
        if new not in (S_ARMING, S_READY, S_FLYING, S_WARNING_LEVEL_OUT, S_LANDED):
            self.armed = False
        if self.auto_arm and new == S_PREFLIGHT_PASSED:
            self.request_arming(True)

    def _tumbled(self, tick: int, acc) -> bool:
        ax, ay, az = acc
        if abs(ax) < 0.1 and abs(ay) < 0.1 and abs(az) < 0.1:      # free fall is fine
            self.initial_tumble_tick = 0
        if az < TUMBLE_TILT_ACCZ:
            if self.initial_tumble_tick == 0:
                self.initial_tumble_tick = tick
            elapsed = tick - self.initial_tumble_tick
            if az < TUMBLE_UPSIDE_DOWN_ACCZ and elapsed > TUMBLE_UPSIDE_DOWN_MS:
                return True
            return elapsed > TUMBLE_TILT_MS
        self.initial_tumble_tick = 0
        return False

    def override(self, setpoint, lib, ffi, null_bytes: bytes) -> None:
        """supervisorOverrideSetpoint."""
        if self.state in (S_ARMING, S_READY, S_LANDED, S_FLYING):
            return
        if self.state == S_WARNING_LEVEL_OUT:
            m = setpoint.mode
            m.x = m.y = lib.modeDisable
            m.roll = m.pitch = lib.modeAbs
            m.yaw = lib.modeVelocity
            setpoint.attitude.roll = 0.0
            setpoint.attitude.pitch = 0.0
            setpoint.attitudeRate.yaw = 0.0
            return
        ffi.memmove(setpoint, null_bytes, len(null_bytes))
