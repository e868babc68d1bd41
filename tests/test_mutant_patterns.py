"""The mutation run's patterns stay valid: every mutant in tools/mutants.py must match its
source text exactly once. A refactor that moves the mutated code would otherwise be found only
by the next (25-minute) mutation run, as a stale mutant that tests nothing."""
import importlib.util
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _mutants_module():
    spec = importlib.util.spec_from_file_location("hgdo_mutants", ROOT / "tools" / "mutants.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_every_mutant_pattern_matches_exactly_once():
    mutants = _mutants_module()
    assert len(mutants.MUTANTS) >= 40  # the list itself loaded, not an empty stand-in
    assert mutants.check_patterns(ROOT, mutants.MUTANTS) == []


def test_a_moved_pattern_is_reported(tmp_path):
    # the check can fail: a copy of the tree with one mutated line edited away reports it
    mutants = _mutants_module()
    first = mutants.MUTANTS[0]
    rel, old, _ = first.edits[0]
    for path in {p for mu in mutants.MUTANTS for p, _, _ in mu.edits}:
        dest = tmp_path / path
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text((ROOT / path).read_text())
    target = tmp_path / rel
    target.write_text(target.read_text().replace(old, old + "\n/* moved */" + old))
    problems = mutants.check_patterns(tmp_path, [first])
    assert len(problems) == 1 and first.name in problems[0]
