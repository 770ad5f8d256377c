"""Learning curves: the mean over runs per frame, drawn with its band, unfinished runs drawn apart."""

from __future__ import annotations

import pandas as pd

from study.read.study_data import StudyData
from study.reports import style

FRAMES = "environment frames"


def curves_by(data: StudyData, by: list[str], where: pd.Series | None = None, normalise: bool = False
              ) -> pd.DataFrame:
    """Mean and std over runs of each run's mean evaluation return, per group and frame: counted runs, and
    unfinished runs up to their latest evaluation (``data.partial``; data.POLICY: curves are not scores).

    The mean at a frame averages only the runs evaluated at that frame: a run that has reached 1000 frames
    is absent at 2000 (nothing is padded or carried forward), so an unfinished run never drags a curve
    down past where it has got; :func:`plot_curve` draws that part of a curve apart. Runs of several tasks
    in one group are averaged after normalising by 1000 when ``normalise``. Columns: *by, frame, mean, std,
    runs (runs with a finite mean there), reached (runs evaluated there), drawn (runs in the group's curve),
    unfinished (how many of those are not done).
    """
    keep = data.runs.counted.astype(bool) | data.unfinished
    if where is not None:
        keep &= where.reindex(data.runs.index, fill_value=False).astype(bool)
    runs = data.runs[keep].assign(open_id=lambda r: r.run_id.where(data.unfinished))
    c = pd.concat([data.curves, data.partial], ignore_index=True)
    c = c[c.run_id.isin(runs.run_id)]
    if c.empty:
        return pd.DataFrame(columns=[*by, "frame", "mean", "std", "runs", "reached", "drawn", "unfinished"])
    c = c.drop(columns=[b for b in by if b in c.columns and b not in ("task",)], errors="ignore")
    c = c.merge(runs[["run_id", "open_id", *[b for b in by if b != "task"]]], on="run_id")
    value = c.mean_return / 1000.0 if normalise else c.mean_return
    groups = c.groupby(by, dropna=False)
    c = c.assign(value=value, drawn=groups.run_id.transform("nunique"), unfinished=groups.open_id.transform("nunique"))
    # One row per run evaluated at a frame: a run not there yet has no row, so it is in no mean there.
    return (c.groupby([*by, "frame"], dropna=False)
            .agg(mean=("value", "mean"), std=("value", "std"), runs=("value", "count"), reached=("run_id", "size"),
                 drawn=("drawn", "first"), unfinished=("unfinished", "first"))
            .reset_index())


def plot_curve(ax, group: pd.DataFrame, label: str, color=None, key: str | None = None, **kw) -> None:
    """Mean curve with a band of one std; ``key`` (a method: op or scheme name) gives the report's colour for
    it and its place in legends (:mod:`study.reports.style`).

    A curve with unfinished runs (``group.unfinished``, from :func:`curves_by`) is drawn as usual while every
    run it draws has been evaluated, then dotted over a lighter band from the last such frame on (there its
    mean is over the runs that got that far, and will change), with an open circle at its latest point (a curve
    of runs all at one frame is that circle alone); it marks ``ax`` (``augstudy_in_progress``) so the
    figure can say it is in progress. Dotted, not faint: tab20's light colours would vanish.
    """
    if key is not None and color is None:
        color = style.color(key)
    if not _in_progress(group):
        line, = ax.plot(group.frame, group["mean"], label=label, color=color, lw=1.4, gid=key, **kw)
        _band(ax, group, line.get_color())
        return
    every = group[group.reached >= group.drawn]
    settled = group[group.frame <= every.frame.max()] if len(every) else group.iloc[:0]
    ahead = group[group.frame >= settled.frame.max()] if len(settled) else group
    line, = ax.plot(settled.frame, settled["mean"], label=label, color=color, lw=1.4, gid=key, **kw)
    rest = {k: v for k, v in kw.items() if k not in ("ls", "linestyle")}  # the continuation is dotted
    ax.plot(ahead.frame, ahead["mean"], color=line.get_color(), lw=1.6, ls=":", gid=key, **rest)
    ax.plot(group.frame.iloc[-1:], group["mean"].iloc[-1:], ls="none", marker="o", ms=3.5, mfc="white",
            mec=line.get_color(), gid=key)
    _band(ax, settled, line.get_color())
    _band(ax, ahead, line.get_color(), alpha=0.07)
    ax.augstudy_in_progress = True


def _in_progress(group: pd.DataFrame) -> bool:
    return "unfinished" in group and bool((group.unfinished > 0).any())


def _band(ax, group: pd.DataFrame, color, alpha: float = 0.15) -> None:
    std = group["std"].fillna(0)
    ax.fill_between(group.frame, group["mean"] - std, group["mean"] + std, color=color, alpha=alpha, lw=0)


def frames_axis(ax, ylabel: str = "evaluation return") -> None:
    ax.set_xlabel(FRAMES)
    ax.set_ylabel(ylabel)
    ax.xaxis.set_major_formatter(style.FRAMES_FORMATTER)
    ax.grid(alpha=0.3)
