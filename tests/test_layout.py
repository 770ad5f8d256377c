"""The code's layout holds: each stage of study/ imports only the stages below it, no module imports another in a
cycle (lazy imports inside functions included: they are arrows all the same), and agent/ never imports study/.

The stages, lowest first, as docs/architecture.md draws them. A module's stage is its folder; the cross-cutting
leaves (errors, names, console) sit below every stage, and the entry points (the command line and the notebook
face, ``study.results``) above them all.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("leaves", "grid", "journal", "store", "read", "job", "launch", "reports", "entry")
LEAVES = {"study", "study.errors", "study.names", "study.console"}
ENTRY = {"study.cli", "study.__main__", "study.results"}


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


UPWARD_TO_MEND = [  # being mended: each entry goes when its arrow does; none may be added
    "study.read.claims -> study.launch.adaptive",
    "study.read.claims -> study.reports.findings",
    "study.read.claims -> study.reports.registry",
    "study.read.claims -> study.reports.render",
]
CYCLES_TO_MEND = [  # being mended, likewise
    ["agent.augment", "agent.augment.common", "agent.augment.fusion", "agent.augment.geometric", "agent.augment.hd",
     "agent.augment.ops", "agent.augment.photometric", "agent.augment.resample", "agent.config", "agent.plugins"],
    ["agent.carla", "agent.envs"],
    ["study.cli", "study.commands.runs"],
    ["study.job.simulate", "study.launch.adaptive", "study.launch.calibration", "study.launch.launcher",
     "study.read.claims", "study.reports.evaluation", "study.reports.fidelity", "study.reports.findings",
     "study.reports.illustrations", "study.reports.registry", "study.reports.render", "study.reports.setup",
     "study.reports.site"],
]


def test_no_stage_imports_a_stage_above_it():
    upward = sorted(f"{a} -> {b}" for a, b in graph().edges
                    if stage(a) is not None and stage(b) is not None and stage(b) > stage(a))
    assert upward == UPWARD_TO_MEND


def test_agent_never_imports_study():
    assert sorted(f"{a} -> {b}" for a, b in graph().edges if a.startswith("agent") and b.startswith("study")) == []


def test_no_module_imports_itself_through_others():
    cycles = sorted(sorted(c) for c in nx.strongly_connected_components(graph()) if len(c) > 1)
    assert cycles == CYCLES_TO_MEND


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
