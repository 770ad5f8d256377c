"""The artifacts of the paper, by their LaTeX labels, and what each is drawn from.

A figure artifact is a function ``draw(ctx, axes) -> run_ids`` drawing on the axes it is given
(a 2-D array of the artifact's declared ``grid``) and returning the ids of the runs behind it; a
table artifact is ``table(ctx) -> (DataFrame, run_ids)``. An empty ``run_ids`` means no data: the
renderer then writes "no runs yet" on the figure (or table) and in the index.

Each artifact declares the cells it draws (:class:`Cells`, matched on the runs' resolved
augmentation) and, for hardness probes, the probe augmentations it needs. The artifact's code
selects its runs through the declaration (:meth:`Cells.mask`), and the tests hold every grid in
``grids/`` to it: each artifact's needs are met by its study's grid, and after a simulated study
the runs behind each artifact are exactly the grid's runs that the declaration selects.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from agent.errors import ConfigError

KINDS = ("figure", "table")


@dataclasses.dataclass(frozen=True)
class Cells:
    """Cells of a study an artifact draws, by the attributes of the runs' resolved augmentation
    (:func:`agent.augment.vocabulary.cell_attributes`: op, strength, diversity, scheme, ops, ...)."""

    what: str
    """In words, for ``--list`` and the error when a grid does not provide it."""
    where: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """attribute -> accepted value, tuple of accepted values, None (the attribute is absent: nan or None),
    or a predicate on the value."""
    tasks: tuple[str, ...] = ()
    """Only runs of these tasks (empty: every task)."""
    per: tuple[str, ...] = ()
    """Group the matching cells by these attributes; each group needs ``levels`` distinct cells."""
    groups: int = 1
    """Groups (or, without ``per``, matching cells) needed at least."""
    levels: int = 1
    """Distinct cells needed in each group."""

    def mask(self, attrs: pd.DataFrame) -> pd.Series:
        """Which rows of ``attrs`` (runs, or probe augmentations, with attribute columns) are drawn."""
        keep = pd.Series(True, index=attrs.index)
        for name, wanted in self.where.items():
            keep &= attrs[name].map(lambda v, w=wanted: _accepts(w, v))
        if self.tasks and "task" in attrs:
            keep &= attrs["task"].isin(self.tasks)
        return keep

    def unmet(self, attrs: pd.DataFrame, cell: str = "cell") -> str | None:
        """What is missing for this selection among ``attrs`` (grouped by column ``cell``), or None."""
        drawn = attrs[self.mask(attrs)]
        if self.tasks and "task" in attrs and set(self.tasks) - set(drawn.task):
            return f"{self.what}: no cell on {', '.join(sorted(set(self.tasks) - set(drawn.task)))}"
        if not self.per:
            n = drawn[cell].nunique()
            return None if n >= self.groups else f"{self.what}: {n} cells, needs {self.groups}"
        sizes = drawn.groupby(list(self.per), dropna=False)[cell].nunique() if len(drawn) else pd.Series(dtype=int)
        full = int((sizes >= self.levels).sum())
        if full >= self.groups:
            return None
        return f"{self.what}: {full} groups of {self.levels}+ cells by {'/'.join(self.per)}, needs {self.groups}"


def _accepts(wanted: Any, value: Any) -> bool:
    if wanted is None:
        return value is None or (isinstance(value, float) and math.isnan(value))
    if callable(wanted):
        return bool(wanted(value))
    if isinstance(wanted, tuple):
        return value in wanted
    return value == wanted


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
    draws: tuple[Cells, ...] = ()
    """The cells of ``study`` it draws (empty: none, e.g. an illustration, or every run of the study)."""
    probes: tuple[Cells, ...] = ()
    """The probe augmentations (the grid's ``probe:``) it needs, for hardness artifacts."""
    every_run: bool = False
    """It draws every run of its study (e.g. the hyper-parameter tables), whatever the cells."""
    also: tuple[str, ...] = ()
    """Other studies whose runs it draws too, selected by the same ``draws``, where the database holds them (Table 1's
    opt-in w/o DA column, grids/dmc_without_da.yaml); not when ``study report --study`` names the study to draw."""

    @property
    def title(self) -> str:
        """The figure's or table's title in words (``paper_data/captions.csv``); the label where it has none."""
        return _captions().get(self.label, (self.label, "", ""))[0]

    @property
    def caption(self) -> str:
        """The paper's caption of this artifact as plain text (copied from its LaTeX; a test holds the copy)."""
        return plain_text(_captions().get(self.label, ("", "", ""))[1])

    @property
    def paper_width(self) -> float:
        """The width the paper prints this figure at, as a fraction of its text width (its widest row of
        ``\\includegraphics``, from the LaTeX; a test holds the copy); 1.0 where the paper has no figure."""
        width = _captions().get(self.label, ("", "", ""))[2]
        return float(width) if width else 1.0

    @property
    def stem(self) -> str:
        """File name (no extension): the label, lower case, with ':' and spaces as '_'."""
        return self.label.lower().replace("fig:", "fig_").replace("table:", "table_").replace(" ", "_")


ARTIFACTS: dict[str, Artifact] = {}
CAPTIONS = Path(__file__).resolve().parent / "paper_data" / "captions.csv"
"""label, title (ours, in words), caption (the paper's LaTeX, verbatim) and width (the fraction of the text width
the paper prints it at) of each artifact."""


@functools.cache
def _captions() -> dict[str, tuple[str, str, str]]:
    with open(CAPTIONS, newline="", encoding="utf-8") as f:
        return {row["label"]: (row["title"], row["caption"], row["width"]) for row in csv.DictReader(f)}


_LATEX = (
    (re.compile(r"(?:the )?\\Appendix~\\ref\{[^}]*\}"), "the appendix"),
    (re.compile(r"~?\\cite\{[^}]*\}"), ""),
    (re.compile(r"\\text(?:it|bf|tt)\{([^}]*)\}"), r"\1"),
    (re.compile(r"\$([^$]*)\$"), lambda m: m.group(1).replace(r"\times", "×").replace(" ", "")),
    (re.compile(r"~"), " "),
)


def plain_text(latex: str) -> str:
    """A caption's LaTeX as text: emphasis dropped, citations removed, ``$5 \\times 10^5$`` as ``5×10^5``."""
    for pattern, repl in _LATEX:
        latex = pattern.sub(repl, latex)
    return latex


def artifact(label: str, kind: str, study: str | None, needs: str, **kw) -> Callable:
    if kind not in KINDS:
        raise ValueError(f"artifact {label!r}: kind must be one of {KINDS}; got {kind!r}")

    def add(func: Callable) -> Callable:
        if label in ARTIFACTS:
            raise ValueError(f"artifact {label!r} registered twice")
        ARTIFACTS[label] = Artifact(label, kind, study, needs, func, **kw)
        return func

    return add


STUDY_ARTIFACTS: dict[str, list[Callable]] = {}
"""study -> functions ``draw(ctx, sd, out_dir) -> (files, lines)`` of its per-study report (below)."""


def study_artifact(study: str) -> Callable:
    """Register an artifact of our own (not the paper's: no LaTeX label, caption or index entry) drawn by the
    per-study report of ``study`` (``study report --study NAME``) beside its curves and table; the lines it
    returns are printed, e.g. the fidelity verdict."""

    def add(func: Callable) -> Callable:
        STUDY_ARTIFACTS.setdefault(study, []).append(func)
        return func

    return add


def study_artifacts(study: str) -> list[Callable]:
    """The per-study artifacts of ``study`` (their modules register themselves on import)."""
    from study.reports import fidelity  # noqa: F401

    return STUDY_ARTIFACTS.get(study, [])


def load_all() -> dict[str, Artifact]:
    """Import every artifact module (they register themselves) and return the registry, in one order whatever
    imported a module first: the modules' order here, then each module's own order of registration."""
    from study.reports import evaluation, findings, illustrations, setup

    modules = [m.__name__ for m in (evaluation, findings, illustrations, setup)]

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
