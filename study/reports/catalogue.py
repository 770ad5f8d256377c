"""The catalogue of the report's artifacts: it imports every artifact module (:mod:`study.reports.artifacts`;
each registers its artifacts with :func:`study.reports.artifact.artifact` on import) and finds an artifact by
its label, its file stem or its finding."""

from __future__ import annotations

from collections.abc import Callable

from agent.errors import ConfigError
from study.reports.artifact import ARTIFACTS, STUDY_ARTIFACTS, Artifact
from study.reports.artifacts import (
    evaluation,
    fidelity,  # noqa: F401 - registers the per-study artifacts
    findings,
    hardness_probes,
    illustrations,
    setup,
    type_diversity,
)

MODULES = (evaluation, findings, type_diversity, hardness_probes, illustrations, setup)
"""The paper's artifact modules, in the order the index lists their artifacts."""


def study_artifacts(study: str) -> list[Callable]:
    """The per-study artifacts of ``study`` (their modules register themselves on import)."""
    return STUDY_ARTIFACTS.get(study, [])


def load_all() -> dict[str, Artifact]:
    """Every artifact (their modules, imported above, register themselves), in one order whatever imported a
    module first: the order of :data:`MODULES`, then each module's own order of registration."""
    modules = [m.__name__ for m in MODULES]

    def rank(label: str) -> int:
        module = ARTIFACTS[label].func.__module__
        return modules.index(module) if module in modules else len(modules)

    if list(ARTIFACTS) != (order := sorted(ARTIFACTS, key=rank)):
        reordered = {k: ARTIFACTS[k] for k in order}  # sorted() is stable: each module keeps its own order
        ARTIFACTS.clear()
        ARTIFACTS.update(reordered)
    return ARTIFACTS


def lookup(name: str, kind: str | None = None) -> Artifact:
    """An artifact by its LaTeX label or its file stem (case-insensitive)."""
    arts = load_all()
    wanted = name.strip().lower()
    for a in arts.values():
        if (kind is None or a.kind == kind) and wanted in (a.label.lower(), a.stem):
            return a
    valid = sorted(a.label for a in arts.values() if kind is None or a.kind == kind)
    raise ConfigError(f"no {kind or 'artifact'} {name!r}; valid: {', '.join(valid)}")


def finding(number: int) -> list[Artifact]:
    arts = [a for a in load_all().values() if a.finding == number]
    if not arts:
        valid = sorted({a.finding for a in load_all().values() if a.finding})
        raise ConfigError(f"no finding {number}; valid: {', '.join(map(str, valid))}")
    return arts
