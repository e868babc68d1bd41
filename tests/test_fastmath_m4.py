"""hgdo_sincosf gives the same bits on the Cortex-M4 as on the host.

The function compiled with the firmware's flags (VFMA for fmaf) runs under unicorn on every
4099th float32 of its domain, both signs, plus the edges; the host build (cc, -ffp-contract=off,
fmaf from libm on x86-64 without -mfma) evaluates the same arguments. Every finite result must
match bit for bit; a NaN may differ only in its sign bit (x86's default NaN is negative, ARM's
positive). About 1 s. tests/c/test_fastmath.c measures the accuracy itself.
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


@needs_tools
def test_cortex_m4_and_host_give_the_same_bits(tmp_path):
    unicorn = pytest.importorskip("unicorn")
    (tmp_path / "start.S").write_text(START)
    (tmp_path / "sweep.c").write_text(SWEEP)
    (tmp_path / "host.c").write_text(SWEEP + HOST_MAIN)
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

    x = arguments()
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
