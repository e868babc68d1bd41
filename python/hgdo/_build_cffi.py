"""cffi build script: compiles the C core into the extension module hgdo._hgdo_cffi.

API mode, not ABI mode: the C compiler sees hgdo.h when it builds the module, so every struct
the bindings touch has the layout the core was compiled with (cffi verifies each declared field
offset and struct size at build and load time). ABI mode would dlopen a library and trust the
cdef, which corrupts memory silently when the two drift. The cdef is not written by hand: it
is the block between the HGDO_CDEF markers of csrc/hgdo.h, the header the core itself uses.
"""
import pathlib
import re

from cffi import FFI

ROOT = pathlib.Path(__file__).resolve().parents[2]
CSRC = ROOT / "csrc"
HEADER = CSRC / "hgdo.h"
CORE_SOURCES = ["hgdo_controller.c", "hgdo_observer.c", "hgdo_smc.c", "hgdo_mixer.c"]
# Same floating-point contract as the CMake and firmware builds: no contraction into FMA, no
# errno from libm, float32 throughout.
COMPILE_ARGS = ["-std=c11", "-O2", "-ffp-contract=off", "-fno-math-errno", "-Wall",
                "-Wdouble-promotion", "-Werror=double-promotion"]


def cdef_from_header(text: str) -> str:
    """The cffi declarations: the marked block of hgdo.h without comments."""
    match = re.search(r"/\* HGDO_CDEF_BEGIN \*/(.*)/\* HGDO_CDEF_END \*/", text, re.S)
    if match is None:
        raise RuntimeError(f"{HEADER}: HGDO_CDEF_BEGIN/END markers not found")
    block = re.sub(r"/\*.*?\*/", "", match.group(1), flags=re.S)
    return re.sub(r"//[^\n]*", "", block)


ffibuilder = FFI()
ffibuilder.cdef(cdef_from_header(HEADER.read_text()))
ffibuilder.set_source(
    "hgdo._hgdo_cffi",
    '#include "hgdo.h"',
    # relative to the project root, where setuptools runs this script (it rejects absolute
    # source paths in a wheel build)
    sources=[f"csrc/{name}" for name in CORE_SOURCES],
    include_dirs=["csrc"],
    extra_compile_args=COMPILE_ARGS,
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
