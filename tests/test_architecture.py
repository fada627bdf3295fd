"""The import graph of deorbit_guidance and sim_node against the layers of docs/architecture.md.

An AST walk (no import is executed) over every module, imports inside functions included:
(a) no import goes to a higher layer, (b) no import cycle among modules, (c) every module has a
layer (and every row of the table still matches a module), plus the module-length rule.
Importing `a.b.c` also runs the package `a.b`'s `__init__.py`; that counts as an import of `a.b`
unless the importer lives inside `a.b` itself.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from ros_imports import is_ros, marked_ros, module_level_ros

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("deorbit_guidance", "sim_node")

# Layer of each module, by module-name prefix (the longest matching prefix wins), lowest first.
# Keep this table and the one in docs/architecture.md the same.
LAYERS: dict[str, int] = {
    # 0 foundation
    "deorbit_guidance.constants": 0, "deorbit_guidance.units": 0, "deorbit_guidance.errors": 0,
    "deorbit_guidance.budget": 0, "deorbit_guidance.share": 0, "deorbit_guidance.target_sets": 0,
    "deorbit_guidance.sequences": 0,
    # 1 contract & models
    "deorbit_guidance.interfaces": 1, "deorbit_guidance.guidance_protocol": 1, "deorbit_guidance.kepler": 1,
    "deorbit_guidance.site": 1,
    "deorbit_guidance.targets": 1, "deorbit_guidance.cases": 1, "deorbit_guidance.config": 1,
    "deorbit_guidance.ei": 1, "sim_node.gravity": 1, "sim_node.errors": 1,
    # 2 arcs & solution
    "deorbit_guidance.arc_kernels": 2, "deorbit_guidance.arcs": 2, "deorbit_guidance.perturbed": 2,
    "deorbit_guidance.solution": 2,
    # 3 shooting
    "deorbit_guidance.shooting": 3, "deorbit_guidance.guess": 3,
    # 4 planner
    "deorbit_guidance.planning": 4,
    # 5 other methods
    "deorbit_guidance.shuttle": 5, "deorbit_guidance.baselines": 5, "deorbit_guidance.convex": 5,
    # 6 cycle & plant
    "deorbit_guidance.guidance": 6, "deorbit_guidance.restart": 6, "sim_node.plant": 6, "sim_node.engine": 6,
    "sim_node.engine_errors": 6, "sim_node.dispersions": 6, "sim_node.navigation": 6,
    # 7 loop
    "deorbit_guidance.closed_loop": 7, "deorbit_guidance.open_loop": 7, "deorbit_guidance.montecarlo": 7,
    # 8 adapters
    "deorbit_guidance.nodes": 8, "deorbit_guidance.recording": 8, "sim_node.node": 8, "sim_node.nav_node": 8,
    "sim_node.fault_relay": 8,
    # 9 CLI
    "deorbit_guidance.cli": 9,
}
# The packages' own __init__ modules, matched exactly (as prefixes they would cover everything):
# deorbit_guidance/__init__.py imports nothing; sim_node/__init__.py re-exports the plant.
ROOT_LAYERS: dict[str, int] = {"deorbit_guidance": 0, "sim_node": 6}

MAX_LINES = 500


def _module_files() -> dict[str, Path]:
    """Module name -> file, for every .py under the two packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _module_files()


def layer_of(module: str) -> int | None:
    """The layer of a module name by the table (None: not assigned)."""
    if module in ROOT_LAYERS:
        return ROOT_LAYERS[module]
    best = None
    for prefix in LAYERS:
        if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best)):
            best = prefix
    return None if best is None else LAYERS[best]


def _is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def _existing(name: str) -> str | None:
    """The longest project module that `name` (a module or a name inside one) refers to."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def _targets(module: str, tree: ast.AST) -> set[tuple[str, int]]:
    """(imported project module, line) for every import statement anywhere in the module."""
    package = module if _is_package(module) else module.rpartition(".")[0]
    found: set[tuple[str, int]] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            # `from pkg import sub` imports the submodule pkg.sub when there is one
            names = [stem] + [f"{stem}.{a.name}" for a in node.names if a.name != "*"]
        for name in names:
            if name.split(".")[0] not in PACKAGES:
                continue
            target = _existing(name)
            # a module's own packages are already being imported when it runs
            if target is None or target == module or module.startswith(target + "."):
                continue
            found.add((target, node.lineno))
            # the ancestors' __init__ run too, unless the importer is inside them
            parts = target.split(".")
            for i in range(1, len(parts)):
                anc = ".".join(parts[:i])
                if anc in MODULES and not (module == anc or module.startswith(anc + ".")):
                    found.add((anc, node.lineno))
    # dynamic imports: in a module that calls importlib.import_module / __import__, a string
    # constant naming a project module counts as an import of it
    calls = {n.func.attr if isinstance(n.func, ast.Attribute) else getattr(n.func, "id", None)
             for n in ast.walk(tree) if isinstance(n, ast.Call)}
    if calls & {"import_module", "__import__"}:
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in MODULES \
                    and node.value != module:
                found.add((node.value, node.lineno))
    return found


def _graph() -> dict[str, set[tuple[str, int]]]:
    return {m: _targets(m, ast.parse(p.read_text(encoding="utf-8"), filename=str(p)))
            for m, p in MODULES.items()}


GRAPH = _graph()


def _sccs(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    out.append(sorted(comp))
    return out


# ----------------------------------------------------------------------------- the walk itself

def test_the_walk_sees_the_known_imports():
    """Guards the walker: a relative, an absolute and a function-level import are all found."""
    closed_loop = {t for t, _ in GRAPH["deorbit_guidance.closed_loop"]}
    assert "deorbit_guidance.guidance" in closed_loop          # lazy import inside fly()
    assert "sim_node.plant" in closed_loop
    assert "sim_node" in closed_loop                            # the package __init__ it runs
    assert "deorbit_guidance.constants" in {t for t, _ in GRAPH["deorbit_guidance.config"]}


def test_the_walk_sees_dynamic_imports():
    tree = ast.parse("import importlib\nmods = ['deorbit_guidance.kepler', 'no.such']\n"
                     "for m in mods:\n    importlib.import_module(m)\n")
    assert _targets("deorbit_guidance.arcs", tree) == {("deorbit_guidance.kepler", 2)}


def test_tarjan_finds_cycles():
    comps = _sccs({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()})
    assert sorted(c for c in comps if len(c) > 1) == [["a", "b", "c"]]


def test_layer_lookup_is_by_prefix():
    assert layer_of("deorbit_guidance.baselines.impulsive") == 5
    assert layer_of("deorbit_guidance.planning.solver") == 4
    assert layer_of("deorbit_guidance.cli.main") == 9
    assert layer_of("deorbit_guidance.planningx") is None
    assert layer_of("deorbit_guidance") == 0


# ----------------------------------------------------------------------------- the rules

def test_every_module_has_a_layer():
    missing = sorted(m for m in MODULES if layer_of(m) is None)
    assert not missing, "modules with no layer (add them to LAYERS and docs/architecture.md): " + \
        ", ".join(missing)


def test_every_table_row_matches_a_module():
    stale = sorted(p for p in LAYERS if not any(m == p or m.startswith(p + ".") for m in MODULES))
    assert not stale, "LAYERS rows that match no module (remove them here and in docs/architecture.md): " + \
        ", ".join(stale)


def test_no_import_goes_to_a_higher_layer():
    bad = []
    for module, targets in sorted(GRAPH.items()):
        lm = layer_of(module)
        for target, line in sorted(targets):
            lt = layer_of(target)
            if lm is not None and lt is not None and lt > lm:
                bad.append(f"{MODULES[module].relative_to(ROOT)}:{line}: {module} (layer {lm}) "
                           f"imports {target} (layer {lt})")
    assert not bad, f"{len(bad)} upward imports:\n" + "\n".join(bad)


def test_no_import_cycle():
    edges = {m: {t for t, _ in ts} for m, ts in GRAPH.items()}
    cycles = [c for c in _sccs(edges) if len(c) > 1]
    lines = []
    for comp in cycles:
        inner = sorted(f"  {m} -> {t} (line {ln})" for m in comp for t, ln in GRAPH[m] if t in comp)
        lines.append("cycle among " + ", ".join(comp) + ":\n" + "\n".join(inner))
    assert not cycles, f"{len(cycles)} import cycles:\n" + "\n".join(lines)


ROS_FREE_BELOW = 8          # layers 0-7 (core, cycle, plant, loop) import no ROS


def test_core_imports_no_ros():
    """ament_index_python (the share-file lookup of deorbit_guidance.share) is optional and not ROS's API."""
    bad = []
    for module, path in sorted(MODULES.items()):
        if (layer_of(module) or 0) >= ROS_FREE_BELOW:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else []
            bad += [f"{path.relative_to(ROOT)}:{node.lineno}: {n}" for n in names
                    if is_ros(n) and n.split(".")[0] != "ament_index_python"]
    assert not bad, "ROS imports below the adapters:\n" + "\n".join(bad)


def test_ros_packages_are_known_by_pattern():
    """Every message package and the rcl / launch / rosidl families count as ROS, nothing else."""
    for name in ("rclpy", "rclpy.qos", "rcl_interfaces.msg", "nav_msgs.msg", "diagnostic_msgs.msg",
                 "lifecycle_msgs.srv", "deorbit_msgs", "launch", "launch_ros.actions", "rosidl_runtime_py"):
        assert is_ros(name), name
    for name in ("numpy", "scipy.integrate", "deorbit_guidance.nodes", "yaml", "mcap_ros2"):
        assert not is_ros(name), name


# ----------------------------------------------------------------------------- package rules
# The plant is independent of the guidance (issue 27): sim_node uses only the contract, the
# constants, the case catalogue (a case is how the plant is told its initial state: a name and
# a conic, data rather than guidance), the EI formulas, the share-file lookup (its dispersion
# spec) and the shared ROS helpers, besides its own modules.
SIM_NODE_MAY_IMPORT = {"deorbit_guidance", "deorbit_guidance.interfaces", "deorbit_guidance.constants",
                       "deorbit_guidance.cases", "deorbit_guidance.ei", "deorbit_guidance.share",
                       "deorbit_guidance.nodes", "deorbit_guidance.nodes.executor", "deorbit_guidance.nodes.qos",
                       "deorbit_guidance.nodes.descriptors"}
# ... and nothing the plant loads, directly or not, is guidance configuration, planner or cycle
PLANT_NEVER_LOADS = ("deorbit_guidance.guidance", "deorbit_guidance.closed_loop", "deorbit_guidance.config",
                     "deorbit_guidance.planning", "deorbit_guidance.solution")
# Only what flies our plant imports sim_node: the in-process loop, the open-loop reference (in
# the plant's gravity), Monte Carlo, the CLI and the replay of a recorded run.
MAY_IMPORT_SIM_NODE = ("deorbit_guidance.closed_loop", "deorbit_guidance.open_loop", "deorbit_guidance.montecarlo",
                       "deorbit_guidance.cli", "deorbit_guidance.recording.replay")


def _under(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def test_sim_node_imports_only_the_contract_constants_ei_and_ros_helpers():
    bad = [f"{MODULES[m].relative_to(ROOT)}:{line}: {m} imports {t}"
           for m, ts in sorted(GRAPH.items()) if _under(m, ("sim_node",))
           for t, line in sorted(ts) if not _under(t, ("sim_node",)) and t not in SIM_NODE_MAY_IMPORT]
    assert not bad, "sim_node imports outside its allowed modules:\n" + "\n".join(bad)


def test_the_plant_loads_no_guidance_configuration_or_cycle():
    edges = {m: {t for t, _ in ts} for m, ts in GRAPH.items()}
    for start in sorted(m for m in MODULES if _under(m, ("sim_node",))):
        seen: set[str] = set()
        todo = [start]
        while todo:
            for t in edges.get(todo.pop(), ()):
                if t not in seen:
                    seen.add(t)
                    todo.append(t)
        loaded = sorted(t for t in seen if _under(t, PLANT_NEVER_LOADS))
        assert not loaded, f"{start} loads {', '.join(loaded)}"


def test_the_guidance_side_imports_nothing_from_sim_node():
    bad = [f"{MODULES[m].relative_to(ROOT)}:{line}: {m} imports {t}"
           for m, ts in sorted(GRAPH.items()) if _under(m, ("deorbit_guidance",)) and not _under(m, MAY_IMPORT_SIM_NODE)
           for t, line in sorted(ts) if _under(t, ("sim_node",))]
    assert not bad, "guidance-side imports of the plant:\n" + "\n".join(bad)


def test_the_package_rules_see_a_violation():
    """Guards the rules: today's loop does import the plant, and neither list lets the cycle in."""
    assert any(_under(t, ("sim_node",)) for t, _ in GRAPH["deorbit_guidance.closed_loop"])
    assert not _under("deorbit_guidance.guidance", MAY_IMPORT_SIM_NODE)
    assert not _under("deorbit_guidance.nodes.guidance_node", MAY_IMPORT_SIM_NODE)
    assert "deorbit_guidance.config" not in SIM_NODE_MAY_IMPORT


# ----------------------------------------------------------------------------- the doc's table

def _doc_layers() -> tuple[dict[str, int], dict[str, int]]:
    """(LAYERS, ROOT_LAYERS) as docs/architecture.md's table states them: its module column,
    `.x` short for the package of the name before it, "the package `p` itself" a root row."""
    table: dict[str, int] = {}
    roots: dict[str, int] = {}
    for line in (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0][:1].isdigit():
            continue
        layer = int(cells[0].split()[0])
        base = ""
        for m in re.finditer(r"(the package )?`([\w.]+)`", cells[1]):
            name = m.group(2)
            if name.startswith("."):
                name = base + name
            base = name.split(".")[0]
            (roots if m.group(1) else table)[name] = layer
    return table, roots


def test_the_doc_table_is_layers():
    table, roots = _doc_layers()
    assert roots == ROOT_LAYERS
    missing = sorted(set(LAYERS) - set(table))
    extra = sorted(set(table) - set(LAYERS))
    moved = sorted(f"{m}: doc {table[m]}, LAYERS {LAYERS[m]}" for m in set(table) & set(LAYERS)
                   if table[m] != LAYERS[m])
    assert not (missing or extra or moved), (f"docs/architecture.md vs LAYERS: not in the doc {missing}, "
                                             f"not in LAYERS {extra}, other layer {moved}")


# ----------------------------------------------------------------------------- the ros marker

@pytest.mark.parametrize("path", sorted((ROOT / "tests").glob("test_*.py")), ids=lambda p: p.name)
def test_a_test_file_that_imports_ros_at_its_top_is_marked_ros(path):
    """So that `-m "not ros"` does not collect it at all (tests/conftest.py), without the wheels too."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    ros = module_level_ros(tree)
    assert not ros or marked_ros(tree), (f"{path.name} imports {', '.join(sorted(set(ros)))} at module level: "
                                         "give it `pytestmark = pytest.mark.ros`")


def test_the_marker_check_sees_an_unmarked_file():
    bare = ast.parse("import rclpy\nfrom nav_msgs.msg import Path\n")
    assert module_level_ros(bare) == ["rclpy", "nav_msgs.msg"] and not marked_ros(bare)
    guarded = ast.parse("import pytest\nmsgs = pytest.importorskip('deorbit_msgs.msg')\n"
                        "pytestmark = [pytest.mark.slow, pytest.mark.ros]\ndef f():\n    import rclpy\n")
    assert module_level_ros(guarded) == ["deorbit_msgs.msg"] and marked_ros(guarded)


# ----------------------------------------------------------------------------- module length

def _length_files() -> list[Path]:
    files = list(MODULES.values())
    for extra in ("validation", "benchmarks", "scripts"):
        files += sorted((ROOT / extra).rglob("*.py"))
    return files


@pytest.mark.parametrize("path", _length_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_module_length_has_a_reason(path):
    """Over MAX_LINES lines only with a line starting "Length:" in the module docstring."""
    text = path.read_text(encoding="utf-8")
    n = text.count("\n")
    if n <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(text)) or ""
    assert any(line.strip().startswith("Length:") for line in doc.splitlines()), (
        f"{path.relative_to(ROOT)} has {n} lines (> {MAX_LINES}); split it, or give the reason in a "
        f"'Length: ...' line of its docstring")
