"""Parameter files and writes: YAML/JSON files, --set, the checks before the first
write (table, types, the adapter's own check on the host), write and read back."""
from __future__ import annotations

import argparse
import json
import pathlib
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ...controller.params import OBSERVERS, PRESETS



# ---- parameters --------------------------------------------------------------------------

# enumerations of the hgdo group by name (as hgdo.params names them), and units for listings
ENUMS: Dict[str, Dict[str, int]] = {
    "hgdo.preset": dict(PRESETS),
    "hgdo.observer": dict(OBSERVERS),
    "hgdo.outMode": {"force": 0, "force_torque": 1},
    "hgdo.pos500": {"off": 0, "on": 1},
}
UNITS: Dict[str, str] = {
    "eps1": "s", "eps2": "s", "mu1": "m/s", "mu2": "rad/s", "refWn": "rad/s", "mass": "kg",
    "motorTau": "s", "tiltMax": "deg", "dhat1Max": "m/s^2", "dhat2Max": "rad/s^2",
    "armLength": "m", "thrustMax": "N", "thrustMin": "N", "thrust2Torque": "m", "cfMass": "kg",
    **{f"lam1{a}": "1/s" for a in "xyz"}, **{f"k1{a}": "m/s^2" for a in "xyz"},
    **{f"L1{a}": "1/s" for a in "xyz"}, **{f"lam2{a}": "1/s" for a in "rpy"},
    **{f"k2{a}": "rad/s^2" for a in "rpy"}, **{f"L2{a}": "1/s" for a in "rpy"},
}


def _enum_value(name: str, value):
    """An enumeration given by name or number, as the integer the firmware stores."""
    table = ENUMS[name]
    if isinstance(value, str) and value.strip() in table:
        return table[value.strip()]
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: one of {sorted(table)} or a number, got {value!r}") \
            from None
    if not number.is_integer():
        raise ValueError(f"{name}: one of {sorted(table)} or an integer, got {value!r}")
    return int(number)


def _qualify(name: str) -> str:
    return name if "." in name else f"hgdo.{name}"


def _typed(full: str, value, where: str):
    """A file's or --set's value as a number (enumerations by name), or ValueError."""
    if full in ENUMS:
        try:
            return _enum_value(full, value)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (int, float)):
        return value
    raise ValueError(f"{where}{full}: expected a number, got {value!r}")


def _yaml_loader():
    """PyYAML's safe loader, but with YAML 1.2 floats: ``5e-2`` and ``1e30`` are numbers
    (YAML 1.1, PyYAML's default, reads a float without a dot as a string)."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"""^[-+]?(?:(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)
                       |\.[0-9_]+(?:[eE][-+]?[0-9]+)?)$""", re.X),
        list("-+0123456789."))
    return yaml, Loader


def load_param_file(path: pathlib.Path) -> List[Tuple[str, object]]:
    """Parameter writes from a YAML or JSON mapping: ``group.name: value``, nested
    ``group: {name: value}``, or bare ``name: value`` (group ``hgdo``); enumerations
    (``preset``, ``observer``, ``outMode``, ``pos500``) may be given by name. The preset, if
    any, comes first (writing it reloads every tunable). A malformed file raises ValueError
    naming the file (and the line, for YAML)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
    else:
        try:
            yaml, loader = _yaml_loader()
        except ImportError:
            raise ValueError(f"{path}: reading YAML needs PyYAML (pip install pyyaml), or use "
                             "JSON") from None
        try:
            data = yaml.load(text, Loader=loader)
        except yaml.YAMLError as exc:
            # where the broken construct starts (an unclosed bracket's line) when PyYAML
            # knows it, else where it noticed
            mark = getattr(exc, "context_mark", None) or getattr(exc, "problem_mark", None)
            where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ValueError(f"{where}: not valid YAML ({problem})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of parameter names to values")
    writes: List[Tuple[str, object]] = []

    def add(name, value):
        if isinstance(value, dict):
            for sub, v in value.items():
                add(f"{name}.{sub}", v)
            return
        full = _qualify(str(name))
        writes.append((full, _typed(full, value, f"{path}: ")))

    for key, value in data.items():
        add(key, value)
    return sorted(writes, key=lambda w: w[0] != "hgdo.preset")


def parse_set(text: str) -> Tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    name = _qualify(name.strip())
    value = value.strip()
    if name in ENUMS:
        try:
            return name, _enum_value(name, value)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: expected a number, got {value!r}") from None
    return name, (int(number) if number.is_integer() and "." not in value
                  and "e" not in value.lower() and "n" not in value.lower() else number)


def collect_writes(preset: Optional[str], files: Sequence[pathlib.Path],
                   sets: Sequence[Tuple[str, object]]) -> List[Tuple[str, object]]:
    writes: List[Tuple[str, object]] = []
    if preset is not None:
        writes.append(("hgdo.preset", PRESETS[preset]))
    for path in files:
        writes.extend(load_param_file(path))
    writes.extend(sets)
    return sorted(writes, key=lambda w: w[0] != "hgdo.preset")


def check_writes(link, writes: Sequence[Tuple[str, object]]) -> List[Tuple[str, object]]:
    """Everything about the writes that can be checked before one is made, so that they are
    written all or not at all: each name in the Crazyflie's table and writable, each value of
    its type, and the whole sequence, started from the vehicle's current hgdo values, accepted
    by the adapter and the core's own parameter check (hgdo_params_check) run here on the host
    build of the same adapter. Returns the writes as typed values; raises ParamError."""
    from ..link import ParamError, check_value
    typed = []
    for name, value in writes:
        info = link.param_info(name)                 # ParamError if not in the table
        if info["read_only"]:
            raise ParamError(name, "read-only")
        typed.append((name, check_value(info["type"], value, name)))
    hgdo_writes = [(n, v) for n, v in typed if n.startswith("hgdo.")]
    if hgdo_writes:
        current = {n: link.read_param(n) for n in link.param_names("hgdo")}
        host_check(current, hgdo_writes)
    return typed


def host_check(current: Dict[str, str], writes: Sequence[Tuple[str, object]]) -> None:
    """Replay ``writes`` on the host build of the adapter, loaded with the vehicle's
    ``current`` values, one controller step after each as on the vehicle; the first write the
    adapter rejects (hgdo.nRejPar counts up, or the value does not stay) raises ParamError."""
    from .. import firmware
    from ..link import ParamError, same_value
    fc = firmware.FirmwareController(preset=None)
    tick = [1]

    def write(name, value):
        fc.set_param(name, value)
        fc.step(tick[0])
        tick[0] += 1

    def number(name, text):
        return float(text) if fc.param_info(name)["type"] == "float" else int(float(text))

    # the vehicle's state: its preset (a write reloads every tunable), then its tunables
    # copied in without notifying and applied together, as they stand on the vehicle
    if "hgdo.preset" in current:
        write("hgdo.preset", number("hgdo.preset", current["hgdo.preset"]))
    tunables = [n for n in current if n != "hgdo.preset" and n in fc.param_names()
                and not fc.param_info(n)["read_only"]]   # read-only: const on the vehicle
    for name in tunables:
        _, entry = fc._param_entry(name)
        ctype = "float" if fc.param_info(name)["type"] == "float" else \
            firmware.PARAM_TYPES[entry.type & 0x0F][0]
        firmware.ffi.cast(f"{ctype} *", entry.address)[0] = number(name, current[name])
    if tunables:
        write(tunables[0], number(tunables[0], current[tunables[0]]))    # notifies once
    rejected = fc.get_log("hgdo.nRejPar")
    for name, value in writes:
        if name not in fc.param_names():
            continue                                  # a newer firmware's name: TOC-checked
        write(name, value)
        back = fc.get_param(name)
        if fc.get_log("hgdo.nRejPar") != rejected or \
                not same_value(fc.param_info(name)["type"], value, str(back)):
            raise ParamError(name, f"{value} would be rejected by the controller's parameter "
                                   "check (checked on the host before writing anything)")


def format_param(name: str, value: str) -> str:
    """A parameter value as a person reads it: float32 at its shortest, enumerations by name,
    the unit."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    if name in ENUMS:
        names = {v: k for k, v in ENUMS[name].items()}
        return f"{names.get(int(number), '?')} ({int(number)})"
    shown = str(np.float32(number)) if not number.is_integer() else str(int(number))
    unit = UNITS.get(name.split(".", 1)[1] if name.startswith("hgdo.") else "")
    return f"{shown} {unit}" if unit else shown


def write_and_verify(link, name: str, value, settle_s: float = 0.01) -> str:
    """Write one parameter, wait for the echo, give the controller a step to apply (or reject)
    it, read it back and compare (float32 rounding for floats). Returns the value read."""
    from ..link import ParamError, same_value
    info = link.param_info(name)
    link.write_param(name, value)
    time.sleep(settle_s)
    back = link.read_param(name)
    if not same_value(info["type"], value, back):
        if name.startswith("hgdo."):
            raise ParamError(name, f"rejected by the controller: wrote {value}, reads back "
                                   f"{back} (the adapter puts the previous values back and "
                                   "counts it in hgdo.nRejPar)")
        raise ParamError(name, f"wrote {value}, reads back {back}")
    return back


def check_firmware(link) -> None:
    """The firmware must carry our controller: its param and log groups in the TOCs."""
    from ..link import LinkError
    missing = [what for what, groups in (("parameter", link.param_groups()),
                                         ("log", link.log_groups())) if "hgdo" not in groups]
    if missing:
        raise LinkError(
            f"the firmware on {link.uri} does not carry the hgdo controller (no 'hgdo' "
            f"{' or '.join(missing)} group in its tables). Build firmware_patch/ and flash it: "
            "make -C firmware_patch CRAZYFLIE_BASE=/path/to/crazyflie-firmware, then "
            f"cfloader flash firmware_patch/build/cf2.bin stm32-fw -w {link.uri} "
            "(see the README, 'Fly it', 'Flash').")
    for name in ("stabilizer.controller",):
        link.param_info(name)
