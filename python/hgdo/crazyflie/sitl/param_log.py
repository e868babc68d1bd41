"""The parameter (port 2) and logging (port 5) services of the simulated Crazyflie: TOC info and
items, read, write, set by name, persistent store, default values; log blocks v2 and their
data packets. A mixin of ``Sitl`` (``server``), which owns the socket and the vehicle."""
from __future__ import annotations

import errno
import math
import struct
from typing import Callable, List, Optional, Tuple


from ..crtp_toc import (LOG_TYPES, PARAM_CORE, PARAM_EXTENDED, PARAM_PERSISTENT, PARAM_RONLY,
                        log_convert, type_size)

from .constants import CRTP_MAX_DATA, PARAM_NOT_FOUND, PORT_LOG, PORT_PARAM


class LogBlock:
    def __init__(self, block_id: int):
        self.id = block_id
        self.ops: List[Tuple[Callable, int, int]] = []   # (getter, storage type, fetch type)
        self.period_ms = 0
        self.next_tick: Optional[int] = None              # None: stopped
        self.run_once = False

    def length(self) -> int:
        return sum(type_size(LOG_TYPES[fetch][1]) for _, _, fetch in self.ops)


class ParamLogService:
    """Ports 2 and 5 of ``Sitl``."""
    def _port_param(self, channel: int, data: bytes) -> None:
        toc = self.vehicle.param_toc
        if channel == 0:
            if not data:
                return self.drop()
            if data[0] == 3:                            # CMD_GET_INFO_V2
                self.send(PORT_PARAM, 0, struct.pack("<BHI", 3, len(toc), toc.crc()))
            elif data[0] == 2:                          # CMD_GET_ITEM_V2
                if len(data) < 3:
                    return self.drop()
                ident = struct.unpack("<H", data[1:3])[0]
                var = toc.by_id(ident)
                if var is None:
                    self.send(PORT_PARAM, 0, bytes([2]))
                else:
                    self.send(PORT_PARAM, 0, bytes([2]) + data[1:3] + toc.item_payload(var))
            return                                      # v1 commands: not answered
        if channel == 1:                                # read
            if len(data) < 2:
                return self.drop()
            ident = struct.unpack("<H", data[0:2])[0]
            var = toc.by_id(ident)
            if var is None:
                self.send(PORT_PARAM, 1, data[0:2] + bytes([errno.ENOENT]))
            else:
                self.send(PORT_PARAM, 1, data[0:2] + b"\0" + toc.pack_value(var))
            return
        if channel == 2:                                # write
            if len(data) < 2:
                return self.drop()
            ident = struct.unpack("<H", data[0:2])[0]
            var = toc.by_id(ident)
            if var is None:
                self.send(PORT_PARAM, 2, data[0:2] + bytes([PARAM_NOT_FOUND]))
                return
            if var.type & PARAM_RONLY or var.set is None:
                return
            size = type_size(toc.value_format(var))
            if len(data) < 2 + size:
                return self.drop()                      # the firmware would copy stale bytes
            value = toc.unpack_value(var, data[2:2 + size])
            var.set(value)
            self.send(PORT_PARAM, 2, data)
            if self.vehicle.verbose:
                self.emit(f"param {var.full_name} = {value}")
            return
        self._param_misc(data)

    def _param_misc(self, data: bytes) -> None:
        toc = self.vehicle.param_toc
        if not data:
            return self.drop()
        cmd = data[0]
        if cmd == 0:                                    # set by name
            return self._param_set_by_name(data)
        if len(data) < 3:
            return self.drop()
        ident = struct.unpack("<H", data[1:3])[0]
        var = toc.by_id(ident)
        head = data[0:3]
        if cmd in (2, 7):                               # extended type (v1, v2)
            has_ext = var is not None and var.type > 0xFF
            if cmd == 2:
                self.send(PORT_PARAM, 3, head + bytes([(var.type >> 8) if has_ext
                                                       else PARAM_NOT_FOUND]))
            elif has_ext:
                self.send(PORT_PARAM, 3, head + bytes([0, var.type >> 8]))
            else:
                self.send(PORT_PARAM, 3, head + bytes([errno.ENOENT]))
        elif cmd == 3:                                  # persistent store
            ok = var is not None and bool(var.type & PARAM_PERSISTENT)
            if ok:
                self.vehicle.storage["prm/" + var.full_name] = toc.pack_value(var).hex()
                self.vehicle.save_storage()
                self.emit(f"storage: stored {var.full_name}")
            self.send(PORT_PARAM, 3, head + bytes([0 if ok else errno.ENOENT]))
        elif cmd == 4:                                  # persistent get state
            if var is None:
                self.send(PORT_PARAM, 3, head + bytes([PARAM_NOT_FOUND]))
                return
            fmt = toc.value_format(var)
            default = _pack_default(fmt, var.default)
            stored = self.vehicle.storage.get("prm/" + var.full_name)
            if stored is not None and var.type & PARAM_PERSISTENT:
                self.send(PORT_PARAM, 3, head + bytes([1]) + default + bytes.fromhex(stored))
            else:
                self.send(PORT_PARAM, 3, head + bytes([0]) + default)
        elif cmd == 5:                                  # persistent clear
            if var is None:
                self.send(PORT_PARAM, 3, head + bytes([errno.ENOENT]))
                return
            existed = self.vehicle.storage.pop("prm/" + var.full_name, None) is not None
            self.vehicle.save_storage()
            self.send(PORT_PARAM, 3, head + bytes([0 if existed else errno.ENOENT]))
        elif cmd in (6, 8):                             # default value (v1, v2)
            if var is None or var.type & PARAM_RONLY:
                self.send(PORT_PARAM, 3, head + bytes([PARAM_NOT_FOUND if cmd == 6
                                                       else errno.ENOENT]))
                return
            default = _pack_default(toc.value_format(var), var.default)
            self.send(PORT_PARAM, 3, head + (b"" if cmd == 6 else b"\0") + default)

    def _param_set_by_name(self, data: bytes) -> None:
        toc = self.vehicle.param_toc
        if data[:CRTP_MAX_DATA].count(b"\0") < 2:
            return self.drop()
        body = data[1:]
        parts = body.split(b"\0", 2)
        if len(parts) < 3 or len(parts[2]) < 1:
            return self.drop()
        group, name, rest = parts[0], parts[1], parts[2]
        type_byte, raw = rest[0], rest[1:]
        var = toc.by_name(f"{group.decode(errors='replace')}.{name.decode(errors='replace')}")
        if var is None:
            error = errno.ENOENT
        elif type_byte != ((var.type & 0xFF) & ~(PARAM_CORE | PARAM_RONLY | PARAM_EXTENDED)):
            error = errno.EINVAL
        elif var.type & PARAM_RONLY or var.set is None:
            error = errno.EACCES
        else:
            size = type_size(toc.value_format(var))
            if len(raw) < size:
                return self.drop()
            var.set(toc.unpack_value(var, raw[:size]))
            error = 0
        reply = data[:1 + len(group) + 1 + len(name) + 1] + bytes([error])
        self.send(PORT_PARAM, 3, reply)

    # ---- port 5: logging -----------------------------------------------------------------
    def _port_log(self, channel: int, data: bytes) -> None:
        toc = self.vehicle.log_toc
        if channel == 0:
            if not data:
                return self.drop()
            if data[0] == 3:
                self.send(PORT_LOG, 0, struct.pack("<BHIBB", 3, len(toc), toc.crc(), 16, 128))
            elif data[0] == 2:
                if len(data) < 3:
                    return self.drop()
                ident = struct.unpack("<H", data[1:3])[0]
                var = toc.by_id(ident)
                if var is None:
                    self.send(PORT_LOG, 0, bytes([2]))
                else:
                    self.send(PORT_LOG, 0, bytes([2]) + data[1:3] + toc.item_payload(var))
            return
        if channel != 1 or not data:
            return self.drop() if not data else None
        cmd = data[0]
        block_id = data[1] if len(data) > 1 else 0
        if cmd == 2:
            ret = self._log_delete(block_id)
        elif cmd == 3:
            ret = self._log_start(block_id, (data[2] if len(data) > 2 else 0) * 10)
        elif cmd == 4:
            ret = self._log_stop(block_id)
        elif cmd == 5:
            self.log_blocks.clear()
            ret = 0
        elif cmd in (6, 7):
            ret = self._log_create_or_append(cmd == 6, block_id, data[2:])
        elif cmd == 8:
            period = struct.unpack("<H", data[2:4])[0] if len(data) >= 4 else 0
            ret = self._log_start(block_id, period)
        else:
            ret = errno.ENOEXEC
        self.send(PORT_LOG, 1, bytes([cmd, block_id, ret]))

    def _log_create_or_append(self, create: bool, block_id: int, settings: bytes) -> int:
        if create:
            if block_id in self.log_blocks:
                return errno.EEXIST
            if len(self.log_blocks) >= 16:
                return errno.ENOMEM
            self.log_blocks[block_id] = LogBlock(block_id)
        block = self.log_blocks.get(block_id)
        if block is None:
            return errno.ENOENT
        toc = self.vehicle.log_toc
        n = len(settings) // 3
        i = 0
        while i < n:
            log_type, ident = struct.unpack("<BH", settings[3 * i:3 * i + 3])
            fetch = log_type & 0x0F
            if fetch not in LOG_TYPES:
                return errno.EINVAL          # the firmware would read past its type table
            if block.length() + type_size(LOG_TYPES[fetch][1]) > 26:
                return errno.E2BIG
            if sum(len(b.ops) for b in self.log_blocks.values()) >= 128:
                return errno.ENOMEM
            if ident != 0xFFFF:
                var = toc.by_id(ident)
                if var is None:
                    return errno.ENOENT
                block.ops.append((var.get, var.type & 0x0F, fetch))
            else:                            # a raw memory address: the SITL has none; 0
                storage = (log_type >> 4) & 0x0F
                block.ops.append((lambda: 0, storage if storage in LOG_TYPES else fetch, fetch))
                i += 2
            i += 1
        return 0

    def _log_delete(self, block_id: int) -> int:
        return 0 if self.log_blocks.pop(block_id, None) is not None else errno.ENOENT

    def _log_start(self, block_id: int, period_ms: int) -> int:
        block = self.log_blocks.get(block_id)
        if block is None:
            return errno.ENOENT
        if period_ms > 0:
            block.period_ms = period_ms
            block.next_tick = self.vehicle.tick + period_ms
        else:
            block.run_once = True
        return 0

    def _log_stop(self, block_id: int) -> int:
        block = self.log_blocks.get(block_id)
        if block is None:
            return errno.ENOENT
        block.next_tick = None
        return 0

    def _run_log_blocks(self) -> None:
        tick = self.vehicle.tick
        for block in list(self.log_blocks.values()):
            due = block.run_once or (block.next_tick is not None and tick >= block.next_tick)
            if not due:
                continue
            if block.run_once:
                block.run_once = False
            else:
                block.next_tick += block.period_ms
                if block.next_tick <= tick:              # fell behind: skip, as a timer does
                    block.next_tick = tick + block.period_ms
            payload = bytearray([block.id & 0xFF, tick & 0xFF, (tick >> 8) & 0xFF,
                                 (tick >> 16) & 0xFF])
            for getter, storage, fetch in block.ops:
                chunk = log_convert(getter(), storage, fetch)
                if len(payload) + len(chunk) > CRTP_MAX_DATA:
                    break
                payload += chunk
            self.send(PORT_LOG, 2, bytes(payload))

    # ---- port 4: memory ------------------------------------------------------------------


def _pack_default(fmt: str, default) -> bytes:
    from ..crtp_toc import pack_as
    if default is None:
        default = 0
    if fmt in ("f", "e") or not (isinstance(default, float) and math.isnan(default)):
        return pack_as(fmt, default)
    return pack_as(fmt, 0)
