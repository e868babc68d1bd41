"""The memory (port 4), high-level commander (port 8), generic commander (port 7), legacy RPYT
setpoint (port 3) and supervisor (port 9) services of the simulated Crazyflie. A mixin of
``Sitl`` (``server``)."""
from __future__ import annotations

import errno
import math
import struct
from typing import Tuple


from .. import crtp_planner

from .constants import (PORT_MEM, PORT_SETPOINT_HL, PORT_SUPERVISOR, PRIORITY_CRTP, RPYT_MAX_THRUST,
                        RPYT_MIN_THRUST)


class CommanderService:
    """Ports 3, 4, 7, 8 and 9 of ``Sitl``."""
    def _port_mem(self, channel: int, data: bytes) -> None:
        hl = self.vehicle.hl
        if channel == 0:
            if not data:
                return self.drop()
            if data[0] == 1:
                self.send(PORT_MEM, 0, bytes([1, 1]))
            elif data[0] == 2:
                mem_id = data[1] if len(data) > 1 else 0
                if mem_id == 0:
                    self.send(PORT_MEM, 0, bytes([2, 0, 0x12])
                              + struct.pack("<I", crtp_planner.TRAJECTORY_MEMORY_SIZE)
                              + bytes(8))
                else:
                    self.send(PORT_MEM, 0, bytes([2, mem_id]))   # the firmware would assert
            return
        if len(data) < 5:
            return self.drop()
        mem_id = data[0]
        addr = struct.unpack("<I", data[1:5])[0]
        if channel == 1:
            if len(data) < 6:
                return self.drop()
            length = data[5]
            chunk = hl.mem_read(addr, length) if mem_id == 0 and length <= 24 else None
            if chunk is None:
                self.send(PORT_MEM, 1, data[0:5] + bytes([errno.EIO]))
            else:
                self.send(PORT_MEM, 1, data[0:5] + b"\0" + chunk)
        elif channel == 2:
            ok = mem_id == 0 and hl.mem_write(addr, data[5:])
            self.send(PORT_MEM, 2, data[0:5] + bytes([0 if ok else errno.EIO]))

    # ---- port 8: high-level commander ----------------------------------------------------
    def _port_hl(self, channel: int, data: bytes) -> None:
        try:
            reply = self.vehicle.hl.handle(data, self.vehicle.tick / 1000.0)
        except Exception as exc:        # a bug of ours: say so, and answer (EIO), never hang
            self.stats["errors"] += 1
            self.emit(f"error handling high-level command {data.hex()}: {exc!r}")
            reply = bytes(data[:3]).ljust(3, b"\0") + bytes([errno.EIO])
        if reply is None:
            return self.drop()
        self.send(PORT_SETPOINT_HL, channel, reply)
        if self.vehicle.hl.last_event:
            self.emit(f"hl: {self.vehicle.hl.last_event}")
            self.vehicle.hl.last_event = ""

    # ---- ports 7 and 3: streamed setpoints --------------------------------------------------
    def _port_generic(self, channel: int, data: bytes) -> None:
        v = self.vehicle
        if not data:
            return self.drop()
        if channel == 1:
            if data[0] == 0:                            # notify setpoint stop
                if len(data) != 5:
                    return self.drop()
                v.relax_priority()
            return
        if channel != 0:
            return
        sp = v.ffi.new("setpoint_t *")
        lib = v.lib
        kind, body = data[0], data[1:]
        m = sp.mode

        def floats(n):
            if len(body) != 4 * n:
                return None
            return struct.unpack("<" + "f" * n, body)

        if kind in (1, 8):                              # velocity world (1: legacy)
            vals = floats(4)
            if vals is None:
                return self.drop()
            m.x = m.y = m.z = lib.modeVelocity
            sp.velocity.x, sp.velocity.y, sp.velocity.z = vals[:3]
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = -vals[3] if kind == 1 else vals[3]
        elif kind in (2, 9):                            # z distance
            vals = floats(4)
            if vals is None:
                return self.drop()
            m.z = lib.modeAbs
            sp.position.z = vals[3]
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = -vals[2] if kind == 2 else vals[2]
            m.roll = m.pitch = lib.modeAbs
            sp.attitude.roll, sp.attitude.pitch = vals[0], vals[1]
        elif kind in (5, 10):                           # hover (body-frame velocity)
            vals = floats(4)
            if vals is None:
                return self.drop()
            m.z = lib.modeAbs
            sp.position.z = vals[3]
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = -vals[2] if kind == 5 else vals[2]
            m.x = m.y = lib.modeVelocity
            sp.velocity.x, sp.velocity.y = vals[0], vals[1]
            sp.velocity_body = True
        elif kind == 7:                                 # position
            if len(body) < 16:
                return self.drop()
            x, y, z, yaw = struct.unpack("<ffff", body[:16])
            m.x = m.y = m.z = lib.modeAbs
            sp.position.x, sp.position.y, sp.position.z = x, y, z
            m.yaw = lib.modeAbs
            sp.attitude.yaw = yaw
        elif kind == 6:                                 # full state
            if len(body) != 28:
                return self.drop()             # the firmware asserts on the size
            *ints, quat, rr, pr, yr = struct.unpack("<9hI3h", body)
            (sp.position.x, sp.position.y, sp.position.z, sp.velocity.x, sp.velocity.y,
             sp.velocity.z, sp.acceleration.x, sp.acceleration.y,
             sp.acceleration.z) = (i / 1000.0 for i in ints)
            m.x = m.y = m.z = lib.modeAbs
            sp.jerk.x = sp.jerk.y = sp.jerk.z = 0.0
            to_deg = 180.0 / (math.pi * 1000.0)        # milliradians/s -> deg/s
            sp.attitudeRate.roll, sp.attitudeRate.pitch, sp.attitudeRate.yaw = (
                r * to_deg for r in (rr, pr, yr))
            q = sp.attitudeQuaternion
            q.x, q.y, q.z, q.w = decompress_quaternion(quat)
            m.quat = lib.modeAbs
            m.roll = m.pitch = m.yaw = lib.modeDisable
        elif kind == 11:                                # manual
            if len(body) != 15:
                return self.drop()
            roll, pitch, yawrate, thrust, rate = struct.unpack("<fffHB", body)
            if rate:
                m.roll = m.pitch = lib.modeVelocity
                sp.attitudeRate.roll, sp.attitudeRate.pitch = roll, pitch
            else:
                m.roll = m.pitch = lib.modeAbs
                sp.attitude.roll, sp.attitude.pitch = roll, pitch
            m.yaw = lib.modeVelocity
            sp.attitudeRate.yaw = yawrate
            sp.thrust = float(thrust)
        # 0 = stop, and every type not simulated here (CPPM, altitude hold): the (cleared)
        # null setpoint
        v.set_setpoint(sp, PRIORITY_CRTP)

    def _port_rpyt(self, channel: int, data: bytes) -> None:
        v = self.vehicle
        if channel != 0:
            return
        if len(data) != 14:
            return self.drop()
        roll, pitch, yawrate, thrust = struct.unpack("<fffH", data)
        if thrust == 0:
            v.rpyt_thrust_locked = False
        sp = v.ffi.new("setpoint_t *")
        lib = v.lib
        sp.thrust = 0.0 if (v.rpyt_thrust_locked or thrust < RPYT_MIN_THRUST) \
            else float(min(thrust, RPYT_MAX_THRUST))
        m = sp.mode
        m.x = m.y = m.z = lib.modeDisable
        m.roll = m.pitch = lib.modeAbs
        sp.attitude.roll, sp.attitude.pitch = roll, pitch
        m.yaw = lib.modeVelocity
        sp.attitudeRate.yaw = yawrate
        v.set_setpoint(sp, PRIORITY_CRTP)

    # ---- port 9: supervisor ----------------------------------------------------------------
    def _port_supervisor(self, channel: int, data: bytes) -> None:
        v = self.vehicle
        sup = v.supervisor
        if not data:
            return
        cmd = data[0]
        if channel == 0:
            bits = v.supervisor_bitfield()
            if cmd == 0x0C:
                self.send(PORT_SUPERVISOR, 0, bytes([0x80 | cmd]) + struct.pack("<H", bits))
            elif 0x01 <= cmd <= 0x0B:
                self.send(PORT_SUPERVISOR, 0, bytes([0x80 | cmd, (bits >> (cmd - 1)) & 1]))
        elif channel == 1:
            if cmd == 0x03:
                if not sup.emergency_requested:
                    self.emit("supervisor: emergency stop requested")
                sup.emergency_requested = True
            elif cmd == 0x04:
                if sup.watchdog_tick == 0:
                    self.emit("supervisor: emergency-stop watchdog armed (1 s)")
                sup.watchdog_tick = v.tick
            elif cmd == 0x01:
                do_arm = bool(data[1]) if len(data) > 1 else False
                ok = sup.request_arming(do_arm)
                self.emit(f"supervisor: {'arming' if do_arm else 'disarming'} request "
                          f"{'accepted' if ok else 'refused'}")
                self.send(PORT_SUPERVISOR, 1, bytes([0x80 | cmd, int(ok), int(sup.armed)]))
            elif cmd == 0x02:
                ok = sup.request_crash_recovery(True)
                self.send(PORT_SUPERVISOR, 1,
                          bytes([0x80 | cmd, int(ok), int(not sup.crashed)]))

    # ---- the real-time loop ----------------------------------------------------------------


def decompress_quaternion(packed: int) -> Tuple[float, float, float, float]:
    """The full-state setpoint's 32-bit quaternion (x, y, z, w): the index of the largest
    component in the top two bits, then the three others as sign + 9-bit magnitude scaled by
    1/sqrt(2), last component in the lowest bits; the largest is sqrt(1 - the others' squares)
    (sign-folded to be positive)."""
    largest = packed >> 30
    q = [0.0, 0.0, 0.0, 0.0]
    squares = 0.0
    for i in (3, 2, 1, 0):
        if i == largest:
            continue
        magnitude = packed & 0x1FF
        negative = (packed >> 9) & 1
        packed >>= 10
        q[i] = (-1.0 if negative else 1.0) * math.sqrt(0.5) * magnitude / 511.0
        squares += q[i] * q[i]
    q[largest] = math.sqrt(max(0.0, 1.0 - squares))
    return q[0], q[1], q[2], q[3]
