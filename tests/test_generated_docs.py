"""The documents cite only repository modules and files that exist (issue 29, item 6).

Generated documents (docs/*.md, the JSON/text tables beside them, README.md, bags/README.md)
quote commands and module paths; when a module moves or is deleted they keep citing it. This
scans them, without importing anything, for
  - repository paths: `deorbit_guidance/foo.py`, `validation/bar.py`, `tests/test_x.py`, `scripts/...`
  - dotted module names: `python -m validation.x`, `deorbit_guidance.planning.x`, and
    `module.name` references, whose name must be defined at the top of that module
and fails on every one that does not resolve, with the document and line.
"""
from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted(p for p in (ROOT / "docs").rglob("*") if p.suffix in (".md", ".txt", ".json")) + [
    ROOT / "README.md", ROOT / "bags" / "README.md"]
PATH_ROOTS = ("deorbit_guidance", "validation", "sim_node", "benchmarks", "tests", "scripts", "launch",
              "config", "examples", "msg_defs")
PACKAGES = ("deorbit_guidance", "validation", "sim_node", "benchmarks")
PATH_RE = re.compile(r"(?<![\w/.\-])((?:%s)/[\w./\-]*)" % "|".join(PATH_ROOTS))
DOTTED_RE = re.compile(r"(?<![\w./\-])((?:%s)(?:\.\w+)+)" % "|".join(PACKAGES))
FILE_SUFFIXES = {"md", "json", "txt", "csv", "png", "parquet", "py", "sh", "yaml", "mcap", "html"}
# names in the documents that stand for "any module", not a module
PLACEHOLDERS = {"deorbit_guidance.x"}


def _module_file(parts: list[str]) -> Path | None:
    base = ROOT.joinpath(*parts)
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


@functools.cache
def _top_names(path: Path) -> frozenset:
    """Names bound at the top of a module (defs, classes, assignments, imports)."""
    names: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return frozenset(names)


def dotted_problem(ref: str) -> str | None:
    """Why `ref` (a.b.c, a module or module.name) does not resolve, or None."""
    parts = ref.split(".")
    if parts[-1] in FILE_SUFFIXES or ref in PLACEHOLDERS:   # a file name (validation.md), a placeholder
        return None
    depth = max((i for i in range(1, len(parts) + 1) if _module_file(parts[:i]) is not None), default=0)
    if depth == len(parts):
        return None
    if depth < 2 and len(parts) > 1 and not (depth == 1 and parts[1] in _top_names(_module_file(parts[:1]))):
        return f"no module {'.'.join(parts[:2])}"
    mod = _module_file(parts[:depth])
    assert mod is not None
    if parts[depth] not in _top_names(mod):
        return f"{'.'.join(parts[:depth])} ({mod.relative_to(ROOT)}) defines no {parts[depth]}"
    return None


def path_problem(ref: str) -> str | None:
    """Why the repository path `ref` does not exist, or None (globs and templates are skipped)."""
    ref = ref.rstrip(".-")
    if any(c in ref for c in "*{<"):
        return None
    return None if (ROOT / ref).exists() else f"no file {ref}"


def stale_references(text: str) -> list[tuple[int, str, str]]:
    out = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for m in PATH_RE.finditer(line):
            why = path_problem(m.group(1))
            if why:
                out.append((lineno, m.group(1), why))
        for m in DOTTED_RE.finditer(line):
            why = dotted_problem(m.group(1))
            if why:
                out.append((lineno, m.group(1), why))
    return out


def test_documents_cite_only_existing_modules_and_files():
    """Every module and file path a document names exists (and module.name is defined)."""
    bad = [f"{doc.relative_to(ROOT)}:{n}: `{ref}`: {why}"
           for doc in DOCS for n, ref, why in stale_references(doc.read_text(errors="replace"))]
    assert not bad, "documents cite modules/files that do not exist:\n" + "\n".join(bad)


def test_the_scan_finds_stale_references():
    """The scanner itself: deleted paths, modules and names are reported; live ones are not."""
    text = ("see `validation/open_loop.py` and `python -m validation.no_such_job`,\n"
            "`deorbit_guidance.planning.no_such_module`, `deorbit_guidance.closed_loop.no_such_name`;\n"
            "fine: `deorbit_guidance/open_loop.py`, `python -m validation.faults`, `sim_node.plant.Plant`,\n"
            "`deorbit_guidance.planning.outer_loop`, docs/validation.md, validation.md, `tests/`.\n")
    found = [(n, ref) for n, ref, _ in stale_references(text)]
    assert found == [(1, "validation/open_loop.py"), (1, "validation.no_such_job"),
                     (2, "deorbit_guidance.planning.no_such_module"),
                     (2, "deorbit_guidance.closed_loop.no_such_name")]
