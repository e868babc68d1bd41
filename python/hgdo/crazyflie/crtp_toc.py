"""Parameter and log tables of the simulated Crazyflie: what the firmware's param and log TOCs
hold, with the firmware's type codes (param.h, log.h) and wire packing.

A :class:`Toc` is an ordered list of groups of :class:`Variable` s, numbered in order as the
firmware numbers its linker-ordered tables (TOC v2: 16-bit ids). Each variable reads and writes
its value through callables, so the same table serves plain Python values (the stock firmware
variables the SITL imitates) and the adapter's real ``hgdo`` groups (read through
``hgdo.firmware.FirmwareController``).

The CRC in the TOC info answer is our own CRC-32 over the type and name of every entry in
order: any change of the table changes it, which is all a client's TOC cache needs (the
firmware's chained CRC is not reproduced, so a firmware TOC and a SITL TOC never share a cache
entry).
"""
from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

# param.h: low nibble type, flags in the upper bits of the byte, extended type in bits 8..15
PARAM_EXTENDED = 1 << 4
PARAM_CORE = 1 << 5
PARAM_RONLY = 1 << 6
PARAM_PERSISTENT = 1 << 8
PARAM_TYPES = {  # code: (C type, struct format)
    0x08: ("uint8_t", "B"), 0x09: ("uint16_t", "H"), 0x0A: ("uint32_t", "I"),
    0x00: ("int8_t", "b"), 0x01: ("int16_t", "h"), 0x02: ("int32_t", "i"),
    0x06: ("float", "f"),
}
PARAM_UINT8, PARAM_UINT16, PARAM_UINT32 = 0x08, 0x09, 0x0A
PARAM_INT8, PARAM_INT16, PARAM_INT32 = 0x00, 0x01, 0x02
PARAM_FLOAT = 0x06

# log.h
LOG_TYPES = {  # code: (C type, struct format)
    1: ("uint8_t", "B"), 2: ("uint16_t", "H"), 3: ("uint32_t", "I"), 4: ("int8_t", "b"),
    5: ("int16_t", "h"), 6: ("int32_t", "i"), 7: ("float", "f"), 8: ("FP16", "e"),
}
LOG_UINT8, LOG_UINT16, LOG_UINT32, LOG_INT8, LOG_INT16, LOG_INT32, LOG_FLOAT, LOG_FP16 = \
    1, 2, 3, 4, 5, 6, 7, 8
LOG_FLOAT_TYPES = (LOG_FLOAT, LOG_FP16)


def type_size(fmt: str) -> int:
    return struct.calcsize("<" + fmt)


def _is_int_format(fmt: str) -> bool:
    return fmt not in ("f", "e", "d")


@dataclass
class Variable:
    """One TOC entry: ``group.name``, its full type word (for params including the flags and
    the extended type), and accessors for its value as a Python number."""

    group: str
    name: str
    type: int
    get: Callable[[], float]
    set: Optional[Callable[[float], None]] = None
    default: Optional[float] = None    # the value the firmware reports as the default

    @property
    def full_name(self) -> str:
        return f"{self.group}.{self.name}"


class Cell:
    """A plain value holder for the stock variables the SITL imitates; stores what a C
    variable of that type would hold (integers wrapped to the width, floats to float32)."""

    def __init__(self, fmt: str, value=0):
        self.fmt = fmt
        self.value = 0
        self.store(value)

    def store(self, value) -> None:
        if _is_int_format(self.fmt):
            size = type_size(self.fmt)
            raw = (int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")
            self.value = struct.unpack("<" + self.fmt, raw)[0]
        else:
            self.value = struct.unpack("<f", struct.pack("<f", float(value)))[0]

    def load(self):
        return self.value


@dataclass
class Group:
    name: str
    variables: List[Variable] = field(default_factory=list)


class Toc:
    """An ordered table of groups; ids count the variables in order (TOC v2)."""

    def __init__(self, kind: str):
        if kind not in ("param", "log"):
            raise ValueError(f"kind: 'param' or 'log', got {kind!r}")
        self.kind = kind
        self.groups: List[Group] = []
        self._by_id: List[Variable] = []
        self._by_name: Dict[str, int] = {}
        self._crc: Optional[int] = None

    # ---- building ------------------------------------------------------------------------
    def group(self, name: str) -> Group:
        for g in self.groups:
            if g.name == name:
                return g
        g = Group(name)
        self.groups.append(g)
        return g

    def add(self, group: str, name: str, type_word: int, get, set=None, default=None) -> Variable:
        if len(group) + len(name) + 2 > 26:
            raise ValueError(f"{group}.{name}: longer than the firmware's 26-byte limit")
        full = f"{group}.{name}"
        if full in self._by_name:
            raise ValueError(f"{full}: already in the {self.kind} TOC")
        var = Variable(group, name, type_word, get, set, default)
        self.group(group).variables.append(var)
        self._renumber()
        return var

    def add_cell(self, group: str, name: str, type_word: int, value=0, writable=True,
                 on_write=None) -> Cell:
        """A stock variable backed by a :class:`Cell`; ``on_write(value)`` runs after a write
        (the firmware's param callback)."""
        table = PARAM_TYPES if self.kind == "param" else LOG_TYPES
        fmt = table[type_word & 0x0F][1]
        cell = Cell(fmt, value)

        def setter(v, cell=cell):
            cell.store(v)
            if on_write is not None:
                on_write(cell.load())

        self.add(group, name, type_word, cell.load, setter if writable else None,
                 default=cell.load())
        return cell

    def _renumber(self) -> None:
        self._by_id = [v for g in self.groups for v in g.variables]
        self._by_name = {v.full_name: i for i, v in enumerate(self._by_id)}
        self._crc = None

    # ---- queries --------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._by_id)

    def by_id(self, ident: int) -> Optional[Variable]:
        if 0 <= ident < len(self._by_id):
            return self._by_id[ident]
        return None

    def id_of(self, full_name: str) -> Optional[int]:
        return self._by_name.get(full_name)

    def by_name(self, full_name: str) -> Optional[Variable]:
        ident = self._by_name.get(full_name)
        return None if ident is None else self._by_id[ident]

    def crc(self) -> int:
        if self._crc is None:
            crc = 0
            for v in self._by_id:
                crc = zlib.crc32(struct.pack("<H", v.type & 0xFFFF) + v.full_name.encode(), crc)
            self._crc = crc & 0xFFFFFFFF
        return self._crc

    # ---- wire formats ---------------------------------------------------------------------
    def toc_type_byte(self, var: Variable) -> int:
        """The type byte of a TOC item answer: params carry their flags (and the extended
        bit when an extended type exists), logs only the type code."""
        if self.kind == "log":
            return var.type & 0x0F
        if var.type > 0xFF:
            return (var.type | PARAM_EXTENDED) & 0xFF
        return var.type & 0xFF

    def item_payload(self, var: Variable) -> bytes:
        return (bytes([self.toc_type_byte(var)]) + var.group.encode() + b"\0"
                + var.name.encode() + b"\0")

    def value_format(self, var: Variable) -> str:
        table = PARAM_TYPES if self.kind == "param" else LOG_TYPES
        return table[var.type & 0x0F][1]

    def pack_value(self, var: Variable) -> bytes:
        """The variable's current value in its own type (param reads)."""
        fmt = self.value_format(var)
        return pack_as(fmt, var.get())

    def unpack_value(self, var: Variable, raw: bytes):
        fmt = self.value_format(var)
        return struct.unpack("<" + fmt, raw[:type_size(fmt)])[0]


def pack_as(fmt: str, value) -> bytes:
    """``value`` stored into a C variable of type ``fmt`` (what memcpy of that variable gives):
    integers keep their low bytes, floats become float32 (half for 'e')."""
    if _is_int_format(fmt):
        size = type_size(fmt)
        return (int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")
    if fmt == "e":
        v = float(value)
        try:
            return struct.pack("<e", v)
        except OverflowError:
            return struct.pack("<e", math.copysign(math.inf, v))
    return struct.pack("<f", float(value))


def log_convert(value, storage_code: int, fetch_code: int) -> bytes:
    """One log variable's bytes in the requested fetch type, converted as logRunBlock does:
    integer storage read as an int, float storage as a float; a float fetch takes the float
    (or the int as float), an integer fetch takes the value truncated toward zero."""
    fetch_fmt = LOG_TYPES[fetch_code][1]
    if storage_code in LOG_FLOAT_TYPES:
        valuef = float(value)
        if fetch_code in LOG_FLOAT_TYPES:
            return pack_as(fetch_fmt, valuef)
        if not math.isfinite(valuef):
            valuei = 0                      # undefined in C; any fixed value will do
        else:
            valuei = max(-2**31, min(2**31 - 1, int(valuef)))
        return pack_as(fetch_fmt, valuei)
    valuei = int(value)
    if fetch_code in LOG_FLOAT_TYPES:
        return pack_as(fetch_fmt, float(valuei))
    return pack_as(fetch_fmt, valuei)


__all__ = ["Toc", "Variable", "Cell", "pack_as", "log_convert", "PARAM_TYPES", "LOG_TYPES"]
