#!/usr/bin/env python3
"""Check a Cortex-M4 build of the core: no double-precision helper, and report its size.

The Crazyflie's FPU is single precision; any double arithmetic becomes a soft-float call
(__aeabi_d*, __*df3) and any double libm call (sin instead of sinf) is slow. -Wdouble-promotion
does not catch sin() on a float, so this reads the object's undefined symbols instead.
Exit status 1 when a forbidden symbol is referenced.
"""
import argparse
import pathlib
import re
import subprocess
import sys

# Double-precision libm entry points (their float versions end in f).
DOUBLE_LIBM = {
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp",
    "expm1", "exp2", "log", "log1p", "log2", "log10", "pow", "sqrt", "cbrt", "hypot", "fabs",
    "floor", "ceil", "round", "trunc", "fmod", "fmin", "fmax", "copysign", "ldexp", "frexp",
    "modf", "scalbn", "nearbyint", "rint", "lround", "fma", "sincos",
}
SOFT_DOUBLE = re.compile(r"^(__aeabi_d\w+|__aeabi_[iul]+2d|__aeabi_f2d|__\w+df\d?|__\w+df\w*2)$")


def forbidden(symbol: str) -> bool:
    return symbol in DOUBLE_LIBM or bool(SOFT_DOUBLE.match(symbol))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--nm", default="arm-none-eabi-nm")
    ap.add_argument("--size", default="arm-none-eabi-size")
    ap.add_argument("--stack-dir", type=pathlib.Path, help="folder searched for .su files")
    ap.add_argument("--allow-data", action="store_true",
                    help="do not fail on .data/.bss (for archives that are not the core)")
    ap.add_argument("archive", type=pathlib.Path)
    args = ap.parse_args()

    out = subprocess.run([args.nm, "-u", str(args.archive)], check=True, capture_output=True,
                         text=True).stdout
    defined_out = subprocess.run([args.nm, "--defined-only", str(args.archive)], check=True,
                                 capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in defined_out.splitlines()
               if line.strip() and not line.endswith(":")}
    # symbols one object of the archive takes from another are not external references
    undefined = sorted({line.split()[-1] for line in out.splitlines()
                        if line.strip() and not line.endswith(":")} - defined)
    bad = [s for s in undefined if forbidden(s)]
    print(f"undefined symbols of {args.archive.name}: {' '.join(undefined) or '(none)'}")

    size = subprocess.run([args.size, "-t", str(args.archive)], check=True, capture_output=True,
                          text=True).stdout
    print("size (bytes):")
    print(size.rstrip())
    totals = size.strip().splitlines()[-1].split()
    data_bytes, bss_bytes = int(totals[1]), int(totals[2])

    if args.stack_dir:
        frames = []
        for su in sorted(args.stack_dir.rglob("*.su")):
            for line in su.read_text().splitlines():
                where, nbytes, kind = line.rsplit(None, 2)
                frames.append((int(nbytes), where.split(":")[-1], kind))
        frames.sort(reverse=True)
        print("largest stack frames (bytes, function, kind):")
        for nbytes, name, kind in frames[:8]:
            print(f"  {nbytes:5d}  {name}  {kind}")

    failed = False
    if bad:
        print(f"FAIL: double-precision helpers referenced: {' '.join(bad)}")
        failed = True
    else:
        print("OK: no double-precision helper referenced")
    if args.allow_data:
        pass
    elif data_bytes or bss_bytes:
        # the core keeps all state in caller-owned structs: any .data/.bss is a mutable static
        print(f"FAIL: .data {data_bytes} B / .bss {bss_bytes} B: the core must hold no static "
              "state")
        failed = True
    else:
        print("OK: no .data/.bss (no mutable statics)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
