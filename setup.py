# The cffi extensions are declared here because setuptools has no pyproject key for cffi_modules.
import pathlib
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

# What hgdo-bench needs to build and emulate the Cortex-M4 images from an installed package
# (hgdo.bench.find_source): shipped as package data under hgdo/_bench_source/.
BENCH_SOURCES = ["CMakeLists.txt", "cmake/*.cmake", "csrc/*.c", "csrc/*.h",
                 "firmware_patch/src/*.c", "firmware_patch/src/*.h",
                 "firmware_patch/host/include/*.h", "firmware_patch/host/target_stubs/*.h",
                 "tools/check_target_object.py", "tools/emu/*.py", "tools/emu/*.c",
                 "tools/emu/*.h", "tools/emu/*.S", "tools/emu/*.ld", "tools/emu/*.md",
                 "bench/make_inputs.py", "bench/budget.json"]


class BuildPyWithBenchSources(build_py):
    def run(self):
        super().run()
        root = pathlib.Path(__file__).resolve().parent
        dest = pathlib.Path(self.build_lib) / "hgdo" / "_bench_source"
        for pattern in BENCH_SOURCES:
            for src in root.glob(pattern):
                target = dest / src.relative_to(root)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, target)
        (dest / "PACKAGED").write_text("hgdo-bench sources shipped with the package\n")


setup(cffi_modules=["python/hgdo/controller/_build_cffi.py:ffibuilder",
                    "python/hgdo/controller/_build_cffi.py:fw_ffibuilder"],
      cmdclass={"build_py": BuildPyWithBenchSources})
