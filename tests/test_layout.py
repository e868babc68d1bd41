"""The package layout: no import circle between hgdo's modules (module-level or inside
functions), no module over the line budget without a stated reason, every subpackage says
what it owns and may import, and the old flat module paths are the new modules themselves."""
import ast
import importlib
import pathlib

import pytest

import hgdo

# the checkout's sources (the tests run from a checkout; hgdo itself may be installed)
ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "python" / "hgdo"
MAX_LINES = 600
# modules allowed over MAX_LINES, each with its reason
LONG_MODULES = {
    "hgdo.controller.reference": "one float64 model of every equation of the core, kept in "
                                 "one file to read side by side with csrc/",
    "hgdo.simulation.plant": "the rigid body, motors, sensing and their realism terms that "
                             "sim/hgdo_sim.c mirrors line by line",
    "hgdo.bench": "the benchmark's build, emulation and report steps in one place",
}


def module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def all_modules():
    return {module_name(p): p for p in PACKAGE.rglob("*.py")
            if p.name != "_build_cffi.py"}


def resolve(importer: str, is_package: bool, node) -> list:
    """The hgdo modules an import statement names, with old flat paths mapped to new ones."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = importer.split(".") if is_package else importer.split(".")[:-1]
        if node.level:
            base = base[:len(base) - node.level + 1]
            mod = ".".join(base + ([node.module] if node.module else []))
        else:
            mod = node.module
        names = [mod] + [f"{mod}.{a.name}" for a in node.names]
    out = []
    for name in names:
        head, _, tail = name.partition(".")
        if head != "hgdo":
            continue
        first = tail.split(".")[0]
        if first in hgdo.OLD_PATHS:
            name = "hgdo." + hgdo.OLD_PATHS[first] + tail[len(first):]
        out.append(name)
    return out


def import_graph():
    modules = all_modules()
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for target in resolve(name, path.name == "__init__.py", node):
                    # "from hgdo.x import y": y may be a module or a name in x
                    while target and target not in modules:
                        target = target.rpartition(".")[0]
                    if target and target != name and not name.startswith(target + "."):
                        deps.add(target)
        graph[name] = deps
    return graph


def find_cycle(graph):
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == "open":
                return stack[stack.index(dep):] + [dep]
            if dep not in state:
                found = visit(dep)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_no_import_circle_between_hgdo_modules():
    graph = import_graph()
    # the walk sees the imports it must (a circle-free graph that saw nothing proves nothing)
    assert "hgdo.simulation.closed_loop" in graph["hgdo.simulation.fastsim"]
    assert "hgdo.controller.params" in graph["hgdo.controller.core"]
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_planted_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}
    assert find_cycle(graph) == ["a", "b", "c", "a"]


def test_the_old_circles_are_gone():
    graph = import_graph()
    assert "hgdo.controller.core" not in graph["hgdo.controller.params"]
    assert not any(dep.startswith("hgdo.cli") or dep.endswith("paper")
                   for dep in graph["hgdo.simulation.closed_loop"])


def test_lower_layers_do_not_import_higher_ones():
    graph = import_graph()
    for name, deps in graph.items():
        if name.startswith("hgdo.controller"):
            assert all(d.startswith("hgdo.controller") or d == "hgdo" for d in deps), (name, deps)
        if name.startswith("hgdo.simulation"):
            allowed = ("hgdo.controller", "hgdo.simulation", "hgdo.crazyflie.firmware")
            assert all(d.startswith(allowed) or d in ("hgdo", "hgdo.crazyflie")
                       for d in deps), (name, deps)
        if name in ("hgdo.crazyflie.firmware", "hgdo.bench"):
            assert all(d.startswith("hgdo.controller") or d in ("hgdo", "hgdo.crazyflie")
                       for d in deps), (name, deps)
        if name.startswith("hgdo.crazyflie"):
            assert not any(d.startswith("hgdo.cli") and d != "hgdo.cli.common"
                           for d in deps if not name.endswith("__main__")), (name, deps)


def test_modules_stay_under_the_line_budget_or_say_why():
    for name, path in all_modules().items():
        lines = len(path.read_text().splitlines())
        if name in LONG_MODULES:
            assert lines > MAX_LINES, f"{name} is short now: drop it from LONG_MODULES"
        else:
            assert lines <= MAX_LINES, f"{name}: {lines} lines (budget {MAX_LINES})"


@pytest.mark.parametrize("sub", ["controller", "simulation", "crazyflie", "crazyflie.sitl",
                                 "crazyflie.fly", "cli"])
def test_every_subpackage_says_what_it_owns_and_may_import(sub):
    doc = importlib.import_module(f"hgdo.{sub}").__doc__
    assert doc and "import" in doc and len(doc) > 200


@pytest.mark.parametrize("old, new", sorted(hgdo.OLD_PATHS.items()))
def test_old_flat_paths_are_the_new_modules(old, new):
    assert importlib.import_module(f"hgdo.{old}") is importlib.import_module(f"hgdo.{new}")


def test_the_readme_layout_table_names_every_module_where_it_lives():
    readme = (ROOT / "README.md").read_text()
    rows = {line.split("|")[1].strip().strip("`"): line.split("|")[2]
            for line in readme.splitlines() if line.startswith("| `python/hgdo/")}
    assert "python/hgdo/controller/" in rows and "python/hgdo/cli/" in rows
    for path in rows:
        assert (ROOT / path).exists(), path
    for name, path in all_modules().items():
        if path.name in ("__init__.py", "__main__.py") or path.parent == PACKAGE:
            continue
        row = rows.get(f"python/hgdo/{path.parent.relative_to(PACKAGE).parts[0]}/")
        assert row is not None and f"`{path.stem}`" in row, f"{name} is not in the README's table"


def test_old_flat_paths_are_attributes_of_hgdo_too():
    assert hgdo.core is importlib.import_module("hgdo.controller.core")
    assert hgdo.plant is importlib.import_module("hgdo.simulation.plant")
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        hgdo.nothing
