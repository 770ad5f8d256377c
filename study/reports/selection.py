"""Which runs an artifact draws (its declared cells), and the run ids behind what it drew."""

from __future__ import annotations

import pandas as pd

from study.read.study_data import StudyData


def drawn_by(data: StudyData, *cells) -> pd.Series:
    """Which runs of ``data`` any of ``cells`` (:class:`study.read.cells.Cells`) selects."""
    keep = pd.Series(False, index=data.runs.index)
    for sel in cells:
        keep |= sel.mask(data.runs)
    return keep


def drawn(ctx, data: StudyData, *which: int) -> pd.Series:
    """Which runs of ``data`` the current artifact declares it draws: its ``draws`` (those numbered ``which``,
    default all of them; an artifact that declares none draws every run)."""
    return declared(ctx.current, data, *which)


def declared(art, data: StudyData, *which: int) -> pd.Series:
    """Which runs of ``data`` artifact ``art`` declares it draws (see :func:`drawn`)."""
    if not art.draws:
        return pd.Series(True, index=data.runs.index)
    return drawn_by(data, *[art.draws[i] for i in which] if which else art.draws)


def used(*frames: pd.DataFrame) -> set[str]:
    out: set[str] = set()
    for f in frames:
        if "run_ids" in f:
            for ids in f.run_ids:
                out.update(ids)
        elif "run_id" in f:
            out.update(f.run_id)
    return out
