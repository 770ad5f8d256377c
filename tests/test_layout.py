"""The code's layout holds: each stage of study/ imports only the stages below it, no module imports another in a
cycle (lazy imports inside functions included: they are arrows all the same), and agent/ never imports study/.

The stages, lowest first, as docs/architecture.md draws them. A module's stage is its folder; the cross-cutting
leaves (errors, names, console, clock) sit below every stage, and the entry points (the command line and the
notebook face, ``study.results``) above them all.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("leaves", "grid", "journal", "store", "read", "job", "launch", "reports", "entry")
LEAVES = {"study", "study.errors", "study.names", "study.console", "study.clock"}
ENTRY = {"study.cli", "study.__main__", "study.results"}


@functools.cache
def modules() -> dict[str, Path]:
    found = {}
    for package in ("study", "agent"):
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _resolved(name: str, known) -> str | None:
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str, path: Path, known) -> set[str]:
    """The modules ``module`` imports, anywhere in its body: ``from P import m`` of a submodule ``m`` is an
    arrow to ``P.m`` (what Python loads for it), of any other name an arrow to ``P``."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for name in names:
            target = _resolved(name, known)
            if target and target != module:
                found.add(target)
    return found


@functools.cache
def graph() -> nx.DiGraph:
    known = modules()
    g = nx.DiGraph()
    g.add_nodes_from(known)
    for module, path in known.items():
        g.add_edges_from((module, target) for target in imports(module, path, known))
    return g


def stage(module: str) -> int | None:
    """The stage's rank (0 lowest), None for agent/."""
    if not module.startswith("study"):
        return None
    if module in LEAVES:
        return 0
    if module in ENTRY or module.startswith("study.commands"):
        return len(STAGES) - 1
    return STAGES.index(module.split(".")[1])


def test_every_module_of_study_is_in_a_stage():
    strays = [m for m in modules() if m.startswith("study") and stage(m) is None]
    assert strays == []


def test_no_stage_imports_a_stage_above_it():
    upward = sorted(f"{a} -> {b}" for a, b in graph().edges
                    if stage(a) is not None and stage(b) is not None and stage(b) > stage(a))
    assert upward == []


def test_agent_never_imports_study():
    assert sorted(f"{a} -> {b}" for a, b in graph().edges if a.startswith("agent") and b.startswith("study")) == []


def test_no_module_imports_itself_through_others():
    cycles = sorted(sorted(c) for c in nx.strongly_connected_components(graph()) if len(c) > 1)
    assert cycles == []


def test_the_checker_sees_an_upward_arrow_and_a_cycle(tmp_path):
    """The rules are not vacuous: a store module importing the launcher is an upward arrow, two modules
    importing each other a cycle."""
    assert stage("study.store.ingest") < stage("study.launch.launcher")
    known = {"study.a", "study.a.x", "study.a.y"}
    x, y = tmp_path / "x.py", tmp_path / "y.py"
    x.write_text("def f():\n    from study.a import y\n")
    y.write_text("from study.a.x import f\n")
    g = nx.DiGraph([("study.a.x", t) for t in imports("study.a.x", x, known)]
                   + [("study.a.y", t) for t in imports("study.a.y", y, known)])
    assert [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1] == [["study.a.x", "study.a.y"]]


MAX_MODULE_LINES, MAX_FUNCTION_LINES = 400, 60


def sizes() -> tuple[list[str], list[str]]:
    """The modules over MAX_MODULE_LINES lines and the functions over MAX_FUNCTION_LINES, in study/ and agent/."""
    long_modules, long_functions = [], []
    for module, path in modules().items():
        text = path.read_text()
        if text.count("\n") > MAX_MODULE_LINES:
            long_modules.append(module)
        for node in ast.walk(ast.parse(text)):
            is_function = isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            if is_function and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                long_functions.append(f"{module}.{node.name}")
    return sorted(long_modules), sorted(long_functions)


def test_modules_and_functions_are_short_enough_to_read_in_one_sitting():
    assert sizes() == ([], [])
