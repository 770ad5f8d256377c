"""The artifact type: a figure or table of the paper, by its LaTeX label, and what it is drawn from. An artifact
module registers each of its artifacts with the :func:`artifact` decorator; :mod:`study.reports.catalogue`
imports every artifact module and looks them up.

A figure artifact is a function ``draw(ctx, axes) -> run_ids`` drawing on the axes it is given
(a 2-D array of the artifact's declared ``grid``) and returning the ids of the runs behind it; a
table artifact is ``table(ctx) -> (DataFrame, run_ids)``. An empty ``run_ids`` means no data: the
renderer then writes "no runs yet" on the figure (or table) and in the index.

Each artifact declares the cells it draws (:class:`study.read.cells.Cells`, matched on the runs' resolved
augmentation) and, for hardness probes, the probe augmentations it needs. The artifact's code
selects its runs through the declaration (:meth:`Cells.mask`), and the tests hold every grid in
``grids/`` to it: each artifact's needs are met by its study's grid, and after a simulated study
the runs behind each artifact are exactly the grid's runs that the declaration selects.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path

from study.read.cells import Cells
from study.read.paper_text import plain_text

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
    """What data it needs, in words (shown by ``study report list``)."""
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
    opt-in w/o DA column, grids/dmc_without_da.yaml); not when ``study report paper --study`` names the study to draw."""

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
"""study -> functions ``draw(ctx, data, out_dir) -> (files, lines)`` of its per-study report (below)."""


def study_artifact(study: str) -> Callable:
    """Register an artifact of our own (not the paper's: no LaTeX label, caption or index entry) drawn by the
    per-study report of ``study`` (``study report study NAME``) beside its curves and table; the lines it
    returns are printed, e.g. the fidelity verdict."""

    def add(func: Callable) -> Callable:
        STUDY_ARTIFACTS.setdefault(study, []).append(func)
        return func

    return add
