"""Source rules of the C core (csrc/): float32 only, no heap, no firmware headers.

The Cortex-M4 check (tools/check_target_object.py) proves the compiled result has no double
helper and no static state; this reads the sources for what a compiler would accept silently.
"""
import pathlib
import re

CSRC = pathlib.Path(__file__).resolve().parents[1] / "csrc"
SOURCES = sorted(CSRC.glob("*.[ch]"))


def code_of(path):
    """Source text without comments and string literals."""
    text = path.read_text()
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)


def test_sources_found():
    names = {p.name for p in SOURCES}
    assert {"hgdo.h", "hgdo_controller.c", "hgdo_observer.c", "hgdo_smc.c",
            "hgdo_mixer.c"} <= names


def test_no_double_anywhere():
    for path in SOURCES:
        assert not re.search(r"\bdouble\b", code_of(path)), path.name


# a decimal literal (with a point or an exponent) not followed by f/F is a double
DOUBLE_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*|\.\d+|\d+(?=[eE]))([eE][+-]?\d+)?(?![\w.])")


def test_the_literal_rule_catches_doubles():
    assert [m.group(0) for m in DOUBLE_LITERAL.finditer("x = 0.5 + 2. * 1e-3 + .25;")] == \
        ["0.5", "2.", "1e-3", ".25"]
    assert not DOUBLE_LITERAL.search("x = 0.5f + 2.f * 1e-3f + .25F + a1.b + 10 + 0x1e;")


def test_every_floating_literal_has_an_f_suffix():
    for path in SOURCES:
        for line_no, line in enumerate(code_of(path).splitlines(), 1):
            hits = [m.group(0) for m in DOUBLE_LITERAL.finditer(line)]
            assert not hits, f"{path.name}:{line_no}: double literal(s) {hits}: {line.strip()}"


def test_no_heap_and_no_double_libm():
    banned = re.compile(r"\b(malloc|calloc|realloc|free|sin|cos|tan|atan2|sqrt|exp|expm1|fabs|"
                        r"floor|pow|hypot|fmin|fmax)\s*\(")
    for path in SOURCES:
        match = banned.search(code_of(path))
        assert match is None, f"{path.name}: {match.group(0)}"


def test_core_includes_only_its_own_and_standard_headers():
    own = {p.name for p in CSRC.glob("*.h")}  # hgdo.h, hgdo_internal.h, hgdo_modules.h, ...
    assert {"hgdo.h", "hgdo_internal.h", "hgdo_modules.h", "hgdo_fastmath.h"} <= own
    allowed = own | {"stdint.h", "stddef.h", "math.h"}
    for path in SOURCES:
        for inc in re.findall(r'#include\s*[<"]([^>"]+)[>"]', path.read_text()):
            assert inc in allowed, f"{path.name} includes {inc}"
