"""The Cortex-M4 check: the real core passes it, and the checker does catch double precision
(a check that cannot fail proves nothing)."""
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
CHECK = ROOT / "tools" / "check_target_object.py"
GCC = "arm-none-eabi-gcc"
M4_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os",
            "-std=gnu11", "-fno-math-errno", "-ffp-contract=off", "-c"]

needs_toolchain = pytest.mark.skipif(shutil.which(GCC) is None,
                                     reason="arm-none-eabi-gcc is not installed")


def archive_of(tmp_path, name, source):
    src = tmp_path / f"{name}.c"
    src.write_text(source)
    obj = tmp_path / f"{name}.o"
    subprocess.run([GCC, *M4_FLAGS, str(src), "-o", str(obj)], check=True)
    lib = tmp_path / f"lib{name}.a"
    subprocess.run(["arm-none-eabi-ar", "rcs", str(lib), str(obj)], check=True)
    return lib


def run_check(lib):
    return subprocess.run([sys.executable, str(CHECK), "--nm", "arm-none-eabi-nm", "--size",
                           "arm-none-eabi-size", str(lib)], capture_output=True, text=True)


@needs_toolchain
@pytest.mark.parametrize("body, symbol", [
    ("float f(float x) { return (float)sin(x); }", "sin"),                 # double libm call
    ("float f(float x) { double y = x; return (float)(y * 1.1); }", "__aeabi_dmul"),
    ("double f(float x) { return x; }", "__aeabi_f2d"),
])
def test_checker_rejects_double_precision(tmp_path, body, symbol):
    lib = archive_of(tmp_path, "bad", "#include <math.h>\n" + body + "\n")
    result = run_check(lib)
    assert result.returncode == 1, result.stdout
    assert symbol in result.stdout.split("FAIL:")[1]


@needs_toolchain
def test_checker_rejects_static_state(tmp_path):
    lib = archive_of(tmp_path, "state", "static float last;\nfloat f(float x) "
                                        "{ float y = last; last = x; return y; }\n")
    result = run_check(lib)
    assert result.returncode == 1 and "no static state" in result.stdout, result.stdout


@needs_toolchain
def test_checker_accepts_float_code(tmp_path):
    lib = archive_of(tmp_path, "good", "#include <math.h>\nfloat f(float x) "
                                       "{ return sinf(x) * 1.1f + sqrtf(x); }\n")
    result = run_check(lib)
    assert result.returncode == 0, result.stdout


@needs_toolchain
def test_core_builds_for_cortex_m4_without_double(tmp_path):
    subprocess.run(["cmake", "-S", str(ROOT), "-B", str(tmp_path),
                    f"-DCMAKE_TOOLCHAIN_FILE={ROOT}/cmake/arm-none-eabi.cmake"], check=True,
                   capture_output=True)
    build = subprocess.run(["cmake", "--build", str(tmp_path)], capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    assert "OK: no double-precision helper referenced" in build.stdout
