"""The Crazyflie high-level commander (CRTP port 8) as the simulated Crazyflie runs it.

Our own implementation of what the firmware's ``crtp_commander_high_level.c``, ``planner.c``
and ``pptraj.c`` do, read from the firmware 2026.08 sources (no code taken from them):

* trajectories are piecewise 4-D polynomials (x, y, z, yaw), 8 coefficients per axis in
  ascending powers of the time since the start of the piece, plus the piece's duration: the
  ``struct poly4d`` layout cflib's ``Poly4D.pack()`` writes into the trajectory memory (132
  bytes per piece, 4096 bytes of memory);
* takeoff, land and go_to plan one 7th-degree polynomial per axis from the current position,
  velocity and acceleration (zero jerk) to the goal at rest: the unique septic Hermite
  interpolant of four derivatives at each end, :func:`hermite7`;
* the planner states are the firmware's: idle (after boot, ``stop`` and a finished landing; the
  commander then sends the null setpoint: motors off), flying, landing, disabled; a finished
  trajectory holds its end point at rest;
* the commander is evaluated at 100 Hz (``RATE_HL_COMMANDER``) and fills the setpoint the way
  ``crtpCommanderHighLevelGetSetpoint`` does: x, y, z and yaw ``modeAbs`` with velocity and
  acceleration feed-forward (yaw in degrees).

Not simulated: compressed trajectories and spirals (answered with ENOEXEC), group masks other
than "all" (``hlCommander.groupmask`` is kept and honoured).

:func:`hermite7` and :func:`poly_eval` are also what ``hgdo-fly`` uses to turn its lemniscate
into uploadable pieces, so the two ends of the link share one definition of a piece.
"""
from __future__ import annotations

import errno
import math
import struct
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

PP_SIZE = 8                       # coefficients per axis (7th degree)
POLY4D_FORMAT = "<" + "f" * (4 * PP_SIZE + 1)
POLY4D_SIZE = struct.calcsize(POLY4D_FORMAT)   # 132 bytes
TRAJECTORY_MEMORY_SIZE = 4096
NUM_TRAJECTORY_DEFINITIONS = 31
ALL_GROUPS = 0

# planner states (planner.h)
STATE_IDLE, STATE_FLYING, STATE_LANDING, STATE_DISABLED = 0, 1, 3, 4
STATE_NAMES = {STATE_IDLE: "idle", STATE_FLYING: "flying", STATE_LANDING: "landing",
               STATE_DISABLED: "disabled"}

# commands (first byte of a port-8 packet)
COMMAND_SET_GROUP_MASK = 0
COMMAND_TAKEOFF = 1
COMMAND_LAND = 2
COMMAND_STOP = 3
COMMAND_GO_TO = 4
COMMAND_START_TRAJECTORY = 5
COMMAND_DEFINE_TRAJECTORY = 6
COMMAND_TAKEOFF_2 = 7
COMMAND_LAND_2 = 8
COMMAND_TAKEOFF_WITH_VELOCITY = 9
COMMAND_LAND_WITH_VELOCITY = 10
COMMAND_SPIRAL = 11
COMMAND_GO_TO_2 = 12
COMMAND_START_TRAJECTORY_2 = 13

TRAJECTORY_LOCATION_MEM = 1
TRAJECTORY_TYPE_POLY4D = 0
TRAJECTORY_TYPE_POLY4D_COMPRESSED = 1

FLOAT32_MIN_NORMAL = 1.1754944e-38
MAX_PLAN_DURATION_S = 1e6          # a velocity of 1e-30 m/s would otherwise plan for 1e29 s


def usable_float(value: float) -> bool:
    """Finite and not a float32 denormal: what the SITL plans with (the firmware would plan
    with anything; it answers EINVAL here instead, see hgdo.sitl)."""
    return math.isfinite(value) and (value == 0.0 or abs(value) >= FLOAT32_MIN_NORMAL)


# packed argument layouts after the command byte (little endian, as the firmware's structs)
_LAYOUTS = {
    COMMAND_SET_GROUP_MASK: "<B",
    COMMAND_TAKEOFF: "<Bff",
    COMMAND_LAND: "<Bff",
    COMMAND_STOP: "<B",
    COMMAND_GO_TO: "<BBfffff",
    COMMAND_START_TRAJECTORY: "<BBBBf",
    COMMAND_DEFINE_TRAJECTORY: "<BBBIB",
    COMMAND_TAKEOFF_2: "<Bff?f",
    COMMAND_LAND_2: "<Bff?f",
    COMMAND_TAKEOFF_WITH_VELOCITY: "<Bf?f?f",
    COMMAND_LAND_WITH_VELOCITY: "<Bf?f?f",
    COMMAND_SPIRAL: "<BBBfffff",
    COMMAND_GO_TO_2: "<BBBfffff",
    COMMAND_START_TRAJECTORY_2: "<BBBBBf",
}


# ---- polynomials ----------------------------------------------------------------------------

def hermite7(duration: float, start: Sequence[float], end: Sequence[float]) -> np.ndarray:
    """Coefficients (ascending powers of t) of the 7th-degree polynomial on [0, duration] with
    the given value, 1st, 2nd and 3rd derivative at both ends (``start``/``end`` = (p, v, a, j)).

    Four conditions at each end fix the eight coefficients: c0..c3 come from the start
    directly (c_k = d_k / k!), c4..c7 from the 4x4 system of the end conditions."""
    if not duration > 0.0:
        raise ValueError(f"duration: must be > 0 [s], got {duration}")
    s = [float(v) for v in start]
    e = [float(v) for v in end]
    c = np.zeros(PP_SIZE)
    c[0], c[1], c[2], c[3] = s[0], s[1], s[2] / 2.0, s[3] / 6.0
    t = float(duration)
    a = np.zeros((4, 4))
    b = np.zeros(4)
    for k in range(4):          # k-th derivative at t
        known = 0.0
        for i in range(k, 4):
            known += c[i] * math.factorial(i) / math.factorial(i - k) * t ** (i - k)
        b[k] = e[k] - known
        for j, i in enumerate(range(4, 8)):
            a[k, j] = math.factorial(i) / math.factorial(i - k) * t ** (i - k)
    c[4:] = np.linalg.solve(a, b)
    return c


def poly_eval(coeffs: Sequence[float], t: float, derivative: int = 0) -> float:
    """Value (or derivative) at t of a polynomial given in ascending powers."""
    total = 0.0
    for i in range(len(coeffs) - 1, derivative - 1, -1):
        factor = 1.0
        for m in range(derivative):
            factor *= i - m
        total = total * t + factor * coeffs[i]
    return total


def normalize_radians(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def shortest_signed_angle(start: float, goal: float) -> float:
    return normalize_radians(goal - start)


@dataclass
class Piece:
    """One ``struct poly4d``: coefficients[axis][power] for x, y, z, yaw; duration [s]."""

    coeffs: np.ndarray
    duration: float

    def pack(self) -> bytes:
        values = [float(v) for v in np.asarray(self.coeffs, dtype=np.float64).reshape(-1)]
        return struct.pack(POLY4D_FORMAT, *values, float(self.duration))

    @staticmethod
    def unpack(raw: bytes) -> "Piece":
        values = struct.unpack(POLY4D_FORMAT, raw)
        return Piece(np.array(values[:4 * PP_SIZE], dtype=np.float64).reshape(4, PP_SIZE),
                     float(values[-1]))


@dataclass
class TrajEval:
    """What the planner gives the commander at one instant."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: float
    yaw_rate: float = 0.0

    @staticmethod
    def at_rest(pos, yaw: float) -> "TrajEval":
        return TrajEval(np.array(pos, dtype=np.float64), np.zeros(3), np.zeros(3), float(yaw))


def _eval_piece(piece: Piece, t: float, timescale: float = 1.0) -> TrajEval:
    """Evaluate one piece at t (seconds into the stretched piece)."""
    tau = t / timescale
    c = piece.coeffs
    pos = np.array([poly_eval(c[i], tau) for i in range(3)])
    vel = np.array([poly_eval(c[i], tau, 1) for i in range(3)]) / timescale
    acc = np.array([poly_eval(c[i], tau, 2) for i in range(3)]) / timescale ** 2
    yaw = poly_eval(c[3], tau)
    yaw_rate = poly_eval(c[3], tau, 1) / timescale
    return TrajEval(pos, vel, acc, yaw, yaw_rate)


@dataclass
class Trajectory:
    """A piecewise trajectory being flown: its pieces, start time, time scale and the shift
    applied for relative starts (``struct piecewise_traj``)."""

    pieces: List[Piece]
    t_begin: float = 0.0
    timescale: float = 1.0
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shift_yaw: float = 0.0
    reversed: bool = False

    def total_duration(self) -> float:
        return sum(p.duration for p in self.pieces) * self.timescale

    def is_finished(self, t: float) -> bool:
        return (t - self.t_begin) >= self.total_duration()

    def _transform(self, ev: TrajEval) -> TrajEval:
        rot = normalize_radians(self.shift_yaw)
        c, s = math.cos(rot), math.sin(rot)
        r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return TrajEval(r @ ev.pos + self.shift, r @ ev.vel, r @ ev.acc, ev.yaw + rot,
                        ev.yaw_rate)

    def eval(self, t: float) -> TrajEval:
        t = t - self.t_begin
        if self.reversed:
            t = self.total_duration() - t
            ev = self._eval_forward(t, clamp_start=True)
            return TrajEval(ev.pos, -ev.vel, ev.acc, ev.yaw, -ev.yaw_rate)
        return self._eval_forward(t)

    def _eval_forward(self, t: float, clamp_start: bool = False) -> TrajEval:
        if clamp_start and t <= 0.0:
            ev = _eval_piece(self.pieces[0], 0.0, self.timescale)
            return self._transform(TrajEval(ev.pos, np.zeros(3), np.zeros(3), ev.yaw))
        for piece in self.pieces:
            length = piece.duration * self.timescale
            if t <= length:
                return self._transform(_eval_piece(piece, max(t, 0.0), self.timescale))
            t -= length
        last = self.pieces[-1]
        ev = _eval_piece(last, last.duration * self.timescale, self.timescale)
        return self._transform(TrajEval(ev.pos, np.zeros(3), np.zeros(3), ev.yaw))


def plan_7th_order(duration: float, p0, yaw0: float, v0, yaw_rate0: float, a0,
                   p1, yaw1: float, v1, yaw_rate1: float, a1) -> Trajectory:
    """One piece from (p0, v0, a0, jerk 0) to (p1, v1, a1, jerk 0) over ``duration``: what the
    firmware's takeoff, land and go_to plan."""
    coeffs = np.zeros((4, PP_SIZE))
    for i in range(3):
        coeffs[i] = hermite7(duration, (p0[i], v0[i], a0[i], 0.0), (p1[i], v1[i], a1[i], 0.0))
    coeffs[3] = hermite7(duration, (yaw0, yaw_rate0, 0.0, 0.0), (yaw1, yaw_rate1, 0.0, 0.0))
    return Trajectory([Piece(coeffs, float(duration))])


class Planner:
    """planner.c's state machine (idle, flying, landing, disabled)."""

    def __init__(self):
        self.state = STATE_IDLE
        self.trajectory: Optional[Trajectory] = None

    def stop(self):
        self.state = STATE_IDLE

    def disable(self):
        self.state = STATE_DISABLED

    def is_stopped(self) -> bool:
        return self.state == STATE_IDLE

    def is_disabled(self) -> bool:
        return self.state == STATE_DISABLED

    def is_finished(self, t: float) -> bool:
        return self.trajectory is None or self.trajectory.is_finished(t)

    def current_goal(self, t: float) -> Optional[TrajEval]:
        if self.state == STATE_LANDING and self.is_finished(t):
            self.state = STATE_IDLE
            return self.trajectory.eval(t)      # the last evaluation, as the firmware's
        if self.state in (STATE_FLYING, STATE_LANDING):
            return self.trajectory.eval(t)
        return None

    def _takeoff_or_landing(self, pos, yaw, height, hover_yaw, duration, t):
        goal = np.array(pos, dtype=np.float64)
        goal[2] = height
        yaw = normalize_radians(yaw)
        goal_yaw = yaw + shortest_signed_angle(yaw, normalize_radians(hover_yaw))
        traj = plan_7th_order(duration, pos, yaw, (0, 0, 0), 0.0, (0, 0, 0),
                              goal, goal_yaw, (0, 0, 0), 0.0, (0, 0, 0))
        traj.t_begin = t
        self.trajectory = traj

    def takeoff(self, pos, yaw, height, hover_yaw, duration, t) -> int:
        if self.state != STATE_IDLE:
            return 1
        self._takeoff_or_landing(pos, yaw, height, hover_yaw, duration, t)
        self.state = STATE_FLYING
        return 0

    def land(self, pos, yaw, height, hover_yaw, duration, t) -> int:
        if self.state == STATE_LANDING:
            return 1
        self._takeoff_or_landing(pos, yaw, height, hover_yaw, duration, t)
        self.state = STATE_LANDING
        return 0

    def go_to_from(self, ev: TrajEval, relative: bool, linear: bool, goal, goal_yaw,
                   duration, t) -> int:
        goal = np.array(goal, dtype=np.float64)
        if relative:
            goal = goal + ev.pos
            goal_yaw += ev.yaw
        yaw = normalize_radians(ev.yaw)
        delta = shortest_signed_angle(yaw, normalize_radians(goal_yaw))
        if linear:
            vel = (goal - ev.pos) / duration
            rate = delta / duration
            traj = plan_7th_order(duration, ev.pos, yaw, vel, rate, (0, 0, 0),
                                  goal, yaw + delta, vel, rate, (0, 0, 0))
        else:
            traj = plan_7th_order(duration, ev.pos, yaw, ev.vel, ev.yaw_rate, ev.acc,
                                  goal, yaw + delta, (0, 0, 0), 0.0, (0, 0, 0))
        traj.t_begin = t
        self.trajectory = traj
        self.state = STATE_FLYING
        return 0

    def start_trajectory(self, traj: Trajectory, relative_position: bool, relative_yaw: bool,
                         start_from, start_yaw: float) -> int:
        traj.shift = np.zeros(3)
        traj.shift_yaw = 0.0
        if relative_position:
            init = traj.eval(traj.t_begin)
            traj.shift = np.array(start_from, dtype=np.float64) - init.pos
            if relative_yaw:
                traj.shift_yaw = shortest_signed_angle(normalize_radians(init.yaw),
                                                       normalize_radians(start_yaw))
        self.trajectory = traj
        self.state = STATE_FLYING
        return 0


class HighLevelCommander:
    """Port 8 of the simulated Crazyflie: packet decoding, the trajectory memory, the planner
    and the setpoint it produces. ``t`` is the vehicle's clock in seconds."""

    def __init__(self):
        self.planner = Planner()
        self.memory = bytearray(TRAJECTORY_MEMORY_SIZE)
        self.descriptions = [None] * NUM_TRAJECTORY_DEFINITIONS
        self.group_mask = 0           # hlCommander.groupmask
        self.takeoff_velocity = 0.5   # hlCommander.vtoff [m/s]
        self.land_velocity = 0.5      # hlCommander.vland [m/s]
        self.blocked = False
        # last known setpoint (or state, when idle): what new plans start from
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.yaw = 0.0
        self.last_event = ""

    # ---- memory (the TRAJ memory of the memory subsystem) --------------------------------
    def mem_read(self, addr: int, length: int) -> Optional[bytes]:
        if addr < 0 or addr + length > len(self.memory):
            return None
        return bytes(self.memory[addr:addr + length])

    def mem_write(self, addr: int, data: bytes) -> bool:
        if addr < 0 or addr + len(data) > len(self.memory):
            return False
        self.memory[addr:addr + len(data)] = data
        return True

    # ---- state ------------------------------------------------------------------------------
    def tell_state(self, pos, vel, yaw_rad: float):
        self.pos = np.array(pos, dtype=np.float64)
        self.vel = np.array(vel, dtype=np.float64)
        self.yaw = float(yaw_rad)

    def is_in_group(self, mask: int) -> bool:
        return mask == ALL_GROUPS or (mask & self.group_mask) != 0

    def block(self, do_block: bool):
        """crtpCommanderBlock: the supervisor forbids flying; a running plan is stopped."""
        if do_block and not self.blocked:
            if not self.planner.is_disabled() and not self.planner.is_stopped():
                self.planner.stop()
        self.blocked = do_block

    def stop(self):
        self.planner.stop()

    def trajectory_finished(self, t: float) -> bool:
        return self.planner.is_finished(t)

    # ---- the setpoint ------------------------------------------------------------------------
    def get_setpoint(self, setpoint, state_pos, state_vel, state_yaw_deg: float, t: float,
                     modes) -> bool:
        """crtpCommanderHighLevelGetSetpoint at one 100 Hz tick. ``setpoint`` is a cffi
        ``setpoint_t`` the caller has cleared; ``modes`` = (modeDisable, modeAbs). Returns
        True when the commander has a setpoint (the null setpoint when idle)."""
        mode_disable, mode_abs = modes
        ev = self.planner.current_goal(t)
        if self.planner.is_disabled() or self.planner.is_stopped():
            self.tell_state(state_pos, state_vel, math.radians(state_yaw_deg))
            return self.planner.is_stopped()          # idle: the (cleared) null setpoint
        if ev is None:                                 # not disabled or stopped: cannot be
            self.planner.disable()
            return False
        sp = setpoint
        sp.position.x, sp.position.y, sp.position.z = (float(v) for v in ev.pos)
        sp.velocity.x, sp.velocity.y, sp.velocity.z = (float(v) for v in ev.vel)
        sp.acceleration.x, sp.acceleration.y, sp.acceleration.z = (float(v) for v in ev.acc)
        sp.attitude.yaw = math.degrees(ev.yaw)
        sp.attitudeRate.yaw = math.degrees(ev.yaw_rate)
        m = sp.mode
        m.x = m.y = m.z = mode_abs
        m.roll = m.pitch = mode_disable
        m.yaw = mode_abs
        m.quat = mode_disable
        self.pos, self.vel, self.yaw = ev.pos.copy(), ev.vel.copy(), ev.yaw
        return True

    # ---- port 8 -----------------------------------------------------------------------------
    def handle(self, data: bytes, t: float) -> Optional[bytes]:
        """One port-8 packet; returns the firmware's answer (command byte, the next two bytes
        of the request, the result code) or None for an empty packet."""
        if len(data) < 1:
            return None
        command = data[0]
        args = bytes(data[1:]).ljust(29, b"\0")     # the firmware reads its packet buffer
        result = self._handle(command, args, t)
        reply = bytearray(bytes(data[:3]).ljust(3, b"\0"))
        reply.append(result & 0xFF)
        return bytes(reply)

    def _args(self, command: int, args: bytes):
        layout = _LAYOUTS[command]
        return struct.unpack(layout, args[:struct.calcsize(layout)])

    def _handle(self, command: int, args: bytes, t: float) -> int:
        if command not in _LAYOUTS:
            return errno.ENOEXEC
        a = self._args(command, args)
        if not all(usable_float(v) for v in a if isinstance(v, float)):
            return errno.EINVAL                          # NaN, Inf or a float32 denormal
        if command == COMMAND_SET_GROUP_MASK:
            self.group_mask = a[0]
            return 0
        if command == COMMAND_STOP:
            if self.is_in_group(a[0]):
                self.planner.stop()
                self.last_event = "stop"
            return 0
        if command == COMMAND_DEFINE_TRAJECTORY:
            traj_id, location, ttype, offset, n_pieces = a
            if traj_id >= NUM_TRAJECTORY_DEFINITIONS:
                return errno.ENOEXEC
            self.descriptions[traj_id] = (location, ttype, offset, n_pieces)
            return 0
        if self.blocked:
            return errno.EBUSY
        if command in (COMMAND_TAKEOFF, COMMAND_TAKEOFF_2, COMMAND_TAKEOFF_WITH_VELOCITY):
            return self._takeoff(command, a, t)
        if command in (COMMAND_LAND, COMMAND_LAND_2, COMMAND_LAND_WITH_VELOCITY):
            return self._land(command, a, t)
        if command in (COMMAND_GO_TO, COMMAND_GO_TO_2):
            return self._go_to(command, a, t)
        if command in (COMMAND_START_TRAJECTORY, COMMAND_START_TRAJECTORY_2):
            return self._start_trajectory(command, a, t)
        return errno.ENOEXEC                             # spiral: not simulated

    def _takeoff(self, command, a, t) -> int:
        if command == COMMAND_TAKEOFF:
            mask, height, duration = a
            hover_yaw = 0.0
        elif command == COMMAND_TAKEOFF_2:
            mask, height, yaw, use_current, duration = a
            hover_yaw = self.yaw if use_current else yaw
        else:
            mask, height, relative, yaw, use_current, velocity = a
            hover_yaw = self.yaw if use_current else yaw
            if relative:
                height += self.pos[2]
            velocity = velocity if velocity > 0 else self.takeoff_velocity
            duration = abs(height - self.pos[2]) / velocity
            if not duration <= MAX_PLAN_DURATION_S:
                return errno.EINVAL
        if not self.is_in_group(mask):
            return 0
        if not (math.isfinite(height) and math.isfinite(duration) and duration > 0):
            return errno.EINVAL
        result = self.planner.takeoff(self.pos, self.yaw, height, hover_yaw, duration, t)
        if result == 0:
            shown = round(height, 2) or 0.0             # no "-0.00"
            self.last_event = f"takeoff to {shown:.2f} m in {duration:.1f} s"
        return result

    def _land(self, command, a, t) -> int:
        if command == COMMAND_LAND:
            mask, height, duration = a
            hover_yaw = 0.0
        elif command == COMMAND_LAND_2:
            mask, height, yaw, use_current, duration = a
            hover_yaw = self.yaw if use_current else yaw
        else:
            mask, height, relative, yaw, use_current, velocity = a
            hover_yaw = self.yaw if use_current else yaw
            if relative:
                height = self.pos[2] - height
            velocity = velocity if velocity > 0 else self.land_velocity
            duration = abs(height - self.pos[2]) / velocity
            if not duration <= MAX_PLAN_DURATION_S:
                return errno.EINVAL
        if not self.is_in_group(mask):
            return 0
        if not (math.isfinite(height) and math.isfinite(duration) and duration > 0):
            return errno.EINVAL
        result = self.planner.land(self.pos, self.yaw, height, hover_yaw, duration, t)
        if result == 0:
            shown = round(height, 2) or 0.0
            self.last_event = f"land to {shown:.2f} m in {duration:.1f} s"
        return result

    def _go_to(self, command, a, t) -> int:
        if command == COMMAND_GO_TO:
            mask, relative, x, y, z, yaw, duration = a
            linear = False
        else:
            mask, relative, linear, x, y, z, yaw, duration = a
        if not self.is_in_group(mask):
            return 0
        if not (all(math.isfinite(v) for v in (x, y, z, yaw, duration)) and duration > 0):
            return errno.EINVAL
        if self.planner.is_disabled() or self.planner.is_stopped():
            ev = TrajEval(self.pos.copy(), self.vel.copy(), np.zeros(3), self.yaw)
        else:
            ev = self.planner.current_goal(t) or TrajEval.at_rest(self.pos, self.yaw)
        self.last_event = f"go_to ({x:.2f}, {y:.2f}, {z:.2f}) in {duration:.1f} s"
        return self.planner.go_to_from(ev, bool(relative), bool(linear), (x, y, z), yaw,
                                       duration, t)

    def _start_trajectory(self, command, a, t) -> int:
        if command == COMMAND_START_TRAJECTORY:
            mask, relative_pos, reversed_, traj_id, timescale = a
            relative_yaw = False
        else:
            mask, relative_pos, relative_yaw, reversed_, traj_id, timescale = a
        if not self.is_in_group(mask) or traj_id >= NUM_TRAJECTORY_DEFINITIONS:
            return 0
        desc = self.descriptions[traj_id]
        if desc is None or desc[0] != TRAJECTORY_LOCATION_MEM:
            return 0                                     # the firmware ignores it silently
        location, ttype, offset, n_pieces = desc
        if ttype != TRAJECTORY_TYPE_POLY4D:
            return errno.ENOEXEC                         # compressed: not simulated
        if n_pieces < 1 or offset + n_pieces * POLY4D_SIZE > len(self.memory):
            return errno.EINVAL
        if not (math.isfinite(timescale) and timescale > 0):
            return errno.EINVAL
        pieces = [Piece.unpack(bytes(self.memory[offset + i * POLY4D_SIZE:
                                                 offset + (i + 1) * POLY4D_SIZE]))
                  for i in range(n_pieces)]
        if not all(p.duration > 0 and np.all(np.isfinite(p.coeffs)) for p in pieces):
            return errno.EINVAL
        traj = Trajectory(pieces, t_begin=t, timescale=float(timescale),
                          reversed=bool(reversed_))
        self.last_event = (f"trajectory {traj_id}: {n_pieces} pieces, "
                           f"{traj.total_duration():.1f} s")
        return self.planner.start_trajectory(traj, bool(relative_pos), bool(relative_yaw),
                                             self.pos, self.yaw)


__all__ = ["HighLevelCommander", "Planner", "Trajectory", "Piece", "TrajEval", "hermite7",
           "poly_eval", "plan_7th_order", "POLY4D_SIZE", "TRAJECTORY_MEMORY_SIZE"]
