"""The artifacts of the paper, by their LaTeX labels, and what each is drawn from.

A figure artifact is a function ``draw(ctx, axes) -> run_ids`` drawing on the axes it is given
(a 2-D array of the artifact's declared ``grid``) and returning the ids of the runs behind it; a
table artifact is ``table(ctx) -> (DataFrame, run_ids)``. An empty ``run_ids`` means no data: the
renderer then writes "no runs yet" on the figure (or table) and in the index.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from agent.errors import ConfigError

KINDS = ("figure", "table")


@dataclasses.dataclass(frozen=True)
class Artifact:
    label: str
    """The LaTeX label in the paper, e.g. ``Spatial Diversity`` or ``fig:spatial_cup``."""
    kind: str
    """figure or table."""
    study: str | None
    """The study (grid stem) it is drawn from by default; None for illustrations and fixed tables."""
    needs: str
    """What data it needs, in words (shown by ``study report --list``)."""
    func: Callable
    finding: int | None = None
    grid: tuple[int, int] = (1, 1)
    """Rows and columns of axes the figure function is given."""
    panel: tuple[float, float] = (4.2, 3.2)
    """Size of one panel in inches."""

    @property
    def stem(self) -> str:
        """File name (no extension): the label, lower case, with ':' and spaces as '_'."""
        return self.label.lower().replace("fig:", "fig_").replace("table:", "table_").replace(" ", "_")


ARTIFACTS: dict[str, Artifact] = {}


def artifact(label: str, kind: str, study: str | None, needs: str, **kw) -> Callable:
    if kind not in KINDS:
        raise ValueError(f"artifact {label!r}: kind must be one of {KINDS}; got {kind!r}")

    def add(func: Callable) -> Callable:
        if label in ARTIFACTS:
            raise ValueError(f"artifact {label!r} registered twice")
        ARTIFACTS[label] = Artifact(label, kind, study, needs, func, **kw)
        return func

    return add


def load_all() -> dict[str, Artifact]:
    """Import every artifact module (they register themselves) and return the registry."""
    from study.reports import evaluation, findings, illustrations, setup  # noqa: F401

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
