"""Build the C core with CMake (warnings are errors) and run its unit tests through ctest, so
that the README's one test command also covers the C side."""
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_c_unit_tests_pass(tmp_path):
    subprocess.run(["cmake", "-S", str(ROOT), "-B", str(tmp_path)], check=True,
                   capture_output=True)
    build = subprocess.run(["cmake", "--build", str(tmp_path), "-j2"], capture_output=True,
                           text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    result = subprocess.run(["ctest", "--test-dir", str(tmp_path), "--output-on-failure"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "100% tests passed" in result.stdout
