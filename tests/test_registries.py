"""The target-set and burn-sequence registries (deorbit_guidance/target_sets.py, sequences.py).

Each set or sequence is one entry that says what it can do; every other module asks the entry.
`test_no_module_compares_a_set_or_sequence_name` parses the source of deorbit_guidance and
sim_node and fails on any comparison against a set or sequence name (or an arc letter of one)
outside the two registries.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance import sequences as sq
from deorbit_guidance import target_sets as ts
from deorbit_guidance.config import SEQUENCE_CHOICES, ConfigError, GuidanceConfig
from deorbit_guidance.planning import AUTO_CANDIDATES
from deorbit_guidance.targets import SET_NAMES, TargetSpec, TerminalConditions

ROOT = Path(__file__).resolve().parents[1]
REGISTRIES = {ROOT / "deorbit_guidance" / "target_sets.py", ROOT / "deorbit_guidance" / "sequences.py"}
PATTERN = re.compile(r"^[BC]+$")            # a sequence name, or an arc letter of one
STRING_METHODS = ("startswith", "endswith", "count", "index", "find", "rfind", "removeprefix", "split")


def _is_name(s) -> bool:
    return isinstance(s, str) and (s in ts.TARGET_SETS or s == sq.AUTO or bool(PATTERN.match(s)))


def _names_in(node) -> list[str]:
    """The set/sequence names a constant or a literal tuple/list/set/dict keys hold."""
    if isinstance(node, ast.Constant):
        return [node.value] if _is_name(node.value) else []
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [e.value for e in node.elts if isinstance(e, ast.Constant) and _is_name(e.value)]
    return []


def name_comparisons(source: str) -> list[tuple[int, str]]:
    """(line, name) of every comparison against a set or sequence name in a module's source:
    ==, !=, in, not in with a name (or a literal collection of names) on either side, a string
    method (startswith, endswith, count, ...) given a name, and a dict literal keyed by names."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            for side in [node.left, *node.comparators]:
                found += [(node.lineno, n) for n in _names_in(side)]
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in STRING_METHODS:
            for arg in node.args:
                found += [(node.lineno, n) for n in _names_in(arg)]
        elif isinstance(node, ast.Dict):
            found += [(node.lineno, k.value) for k in node.keys
                      if isinstance(k, ast.Constant) and _is_name(k.value)]
    return found


def _sources() -> list[Path]:
    return [p for pkg in ("deorbit_guidance", "sim_node") for p in sorted((ROOT / pkg).rglob("*.py"))
            if p not in REGISTRIES]


def test_no_module_compares_a_set_or_sequence_name():
    bad = [f"{p.relative_to(ROOT)}:{line}: {name!r}" for p in _sources()
           for line, name in name_comparisons(p.read_text())]
    assert not bad, ("compare against a registry entry's attributes (target_sets.TARGET_SETS, "
                     "sequences.sequence(...)), not its name:\n" + "\n".join(bad))


@pytest.mark.parametrize("code", [
    'if spec.name in ("set1", "set3"): pass',
    'ok = config.targets.name not in ("set2", "set4")',
    'first = seq[0] == "C" and len(seq) > 1',
    'end = seq.endswith("B")',
    'n = {"set1": 4, "line": 2}.get(name, 3)',
    'x = sequence != "auto"',
    'burns = [c == "B" for c in seq]',
    'y = "B" in seq',
    'z = seq in ("BC", "CBC")',
])
def test_the_scan_sees_name_comparisons(code):
    assert name_comparisons(code)


@pytest.mark.parametrize("code", [
    'a = Solver(cfg, "BC", unit)',
    'b = sequences.sequence(seq).coast_first',
    'c = plot(x, color="C0")',
    'd = spec.set.fixes_range',
])
def test_the_scan_passes_uses_of_names(code):
    assert not name_comparisons(code)


# --- target sets ----------------------------------------------------------------------------
def test_target_sets_are_the_public_names():
    assert SET_NAMES == tuple(ts.TARGET_SETS) == ("set1", "set2", "set3", "set4", "set5", "line")
    assert all(ts.TARGET_SETS[n].name == n for n in ts.TARGET_SETS)


@pytest.mark.parametrize("name, k, site, fixes, functions, ideal", [
    ("set1", 4, True, False, True, True), ("set2", 4, True, True, False, False),
    ("set3", 3, True, False, True, True), ("set4", 3, True, True, False, False),
    ("set5", 3, False, False, False, True), ("line", 2, False, False, False, False)])
def test_target_set_capabilities(name, k, site, fixes, functions, ideal):
    s = ts.TARGET_SETS[name]
    assert (s.n_constraints, s.uses_site, s.fixes_range, s.targeting_functions, s.has_ideal) == \
        (k, site, fixes, functions, ideal)
    assert s.transversality_rows == 6 - k
    assert s.two_branches == functions
    assert s.pinnable == (not fixes)


@pytest.mark.parametrize("name", list(ts.TARGET_SETS))
def test_terminal_conditions_have_the_entrys_count(name):
    spec = TargetSpec(name=name)
    term = TerminalConditions(spec, 7800.0, u_hac=[1.0, 0.0, 0.0])
    r = np.array([[0.1, 1.01, 0.02]])
    v = np.array([[-0.9, 0.05, 0.3]])
    psi, grad = term.psi_grad(r, v)
    assert psi.shape == (1, ts.TARGET_SETS[name].n_constraints) == grad.shape[::2]
    assert spec.set is ts.TARGET_SETS[name]


def test_unknown_target_set_is_refused_with_the_choices():
    with pytest.raises(ValueError, match="set1, set2"):
        ts.target_set("set9")
    with pytest.raises(ValueError, match="unknown target set"):
        TargetSpec(name="set9")


# --- sequences ------------------------------------------------------------------------------
def test_sequence_lists_come_from_the_registry():
    assert sq.NAMES == ("BC", "CBC", "BCB", "BCBC")
    assert SEQUENCE_CHOICES == sq.NAMES + ("auto",) == sq.CHOICES
    assert AUTO_CANDIDATES == ("CBC", "BC", "BCB", "BCBC") == sq.AUTO_CANDIDATES


@pytest.mark.parametrize("name, kinds, burns, coast_first, ends_burn, inner", [
    ("B", ("burn",), 1, False, True, "B"),
    ("BC", ("burn", "coast"), 1, False, False, "BC"),
    ("CBC", ("coast", "burn", "coast"), 1, True, False, "BC"),
    ("BCB", ("burn", "coast", "burn"), 2, False, True, "BCB"),
    ("BCBC", ("burn", "coast", "burn", "coast"), 2, False, False, "BCBC"),
    ("C", ("coast",), 0, False, False, "C"),            # a flown plan's remainder: pattern only
    ("CB", ("coast", "burn"), 1, True, True, "B")])
def test_sequence_arcs(name, kinds, burns, coast_first, ends_burn, inner):
    s = sq.sequence(name)
    assert s.kinds == kinds and s.n_arcs == len(name)
    assert s.burns == tuple(k == "burn" for k in kinds) and s.n_burns == burns
    assert (s.coast_first, s.ends_with_burn, s.inner) == (coast_first, ends_burn, inner)
    assert sq.from_kinds(kinds) == name


def test_sequence_capabilities():
    s = sq.sequence
    assert s("BC").cold_end == "B" and s("BCBC").bound == "BCB"
    assert [n for n in sq.SEQUENCES if s(n).cold_end or s(n).bound] == ["BC", "BCBC"]
    assert [n for n in sq.SEQUENCES if s(n).seeded] == ["BC", "CBC"]
    assert [n for n in sq.SEQUENCES if s(n).convex] == ["BC", "CBC"]
    assert [n for n in sq.SEQUENCES if s(n).cold_fallback] == ["BC"]
    assert s("BC").cold_pitches == (0.0, 0.15, -0.15) and s("CBC").cold_pitches == ()
    assert s("CBC").guess.lead_coast and not s("BC").guess.lead_coast
    assert s("BCB").guess.perigees == (1.012, 1.006, 1.0)
    assert s("BCBC").guess.perigees == (1.035, 1.027, 1.02, 1.012)
    assert s("C").guess is None and not s("C").configurable


def test_from_kinds_of_no_burn_is_empty():
    assert sq.from_kinds(()) == "" and sq.from_kinds(("coast",), need_burn=True) == ""


@pytest.mark.parametrize("bad", ["", "BX", "auto", "bc"])
def test_bad_sequence_is_refused(bad):
    with pytest.raises(ValueError, match="sequence"):
        sq.sequence(bad)


def test_auto_is_no_sequence_but_a_choice():
    assert sq.is_auto("auto") and not sq.is_auto("CBC")
    assert GuidanceConfig(sequence="auto").sequence == "auto"
    with pytest.raises(ConfigError, match="BC, CBC, BCB, BCBC, auto"):
        GuidanceConfig(sequence="CB")

