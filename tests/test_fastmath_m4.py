"""hgdo_sincosf and hgdo_atan2f_in_domain give the same bits on the Cortex-M4 as on the host.

The function compiled with the firmware's flags (VFMA for fmaf) runs under unicorn on every
4099th float32 of its domain, both signs, plus the edges; the host build (cc, -ffp-contract=off,
fmaf from libm on x86-64 without -mfma) evaluates the same arguments. Every finite result must
match bit for bit; a NaN may differ only in its sign bit (x86's default NaN is negative, ARM's
positive). The same for atan2 on 4.8e5 (y, x > 0) pairs. About 2 s. tests/c/test_fastmath.c
measures the accuracy itself.
"""
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
GCC = "arm-none-eabi-gcc"
M4_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os",
            "-std=gnu11", "-fno-math-errno", "-ffp-contract=off"]
IN_ADDR, OUT_ADDR, N_ADDR, STACK_TOP = 0x20000000, 0x20400000, 0x20F00000, 0x20F80000
FLASH = 0x08000000

START = f"""
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb
    .section .text.start, "ax"
    .thumb_func
    .global _start
_start:
    ldr r4, =0xE000ED88      /* CPACR: CP10, CP11 full access before any float code */
    ldr r5, [r4]
    orr r5, r5, #(0xF << 20)
    str r5, [r4]
    dsb
    isb
    ldr r0, ={IN_ADDR:#x}
    ldr r1, ={OUT_ADDR:#x}
    ldr r2, ={N_ADDR:#x}
    ldr r2, [r2]
    bl sincos_array
    .global sweep_done
sweep_done:
    b sweep_done
"""

SWEEP = """
#include "hgdo_internal.h"
void sincos_array(const float *in, float *out, unsigned n);
void sincos_array(const float *in, float *out, unsigned n)
{
    for (unsigned i = 0; i < n; i++) {
        hgdo_sincosf(in[i], &out[2 * i], &out[2 * i + 1]);
    }
}
"""

# the second image/program: out[i] = atan2(in[2 i], in[2 i + 1]) on the inline path (x > 0)
ATAN2_SWEEP = """
#include "hgdo_internal.h"
void sincos_array(const float *in, float *out, unsigned n);
void sincos_array(const float *in, float *out, unsigned n)
{
    for (unsigned i = 0; i + 1 < n; i += 2) { /* pairs (y, x): atan2 and the kernel of y */
        out[2 * i] = hgdo_atan2f_in_domain(in[i], in[i + 1]);
        out[2 * i + 1] = hgdo_atan_unit(in[i] > 1.0f || in[i] < -1.0f ? 0.5f : in[i]);
        out[2 * i + 2] = 0.0f;
        out[2 * i + 3] = 0.0f;
    }
}
"""

HOST_MAIN = """
#include <stdio.h>
#include <stdlib.h>
int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    if (argc != 3 || f == NULL) return 2;
    fseek(f, 0, SEEK_END);
    long n = ftell(f) / 4;
    rewind(f);
    float *in = malloc((size_t)n * 4), *out = malloc((size_t)n * 8);
    if (in == NULL || out == NULL || fread(in, 4, (size_t)n, f) != (size_t)n) return 2;
    sincos_array(in, out, (unsigned)n);
    FILE *g = fopen(argv[2], "wb");
    return (g != NULL && fwrite(out, 8, (size_t)n, g) == (size_t)n && fclose(g) == 0) ? 0 : 2;
}
"""

needs_tools = pytest.mark.skipif(
    shutil.which(GCC) is None or shutil.which("cc") is None,
    reason="needs arm-none-eabi-gcc and a host C compiler")


def arguments() -> np.ndarray:
    bits = np.arange(0, 0x43000001, 4099, dtype=np.uint32)
    edges = np.array([0x00000000, 0x00000001, 0x007FFFFF, 0x00800000, 0x3F490FDB,
                      0x43000000, 0x43000001, 0x7F800000, 0x7FC00000], dtype=np.uint32)
    bits = np.concatenate([bits, edges])
    return np.concatenate([bits, bits | np.uint32(0x80000000)]).view(np.float32)


def run_on_m4_and_host(tmp_path, sweep: str, x: np.ndarray):
    """The sweep's out array for the inputs x, from the Cortex-M4 build under unicorn and from
    the host build: (on_m4, on_host) as uint32 bit patterns."""
    unicorn = pytest.importorskip("unicorn")
    (tmp_path / "start.S").write_text(START)
    (tmp_path / "sweep.c").write_text(sweep)
    (tmp_path / "host.c").write_text(sweep + HOST_MAIN)
    elf = tmp_path / "sweep.elf"
    subprocess.run([GCC, *M4_FLAGS, f"-I{ROOT / 'csrc'}", "-nostdlib", "-nostartfiles",
                    f"-Wl,-Ttext={FLASH:#x}", "-Wl,-e,_start", str(tmp_path / "start.S"),
                    str(tmp_path / "sweep.c"), "-o", str(elf)], check=True)
    symbols = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                             check=True).stdout.split()
    assert "U" not in symbols, "the M4 build calls a library function (fmaf should be VFMA)"
    done = int(symbols[symbols.index("sweep_done") - 2], 16)
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", str(elf),
                    str(tmp_path / "sweep.bin")], check=True)
    host = tmp_path / "host"
    subprocess.run(["cc", "-O2", "-std=gnu11", "-fno-math-errno", "-ffp-contract=off",
                    f"-I{ROOT / 'csrc'}", str(tmp_path / "host.c"), "-o", str(host), "-lm"],
                   check=True)
    x.tofile(tmp_path / "in.bin")
    subprocess.run([str(host), str(tmp_path / "in.bin"), str(tmp_path / "host.bin")],
                   check=True)
    on_host = np.fromfile(tmp_path / "host.bin", dtype=np.uint32)

    uc = unicorn.Uc(unicorn.UC_ARCH_ARM, unicorn.UC_MODE_THUMB | unicorn.UC_MODE_MCLASS)
    uc.mem_map(FLASH, 0x10000)
    uc.mem_write(FLASH, (tmp_path / "sweep.bin").read_bytes())
    uc.mem_map(IN_ADDR, 0x1000000)
    uc.mem_map(0xE0000000, 0x100000)  # system control space (CPACR)
    assert x.nbytes <= OUT_ADDR - IN_ADDR and 2 * x.nbytes <= N_ADDR - OUT_ADDR
    uc.mem_write(IN_ADDR, x.tobytes())
    uc.mem_write(N_ADDR, np.uint32(len(x)).tobytes())
    uc.reg_write(unicorn.arm_const.UC_ARM_REG_SP, STACK_TOP)
    uc.emu_start(FLASH | 1, done)
    on_m4 = np.frombuffer(bytes(uc.mem_read(OUT_ADDR, 2 * x.nbytes)), dtype=np.uint32)
    return on_m4, on_host


@needs_tools
def test_cortex_m4_and_host_give_the_same_bits(tmp_path):
    x = arguments()
    on_m4, on_host = run_on_m4_and_host(tmp_path, SWEEP, x)
    finite = np.isfinite(on_host.view(np.float32))
    print(f"\n{len(x)} arguments: {np.count_nonzero(on_m4[finite] != on_host[finite])} of "
          f"{np.count_nonzero(finite)} finite results differ between the Cortex-M4 and the host")
    assert np.array_equal(on_m4[finite], on_host[finite])
    # the NaN results (|x| > 128, Inf, NaN): NaN on both, the sign bit aside
    assert np.array_equal(finite, np.isfinite(on_m4.view(np.float32)))
    assert np.count_nonzero(~finite) == 2 * 2 * 3  # sin and cos of +-{128+, Inf, NaN}
    # and the run did compute: sin(0.5) is not its argument
    i = int(np.nanargmin(np.abs(x - np.float32(0.5))))
    assert abs(float(on_m4[2 * i:2 * i + 1].view(np.float32)[0]) - np.sin(float(x[i]))) < 1e-7


@needs_tools
def test_atan2_gives_the_same_bits_on_the_cortex_m4(tmp_path):
    # pairs (y, x): y every 9001st finite float32 of both signs, x log-spaced over
    # [0.01, 50] (uz_min's range to the largest u_z) and cycled through the y's
    rng = np.random.default_rng(12)
    y_bits = np.arange(0, 0x7F7FFFFF, 9001, dtype=np.uint32)
    y = np.concatenate([y_bits, y_bits | np.uint32(0x80000000)]).view(np.float32)
    x = np.float32(0.01) * np.float32(5000.0) ** rng.random(len(y), dtype=np.float32)
    pairs = np.empty(2 * len(y), dtype=np.float32)
    pairs[0::2], pairs[1::2] = y, x.astype(np.float32)
    on_m4, on_host = run_on_m4_and_host(tmp_path, ATAN2_SWEEP, pairs)
    atan2_m4, atan2_host = on_m4[0::4], on_host[0::4]
    unit_m4, unit_host = on_m4[1::4], on_host[1::4]
    differ = np.count_nonzero(atan2_m4 != atan2_host) + np.count_nonzero(unit_m4 != unit_host)
    print(f"\n{len(y)} (y, x) pairs: {differ} of {2 * len(y)} atan2 and atan results differ "
          "between the Cortex-M4 and the host")
    assert differ == 0
    assert np.isfinite(atan2_host.view(np.float32)).all()
    # and the run did compute: atan2 of the pairs against numpy, to a few ulp
    want = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert np.max(np.abs(atan2_m4.view(np.float32) - want)) < 4e-7
