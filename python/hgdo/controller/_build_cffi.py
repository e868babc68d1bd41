"""cffi build script: compiles the C core into hgdo._hgdo_cffi, and the firmware adapter (on the
project's host declarations of the firmware types) with the core into hgdo._hgdo_fw_cffi.

API mode, not ABI mode: the C compiler sees the headers when it builds each module, so every
struct the bindings touch has the layout the C was compiled with (cffi verifies each declared
field offset and struct size when the module loads). ABI mode would dlopen a library and trust
the cdef, which corrupts memory silently when the two drift. No cdef is written by hand: each
is the marked block of the header the C itself includes.
"""
import pathlib
import re

from cffi import FFI

ROOT = pathlib.Path(__file__).resolve().parents[3]
CORE_HEADER = ROOT / "csrc" / "hgdo.h"
CORE_SOURCES = ["csrc/hgdo_controller.c", "csrc/hgdo_observer.c", "csrc/hgdo_smc.c",
                "csrc/hgdo_mixer.c"]
FW_HEADERS = [ROOT / "firmware_patch/host/include/stabilizer_types.h",
              ROOT / "firmware_patch/host/include/param.h",
              ROOT / "firmware_patch/host/include/log.h",
              ROOT / "firmware_patch/host/include/controller.h",
              ROOT / "firmware_patch/src/hgdo_adapter.h"]
FW_SOURCES = ["firmware_patch/src/hgdo_adapter.c", "firmware_patch/host/hgdo_host_clock.c"]
# Host closed-loop simulator (double precision, never on the vehicle): the plant of plant.py in
# C around controllerOutOfTree, linked into the firmware module so it drives the same adapter.
SIM_HEADER = ROOT / "sim" / "hgdo_sim.h"
SIM_SOURCES = ["sim/hgdo_sim.c"]
# Same floating-point contract as the CMake and firmware builds: no contraction into FMA, no
# errno from libm, float32 throughout.
COMPILE_ARGS = ["-std=c11", "-O2", "-ffp-contract=off", "-fno-math-errno", "-Wall",
                "-Wdouble-promotion", "-Werror=double-promotion"]


def marked_block(path: pathlib.Path, tag: str) -> str:
    """The declarations between /* <tag>_BEGIN */ and /* <tag>_END */, without comments."""
    text = path.read_text()
    match = re.search(rf"/\* {tag}_BEGIN \*/(.*)/\* {tag}_END \*/", text, re.S)
    if match is None:
        raise RuntimeError(f"{path}: {tag}_BEGIN/END markers not found")
    block = re.sub(r"/\*.*?\*/", "", match.group(1), flags=re.S)
    return re.sub(r"//[^\n]*", "", block)


# The bindings' own C: many controllers in one call (a pure addition next to the core)
MANY_HEADER = pathlib.Path(__file__).resolve().parent / "hgdo_many.h"
MANY_SOURCES = ["python/hgdo/controller/hgdo_many.c"]

ffibuilder = FFI()
ffibuilder.cdef(marked_block(CORE_HEADER, "HGDO_CDEF")
                + marked_block(MANY_HEADER, "HGDO_MANY_CDEF"))
ffibuilder.set_source(
    "hgdo._hgdo_cffi",
    '#include "hgdo.h"\n#include "hgdo_many.h"',
    # relative to the project root, where setuptools runs this script (it rejects absolute
    # source paths in a wheel build)
    sources=CORE_SOURCES + MANY_SOURCES,
    include_dirs=["csrc", "python/hgdo/controller"],
    extra_compile_args=COMPILE_ARGS,
    libraries=["m"],
)

fw_ffibuilder = FFI()
fw_ffibuilder.cdef(marked_block(CORE_HEADER, "HGDO_CDEF")
                   + "".join(marked_block(h, "HGDO_FW_CDEF") for h in FW_HEADERS)
                   + """
const hgdo_host_param_t *hgdo_host_param_table_hgdo(void);
const hgdo_host_log_t *hgdo_host_log_table_hgdo(void);
"""
                   + marked_block(SIM_HEADER, "HGDO_SIM_CDEF"))
fw_ffibuilder.set_source(
    "hgdo._hgdo_fw_cffi",
    """
#include "controller.h"
#include "param.h"
#include "log.h"
#include "hgdo_adapter.h"
#include "hgdo_sim.h"
const hgdo_host_param_t *hgdo_host_param_table_hgdo(void);
const hgdo_host_log_t *hgdo_host_log_table_hgdo(void);
""",
    sources=FW_SOURCES + CORE_SOURCES + SIM_SOURCES,
    include_dirs=["firmware_patch/host/include", "firmware_patch/src", "csrc", "sim"],
    extra_compile_args=COMPILE_ARGS,
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
    fw_ffibuilder.compile(verbose=True)
