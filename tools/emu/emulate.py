#!/usr/bin/env python3
"""Exact instruction counts of hgdo_step on an emulated Cortex-M4 (tools/emu/README.md).

The image (CMake target ``hgdo_emu.elf`` of the Cortex-M4 build: the core's ``hgdo_m4``
objects with the firmware's flags, newlib-nano libc + libm, ``startup.S``, ``harness.c``,
``link.ld``) runs the step over an input stream under unicorn (Cortex-M4 CPU model, Thumb,
M-class). Counting:

* Unicorn's per-instruction hook misses the instructions of an IT block whose condition
  fails, so instructions are counted per translated block: a block hook adds the number of
  instructions capstone finds in the block's bytes (cached per block). A Cortex-M4 executes a
  failed conditional instruction too (it costs a cycle), so this is the count wanted.
  ``verify_known_loop`` checks the count on a loop of known length with IT blocks.
* A tick is the instructions from the entry of ``hgdo_step`` to the instruction after its
  call site in the harness (found by disassembly), callees included, harness excluded.
* Every executed block is attributed to the function symbol that contains it (a flat
  profile of self instructions), and a block inside a double-precision routine
  (``__aeabi_d*``, ``__*df*``, double libm, ``__ieee754_*``/``__kernel_*`` without the f)
  is reported as soft-float execution.
* Cycles are an *estimate* from the Cortex-M4 TRM's per-instruction timings (``CYCLES``
  below, low/high per class); never a measurement. Memory wait states are not modelled.

``qemu_count`` cross-checks the counts with ``qemu-system-arm -M netduinoplus2`` (the
Cortex-M4 STM32F405 board), semihosting exit, one instruction per translation block and
QEMU's exec log, which logs every executed instruction, IT-skipped ones included.
"""
from __future__ import annotations

import bisect
import dataclasses
import os
import pathlib
import re
import shutil
import struct
import subprocess
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent

FLASH = (0x08000000, 1 << 20)
RAM = (0x20000000, 128 << 10)
SCS = (0xE0000000, 1 << 20)           # System Control Space: CPACR write of the start-up code
STREAM_BASE = 0x60000000              # input stream and outputs (unicorn only)
MAGIC = 0x48474430
MODE_TICKS, MODE_KNOWN_LOOP = 0, 1
MAILBOX_HEAD = struct.Struct("<7I")   # magic, mode, n, first_tick, meas, sp, out addresses
RESULTS = struct.Struct("<iIII4II")   # init_status, failures, stack, loop result, sizes, done

# Double-precision routines: executing any of them means soft-float code ran.
_DOUBLE_LIBM = {
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp",
    "expm1", "exp2", "log", "log1p", "log2", "log10", "pow", "sqrt", "cbrt", "hypot", "fabs",
    "floor", "ceil", "round", "trunc", "fmod", "fmin", "fmax", "copysign", "ldexp", "frexp",
    "modf", "scalbn", "nearbyint", "rint", "lround", "fma", "sincos",
}
# libgcc's soft-float double helpers (__adddf3, __aeabi_dmul, __extendsfdf2, __fixdfsi,
# __floatsidf, ...) and newlib's double internals (__ieee754_sqrt, __kernel_sin, __math_invalid);
# their float versions end in "f" (__math_invalidf, __kernel_sinf).
_SOFT_DOUBLE = re.compile(r"^(__aeabi_d\w+|__aeabi_[iul]+2d|__aeabi_f2d|__\w*df[23]"
                          r"|__fix(uns)?df\w+|__float\w*df|__trunc\w*df\w*|__extend\w*df2"
                          r"|__(ieee754|kernel|math)_\w*[^f])$")


def is_double_routine(name: str) -> bool:
    return name in _DOUBLE_LIBM or bool(_SOFT_DOUBLE.match(name))


# ---- cycle estimate --------------------------------------------------------------------------
# Cortex-M4 Technical Reference Manual (ARM DDI 0439B) Table 3-1 "Cortex-M4 instruction set
# summary" and the FPU's Table 7-1 "FPU instruction set", as (low, high) cycles per
# instruction. P, the pipeline refill of a taken branch, is 1..3 cycles; a load or store that
# follows another pipelines to 1 cycle (the low figure), else 2; LDM/STM/PUSH/POP and
# VLDM/VSTM/VPUSH/VPOP take 1 + N (N registers, a D register counting 2); division 2..12
# (integer), 14 (VDIV, VSQRT). Taken branches get 1 + P, conditional branches not taken 1.
# Not modelled: flash wait states (the STM32F405 runs 5 at 168 MHz; its ART accelerator's
# prefetch and 1 KiB instruction cache hide most of them for straight code, not all after a
# taken branch to a cold line), so the real count can lie above the high figure: the DWT
# counter of the firmware adapter measures it (firmware_patch/README.md).
BRANCH_TAKEN = (2, 4)      # 1 + P
BRANCH_NOT_TAKEN = (1, 1)
CYCLES = {
    "alu": (1, 1), "mul": (1, 1), "mla": (1, 2), "div": (2, 12), "it": (0, 1),
    "load": (1, 2), "store": (1, 2), "vfp1": (1, 1), "vmla": (3, 3), "vdiv": (14, 14),
    "vmov_core": (1, 2), "vmrs": (1, 1), "vldr": (1, 2), "vstr": (1, 2), "nop": (1, 1),
}
_ALU = {"mov", "movs", "movw", "movt", "mvn", "mvns", "add", "adds", "adc", "adcs", "sub",
        "subs", "sbc", "sbcs", "rsb", "rsbs", "and", "ands", "orr", "orrs", "eor", "eors",
        "bic", "bics", "orn", "orns", "lsl", "lsls", "lsr", "lsrs", "asr", "asrs", "ror", "rors",
        "rrx", "cmp", "cmn", "tst", "teq", "ubfx", "sbfx", "bfi", "bfc", "uxtb", "uxth",
        "sxtb", "sxth", "clz", "rev", "rev16", "revsh", "rbit", "addw", "subw", "adr", "neg",
        "negs", "usat", "ssat", "sel", "mrs", "msr", "dsb", "isb", "dmb", "cpsid", "cpsie"}
_COND = ("eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt",
         "gt", "le", "al")


def _strip(mnemonic: str) -> str:
    """Mnemonic without the .w/.n/.f32 suffixes."""
    return mnemonic.split(".")[0]


def _base(mnemonic: str, it_cond: bool) -> str:
    """Mnemonic without a condition suffix (conditions only appear inside IT blocks or on
    branches, so strip them only there or on b<cond>)."""
    m = _strip(mnemonic)
    if (it_cond or m.startswith("b")) and len(m) > 2 and m[-2:] in _COND:
        return m[:-2]
    return m


def _reglist_len(op_str: str) -> int:
    inside = op_str[op_str.find("{") + 1:op_str.find("}")]
    n = 0
    for part in inside.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            n += int(b.strip()[1:]) - int(a.strip()[1:]) + 1
        elif part:
            n += 1
    if inside.strip().startswith("d"):
        n *= 2
    return n


@dataclasses.dataclass
class BlockInfo:
    n: int                      # instructions
    lo: int                     # cycles excluding the final branch's outcome
    hi: int
    func: int                   # index into Image.funcs
    cond_branch: bool           # ends with a conditional branch (taken or not, decided later)
    fallthrough: int            # address after the block
    classes: Dict[str, int]


def classify(insn) -> Tuple[str, Tuple[int, int], bool, bool]:
    """(class, (low, high) cycles, is_branch, is_conditional_branch) of one instruction."""
    m = _strip(insn.mnemonic)
    ops = insn.op_str
    if m.startswith("it"):
        return "it", CYCLES["it"], False, False
    if m in ("cbz", "cbnz"):
        return "branch", (0, 0), True, True
    if m in ("b", "bl", "blx", "bx"):
        return "branch", (0, 0), True, False
    if m.startswith("b") and m[1:] in _COND:
        return "branch", (0, 0), True, True
    if m[:-2] in ("bx", "b", "bl") and m[-2:] in _COND:     # conditional inside an IT block
        return "branch", (0, 0), True, True
    if m in ("tbb", "tbh"):
        return "branch", (1, 1), True, False
    b = _base(insn.mnemonic, True)
    if b in ("pop", "push", "ldm", "ldmia", "ldmdb", "stm", "stmia", "stmdb", "stmdb", "ldmfd",
             "stmfd"):
        n = _reglist_len(ops)
        if b == "pop" and "pc" in ops:
            return "branch", (1 + n, 1 + n), True, False
        return ("load" if b.startswith(("pop", "ldm")) else "store"), (1 + n, 1 + n), False, False
    if b in ("vpush", "vpop", "vldmia", "vldmdb", "vstmia", "vstmdb", "vldm", "vstm"):
        n = _reglist_len(ops)
        return ("vldr" if b.startswith(("vpop", "vld")) else "vstr"), (1 + n, 1 + n), False, False
    if b in ("ldrd", "strd"):
        return ("load" if b == "ldrd" else "store"), (3, 3), False, False
    if b.startswith("ldr") or b.startswith("ldrex"):
        if "pc" in ops.split(",")[0]:
            return "branch", (2, 2), True, False
        return "load", CYCLES["load"], False, False
    if b.startswith("str"):
        return "store", CYCLES["store"], False, False
    if b in ("vldr",):
        return "vldr", CYCLES["vldr"], False, False
    if b in ("vstr",):
        return "vstr", CYCLES["vstr"], False, False
    if b in ("vdiv", "vsqrt"):
        return "vdiv", CYCLES["vdiv"], False, False
    if b in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return "vmla", CYCLES["vmla"], False, False
    if b in ("vmrs", "vmsr"):
        return "vmrs", CYCLES["vmrs"], False, False
    if b == "vmov":
        core = any(r.strip().startswith("r") for r in ops.split(","))
        return ("vmov_core" if core else "vfp1"), CYCLES["vmov_core" if core else "vfp1"], \
            False, False
    if b.startswith("v"):
        return "vfp1", CYCLES["vfp1"], False, False
    if b in ("mul", "muls", "smull", "umull", "smlal", "umlal", "smulbb"):
        return "mul", CYCLES["mul"], False, False
    if b in ("mla", "mls"):
        return "mla", CYCLES["mla"], False, False
    if b in ("udiv", "sdiv"):
        return "div", CYCLES["div"], False, False
    if b in ("nop", "bkpt", "wfi", "yield"):
        return "nop", CYCLES["nop"], False, False
    return "alu", CYCLES["alu"], False, False


# ---- the image -------------------------------------------------------------------------------

@dataclasses.dataclass
class Func:
    name: str
    start: int
    end: int


class Image:
    """An ELF of the emulated image: loadable segments and function symbols."""

    def __init__(self, path: pathlib.Path):
        from elftools.elf.elffile import ELFFile
        self.path = pathlib.Path(path)
        self.segments: List[Tuple[int, bytes]] = []
        self.symbols: Dict[str, Tuple[int, int]] = {}
        funcs = []
        with open(self.path, "rb") as fh:
            elf = ELFFile(fh)
            for seg in elf.iter_segments():
                if seg["p_type"] == "PT_LOAD" and seg["p_filesz"] > 0:
                    self.segments.append((seg["p_paddr"], seg.data()))
            for sym in elf.get_section_by_name(".symtab").iter_symbols():
                if not sym.name or sym.name.startswith("$"):
                    continue
                addr = sym["st_value"]
                if sym["st_info"]["type"] == "STT_FUNC":
                    addr &= ~1
                    funcs.append(Func(sym.name, addr, addr + max(sym["st_size"], 2)))
                self.symbols.setdefault(sym.name, (addr, sym["st_size"]))
            self.text = {}
            for sec in elf.iter_sections():
                if sec["sh_flags"] & 0x4 and sec["sh_size"]:  # SHF_EXECINSTR
                    self.text[sec["sh_addr"]] = sec.data()
        funcs.sort(key=lambda f: f.start)
        self.funcs = funcs
        self._starts = [f.start for f in funcs]
        self.double_funcs = [f for f in funcs if is_double_routine(f.name)]

    def addr(self, name: str) -> int:
        return self.symbols[name][0]

    def func_index(self, address: int) -> int:
        i = bisect.bisect_right(self._starts, address) - 1
        if i >= 0 and address < self.funcs[i].end:
            return i
        return -1

    def code(self, address: int, size: int) -> bytes:
        for base, data in self.text.items():
            if base <= address < base + len(data):
                return data[address - base:address - base + size]
        raise KeyError(hex(address))

    def step_return_address(self, entry: str = "hgdo_step") -> int:
        """The instruction after the call of ``entry`` (the counted function) in
        emu_run_ticks."""
        import capstone
        md = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
        step = self.addr(entry)
        for f in self.funcs:
            if f.name.startswith("emu_run_ticks"):
                for insn in md.disasm(self.code(f.start, f.end - f.start), f.start):
                    if insn.mnemonic.startswith("bl") and insn.op_str == f"#{step:#x}":
                        return insn.address + insn.size
        raise RuntimeError(f"no call of {entry} found in emu_run_ticks")


def build_image(build_dir: pathlib.Path, source_dir: pathlib.Path = ROOT,
                quiet: bool = True, target: str = "hgdo_emu.elf") -> pathlib.Path:
    """Configure (once) and build a Cortex-M4 image (``hgdo_emu.elf``: hgdo_step alone;
    ``hgdo_emu_flown.elf``: controllerOutOfTree, adapter + core); returns the ELF's path."""
    build_dir = pathlib.Path(build_dir)
    out = subprocess.DEVNULL if quiet else None
    if not (build_dir / "CMakeCache.txt").exists():
        subprocess.run(["cmake", "-S", str(source_dir), "-B", str(build_dir),
                        f"-DCMAKE_TOOLCHAIN_FILE={source_dir / 'cmake' / 'arm-none-eabi.cmake'}"],
                       check=True, stdout=out)
    subprocess.run(["cmake", "--build", str(build_dir), "--target", target, "check_m4"],
                   check=True, stdout=out)
    return build_dir / target


# ---- stock controllers of a firmware checkout (hgdo-bench --firmware) -----------------------
# The entry points the firmware's controller table (controller.c) calls, per controller:
# (init, test, update). Built from the checkout at bench time into a temporary folder.
STOCK_CONTROLLERS = {
    "PID": ("controllerPidInit", "controllerPidTest", "controllerPid"),
    "Mellinger": ("controllerMellingerFirmwareInit", "controllerMellingerFirmwareTest",
                  "controllerMellingerFirmware"),
    "INDI": ("controllerINDIInit", "controllerINDITest", "controllerINDI"),
    "Brescianini": ("controllerBrescianiniInit", "controllerBrescianiniTest",
                    "controllerBrescianini"),
    "Lee": ("controllerLeeFirmwareInit", "controllerLeeFirmwareTest", "controllerLeeFirmware"),
}
# Their sources and what they call (PID/INDI loops, filters, num), relative to the checkout.
STOCK_SOURCES = [f"src/modules/src/controller/{name}.c" for name in (
    "controller_pid", "attitude_pid_controller", "position_controller_pid",
    "controller_mellinger", "controller_indi", "position_controller_indi",
    "controller_brescianini", "controller_lee")] + [
    "src/utils/src/pid.c", "src/utils/src/filter.c", "src/utils/src/num.c"]
# The include folders of the firmware's Makefile (INCLUDES) that these sources reach.
STOCK_INCLUDES = [
    "src/config", "src/platform/interface", "src/deck/interface", "src/deck/drivers/interface",
    "src/drivers/interface", "src/drivers/bosch/interface", "src/drivers/esp32/interface",
    "src/hal/interface", "src/modules/interface", "src/modules/interface/kalman_core",
    "src/modules/interface/lighthouse", "src/modules/interface/outlierfilter",
    "src/modules/interface/cpx", "src/modules/interface/p2pDTR",
    "src/modules/interface/controller", "src/modules/interface/estimator", "src/utils/interface",
    "src/utils/interface/kve", "src/utils/interface/lighthouse", "src/utils/interface/tdoa",
    "vendor/FreeRTOS/include", "vendor/FreeRTOS/portable/GCC/ARM_CM4F",
    "vendor/CMSIS/CMSIS/Core/Include", "vendor/CMSIS/CMSIS/DSP/Include",
    "src/lib/CMSIS/STM32F4xx/Include", "src/lib/STM32F4xx_StdPeriph_Driver/inc"]
# The firmware's compile flags (Makefile ARCH_CFLAGS, release -Os, tools/kbuild KBUILD_CFLAGS
# and KBUILD_CPPFLAGS) and the Kconfig choices of a default cf2 build (cf2_defconfig with the
# defaults: battery-compensated thrust, 2.1+ propellers).
STOCK_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
               "-fno-math-errno", "-DARM_MATH_CM4", "-D__FPU_PRESENT=1", "-mfp16-format=ieee",
               "-DSTM32F4XX", "-DSTM32F40_41xxx", "-DHSE_VALUE=8000000",
               "-DUSE_STDPERIPH_DRIVER", "-Os", "-D__firmware__", "-fno-exceptions",
               "-fno-strict-aliasing", "-ffunction-sections", "-fdata-sections", "-std=gnu11",
               "-DCRAZYFLIE_FW", "--specs=nano.specs"]
STOCK_KCONFIG = ("CONFIG_PLATFORM_CF2", "CONFIG_ENABLE_THRUST_BAT_COMPENSATED",
                 "CONFIG_CRAZYFLIE_21_PLUS")


def firmware_commit(firmware_dir: pathlib.Path) -> str:
    """The checkout's tag/commit (git describe), or "unknown"."""
    try:
        out = subprocess.run(["git", "-C", str(firmware_dir), "describe", "--tags", "--always",
                              "--dirty"], capture_output=True, text=True, check=True).stdout
        rev = subprocess.run(["git", "-C", str(firmware_dir), "rev-parse", "--short=8", "HEAD"],
                             capture_output=True, text=True, check=True).stdout
        return f"{out.strip()} ({rev.strip()})"
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def build_stock_images(firmware_dir: pathlib.Path, build_dir: pathlib.Path,
                       source_dir: pathlib.Path = ROOT,
                       names: Sequence[str] = tuple(STOCK_CONTROLLERS)) -> Dict[str, pathlib.Path]:
    """Compile the stock controllers of a firmware checkout with the firmware's flags and link
    one image per controller with harness_controller.c; returns name -> ELF. Everything lands in
    build_dir (use a temporary folder: it holds objects built from GPL firmware code)."""
    firmware_dir = pathlib.Path(firmware_dir).resolve()
    build_dir = pathlib.Path(build_dir)
    missing = [s for s in STOCK_SOURCES if not (firmware_dir / s).exists()]
    if missing:
        raise FileNotFoundError(f"{firmware_dir} is not a crazyflie-firmware checkout "
                                f"(no {missing[0]})")
    gen = build_dir / "generated"
    gen.mkdir(parents=True, exist_ok=True)
    (gen / "autoconf.h").write_text("/* the Kconfig choices of a default cf2 build */\n" +
                                    "".join(f"#define {c} 1\n" for c in STOCK_KCONFIG))
    cc = "arm-none-eabi-gcc"
    incs = [f"-I{firmware_dir / d}" for d in STOCK_INCLUDES] + [f"-I{gen}"]
    flags = STOCK_FLAGS + ["-include", "autoconf.h"]
    objs = []
    for src in STOCK_SOURCES:
        obj = build_dir / (pathlib.Path(src).stem + ".o")
        subprocess.run([cc, *flags, *incs, "-c", str(firmware_dir / src), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        objs.append(obj)
    emu = source_dir / "tools" / "emu"
    common = []
    for src in (emu / "startup.S", emu / "emu_stack.c", emu / "firmware_stubs.c"):
        obj = build_dir / (src.stem + ".o")
        subprocess.run([cc, *flags, *incs, "-c", str(src), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        common.append(obj)
    images = {}
    for name in names:
        init, test, step = STOCK_CONTROLLERS[name]
        harness = build_dir / f"harness_{name}.o"
        subprocess.run([cc, *flags, *incs, f"-I{source_dir / 'csrc'}",
                        f"-DEMU_CONTROLLER_INIT={init}", f"-DEMU_CONTROLLER_TEST={test}",
                        f"-DEMU_CONTROLLER_STEP={step}", "-c", str(emu / "harness_controller.c"),
                        "-o", str(harness)], check=True, capture_output=True, text=True)
        elf = build_dir / f"stock_{name}.elf"
        subprocess.run([cc, *STOCK_FLAGS, "-nostartfiles", f"-T{emu / 'link.ld'}",
                        "-Wl,--gc-sections", str(harness), *map(str, common), *map(str, objs),
                        "-lm", "-o", str(elf)], check=True, capture_output=True, text=True)
        images[name] = elf
    return images


def mailbox_bytes(mode: int, n: int, first_tick: int, meas_addr: int, sp_addr: int,
                  out_addr: int, params: bytes) -> bytes:
    return MAILBOX_HEAD.pack(MAGIC, mode, n, first_tick, meas_addr, sp_addr, out_addr) + params


# ---- unicorn ---------------------------------------------------------------------------------

@dataclasses.dataclass
class RunResult:
    ticks: List[int]                   # instructions per hgdo_step call
    cycles_lo: List[int]               # estimated cycles per call (low / high)
    cycles_hi: List[int]
    per_function: Dict[str, int]       # self instructions over all calls
    per_class: Dict[str, int]          # instructions per class over all calls
    double_hits: Dict[str, int]        # double-precision routines executed (must be empty)
    init_status: int
    failures: int
    stack_bytes: int
    outputs: bytes                     # hgdo_output_t per tick (host layout == target layout)
    naive_ticks: Optional[List[int]] = None   # per-instruction hook counts (for the check)


class Unicorn:
    """The image in unicorn; one instance per image, reusable across runs."""

    def __init__(self, image: Image, entry: str = "hgdo_step"):
        """``entry``: the function whose calls from emu_run_ticks are counted as ticks."""
        import capstone
        self.image = image
        self.md = capstone.Cs(capstone.CS_ARCH_ARM,
                              capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
        self.md.detail = False
        self.blocks: Dict[Tuple[int, int], BlockInfo] = {}
        self.step_entry = image.addr(entry)
        self.step_return = image.step_return_address(entry)
        self.mailbox = image.addr("emu_mailbox")
        self.exit = image.addr("emu_exit") & ~1
        self.double_idx = {image.funcs.index(f) for f in image.double_funcs}

    def _block(self, address: int, size: int) -> BlockInfo:
        key = (address, size)
        info = self.blocks.get(key)
        if info is not None:
            return info
        n = lo = hi = 0
        classes: Dict[str, int] = {}
        cond_branch = False
        prev_mem = False
        last_branch = None
        for insn in self.md.disasm(self.image.code(address, size), address):
            n += 1
            cls, (clo, chi), is_branch, is_cond = classify(insn)
            classes[cls] = classes.get(cls, 0) + 1
            mem = cls in ("load", "store", "vldr", "vstr") and clo == CYCLES[cls][0]
            if mem:
                # a single load/store after another pipelines to 1 cycle (low), else 2
                lo += 1 if prev_mem else 2
                hi += 2
            else:
                lo += clo
                hi += chi
            prev_mem = mem
            last_branch = (is_branch, is_cond)
        if last_branch and last_branch[0]:
            if last_branch[1]:
                cond_branch = True
            else:
                lo += BRANCH_TAKEN[0]
                hi += BRANCH_TAKEN[1]
        info = BlockInfo(n, lo, hi, self.image.func_index(address), cond_branch,
                         address + size, classes)
        self.blocks[key] = info
        return info

    def _new_uc(self):
        import unicorn
        from unicorn import arm_const
        uc = unicorn.Uc(unicorn.UC_ARCH_ARM, unicorn.UC_MODE_THUMB | unicorn.UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(arm_const.UC_CPU_ARM_CORTEX_M4)
        for base, size in (FLASH, RAM, SCS):
            uc.mem_map(base, size)
        for addr, data in self.image.segments:
            uc.mem_write(addr, data)
        return uc

    def run(self, params: bytes, meas: bytes, sps: bytes, n: int, first_tick: int = 1,
            out_size: int = 0, naive: bool = False) -> RunResult:
        """Run n ticks; meas/sps are the raw struct arrays; returns the counts."""
        import unicorn
        from unicorn import arm_const
        uc = self._new_uc()
        stream_size = len(meas) + len(sps) + n * out_size
        uc.mem_map(STREAM_BASE, (stream_size + 0xFFFF) & ~0xFFFF or 0x10000)
        uc.mem_write(STREAM_BASE, meas)
        uc.mem_write(STREAM_BASE + len(meas), sps)
        out_addr = STREAM_BASE + len(meas) + len(sps) if out_size else 0
        uc.mem_write(self.mailbox, mailbox_bytes(MODE_TICKS, n, first_tick, STREAM_BASE,
                                                 STREAM_BASE + len(meas), out_addr, params))
        res = self._execute(uc, naive)
        status = RESULTS.unpack(bytes(uc.mem_read(self.mailbox + MAILBOX_HEAD.size +
                                                  len(params), RESULTS.size)))
        res.init_status, res.failures, res.stack_bytes = status[0], status[1], status[2]
        if out_addr:
            res.outputs = bytes(uc.mem_read(out_addr, n * out_size))
        return res

    def _execute(self, uc, naive: bool, begin_on_entry: bool = True) -> RunResult:
        import unicorn
        from unicorn import arm_const
        image = self.image
        funcs = image.funcs
        blocks = self.blocks
        block_of = self._block
        step_entry, step_return = self.step_entry, self.step_return
        ticks: List[int] = []
        lo_ticks: List[int] = []
        hi_ticks: List[int] = []
        per_func = [0] * (len(funcs) + 1)
        per_class: Dict[str, int] = {}
        double_hits: Dict[str, int] = {}
        double_idx = self.double_idx
        state = {"on": False, "n": 0, "lo": 0, "hi": 0, "prev": None}
        naive_counts: List[int] = []
        naive_state = {"n": 0}

        def on_block(uc_, address, size, _):
            if address == step_entry:
                state["on"] = True
                state["n"] = state["lo"] = state["hi"] = 0
                state["prev"] = None
                naive_state["n"] = 0
            elif address == step_return and state["on"]:
                prev = state["prev"]
                if prev is not None and prev.cond_branch:
                    state["lo"] += BRANCH_TAKEN[0] if address != prev.fallthrough else 1
                    state["hi"] += BRANCH_TAKEN[1] if address != prev.fallthrough else 1
                state["on"] = False
                ticks.append(state["n"])
                lo_ticks.append(state["lo"])
                hi_ticks.append(state["hi"])
                naive_counts.append(naive_state["n"])
                return
            if not state["on"]:
                return
            info = blocks.get((address, size)) or block_of(address, size)
            prev = state["prev"]
            if prev is not None and prev.cond_branch:
                taken = address != prev.fallthrough
                state["lo"] += BRANCH_TAKEN[0] if taken else BRANCH_NOT_TAKEN[0]
                state["hi"] += BRANCH_TAKEN[1] if taken else BRANCH_NOT_TAKEN[1]
            state["n"] += info.n
            state["lo"] += info.lo
            state["hi"] += info.hi
            state["prev"] = info
            per_func[info.func] += info.n
            for k, v in info.classes.items():
                per_class[k] = per_class.get(k, 0) + v
            if info.func in double_idx:
                name = funcs[info.func].name
                double_hits[name] = double_hits.get(name, 0) + info.n

        uc.hook_add(unicorn.UC_HOOK_BLOCK, on_block)
        if naive:
            def on_code(uc_, address, size, _):
                if state["on"]:
                    naive_state["n"] += 1
            uc.hook_add(unicorn.UC_HOOK_CODE, on_code)
        vectors = bytes(uc.mem_read(FLASH[0], 8))
        sp, pc = struct.unpack("<II", vectors)
        uc.reg_write(arm_const.UC_ARM_REG_SP, sp)
        uc.emu_start(pc | 1, self.exit, count=0)
        names = {funcs[i].name: c for i, c in enumerate(per_func[:-1]) if c}
        if per_func[-1]:
            names["(no symbol)"] = per_func[-1]
        return RunResult(ticks, lo_ticks, hi_ticks, names, per_class, double_hits, 0, 0, 0,
                         b"", naive_counts if naive else None)

    def known_loop(self, n: int) -> Tuple[int, int]:
        """(block-hook count, per-instruction-hook count) of emu_known_loop(n)."""
        import unicorn
        from unicorn import arm_const
        uc = self._new_uc()
        uc.mem_write(self.mailbox, mailbox_bytes(MODE_KNOWN_LOOP, n, 0, 0, 0, 0,
                                                 b"\0" * RESULTS.size))
        entry = self.image.addr("emu_known_loop")
        ret = None
        md = self.md
        main = self.image.symbols["main"][0]
        for insn in md.disasm(self.image.code(main, self.image.symbols["main"][1]), main):
            if insn.mnemonic.startswith("bl") and insn.op_str == f"#{entry:#x}":
                ret = insn.address + insn.size
        counts = {"block": 0, "code": 0, "on": False}

        def on_block(uc_, address, size, _):
            if address == entry:
                counts["on"] = True
            elif address == ret:
                counts["on"] = False
            if counts["on"]:
                counts["block"] += self._block(address, size).n

        def on_code(uc_, address, size, _):
            if counts["on"] and address != ret:
                counts["code"] += 1

        uc.hook_add(unicorn.UC_HOOK_BLOCK, on_block)
        uc.hook_add(unicorn.UC_HOOK_CODE, on_code)
        sp, pc = struct.unpack("<II", bytes(uc.mem_read(FLASH[0], 8)))
        uc.reg_write(arm_const.UC_ARM_REG_SP, sp)
        uc.emu_start(pc | 1, self.exit)
        return counts["block"], counts["code"]


def known_loop_expected(n: int) -> int:
    return 7 * n + 3


def verify_known_loop(emu: Unicorn, n: int = 10) -> Tuple[int, int, int]:
    """(expected, block-hook count, per-instruction-hook count); raises if block != expected."""
    block, code = emu.known_loop(n)
    expected = known_loop_expected(n)
    if block != expected:
        raise AssertionError(f"emu_known_loop({n}): block count {block} != {expected}")
    return expected, block, code


# ---- QEMU cross-check ------------------------------------------------------------------------

def qemu_available() -> bool:
    return shutil.which("qemu-system-arm") is not None


def _qemu_pcs(image: Image, mailbox: bytes, stream: bytes, stream_addr: int,
              timeout_s: float):
    """Run the image in QEMU; yields the address of every executed instruction."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        (tmp / "mailbox.bin").write_bytes(mailbox)
        log = tmp / "exec.log"
        cmd = ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
               "-serial", "none", "-semihosting-config", "enable=on,target=native",
               "-kernel", str(image.path),
               "-device", f"loader,file={tmp / 'mailbox.bin'},addr={image.addr('emu_mailbox'):#x},"
                          "force-raw=on"]
        if stream:
            (tmp / "stream.bin").write_bytes(stream)
            cmd += ["-device", f"loader,file={tmp / 'stream.bin'},addr={stream_addr:#x},"
                               "force-raw=on"]
        # one instruction per translation block, no chaining: the exec log then has one line
        # per executed instruction, failed IT-block instructions included
        cmd += ["-singlestep", "-d", "exec,nochain", "-D", str(log)]
        subprocess.run(cmd, check=True, timeout=timeout_s, stdin=subprocess.DEVNULL,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        pat = re.compile(rb"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")
        with open(log, "rb") as fh:
            for line in fh:
                mo = pat.match(line)
                if mo:
                    yield int(mo.group(1), 16)


def _count_calls(pcs, entry: int, ret: int) -> List[int]:
    counts: List[int] = []
    on = False
    count = 0
    for pc in pcs:
        if pc == entry:
            on, count = True, 0
        elif pc == ret and on:
            counts.append(count)
            on = False
            continue
        if on:
            count += 1
    return counts


def qemu_count(image: Image, params: bytes, meas: bytes, sps: bytes, n: int,
               first_tick: int = 1, timeout_s: float = 300.0,
               entry: str = "hgdo_step") -> List[int]:
    """Instructions per ``entry`` call under qemu-system-arm -M netduinoplus2 (n small: the
    stream goes to SRAM)."""
    data_base = RAM[0] + 0x8000
    stack_room = 0x4000  # the harness paints the 8 KiB below its frame
    if data_base + len(meas) + len(sps) > RAM[0] + RAM[1] - stack_room:
        raise ValueError("stream too long for the SRAM of netduinoplus2")
    if image.addr("__bss_end") > data_base:
        raise ValueError("image .bss overlaps the stream area")
    mb = mailbox_bytes(MODE_TICKS, n, first_tick, data_base, data_base + len(meas), 0, params)
    pcs = _qemu_pcs(image, mb, meas + sps, data_base, timeout_s)
    return _count_calls(pcs, image.addr(entry), image.step_return_address(entry))


def qemu_known_loop(image: Image, n: int = 10, timeout_s: float = 60.0) -> int:
    """Instructions of emu_known_loop(n) under QEMU (expected: known_loop_expected(n))."""
    import capstone
    md = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
    entry = image.addr("emu_known_loop")
    main_addr, main_size = image.symbols["main"]
    ret = next(i.address + i.size for i in md.disasm(image.code(main_addr, main_size), main_addr)
               if i.mnemonic.startswith("bl") and i.op_str == f"#{entry:#x}")
    mb = mailbox_bytes(MODE_KNOWN_LOOP, n, 0, 0, 0, 0, b"\0" * RESULTS.size)
    counts = _count_calls(_qemu_pcs(image, mb, b"", 0, timeout_s), entry, ret)
    return counts[0] if counts else -1


# ---- a small CLI for manual use --------------------------------------------------------------

def main(argv: Optional[Sequence[str]] = None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="emulate hgdo_step on the Cortex-M4 image")
    ap.add_argument("--build", type=pathlib.Path, default=ROOT / "build-emu")
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--qemu", type=int, default=0, help="also cross-check N ticks with QEMU")
    args = ap.parse_args(argv)
    import sys
    sys.path.insert(0, str(ROOT / "bench"))
    import make_inputs  # noqa: E402
    from hgdo import Params
    from hgdo.controller.core import ffi, params_to_c
    meas, sps = make_inputs.read(make_inputs.ensure("manoeuvre"))
    n = min(args.ticks, len(meas))
    image = Image(build_image(args.build))
    emu = Unicorn(image)
    print("known loop (expected, block hook, per-instruction hook):", verify_known_loop(emu))
    params = bytes(ffi.buffer(params_to_c(Params.preset("crazyflie"))))
    res = emu.run(params, meas[:n].tobytes(), sps[:n].tobytes(), n)
    print(f"{n} ticks: mean {sum(res.ticks) / n:.1f} instructions, max {max(res.ticks)}, "
          f"stack {res.stack_bytes} B, double routines executed: {res.double_hits or 'none'}")
    for name, c in sorted(res.per_function.items(), key=lambda kv: -kv[1])[:15]:
        print(f"  {c / n:8.1f}  {name}")
    if args.qemu:
        q = qemu_count(image, params, meas[:args.qemu].tobytes(), sps[:args.qemu].tobytes(),
                       args.qemu)
        same = q == res.ticks[:args.qemu]
        print(f"qemu cross-check of {args.qemu} ticks: {'identical' if same else 'DIFFERENT'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
