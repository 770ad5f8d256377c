"""A selection of a study's cells by the attributes of the runs' resolved augmentation: what an artifact
draws and what a claim rests on (:class:`Cells`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

import pandas as pd


@dataclasses.dataclass(frozen=True)
class Cells:
    """Cells of a study an artifact draws, by the attributes of the runs' resolved augmentation
    (:func:`study.read.study_data.cell_attributes`: op, strength, diversity, scheme, ops, ...)."""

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


def selected(attrs: pd.DataFrame, cells: Iterable[Cells]) -> pd.Series:
    """Which rows of ``attrs`` any of ``cells`` selects (none of them where ``cells`` is empty)."""
    keep = pd.Series(False, index=attrs.index)
    for sel in cells:
        keep |= sel.mask(attrs)
    return keep
