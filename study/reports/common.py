"""Building blocks the artifacts share: IQM per group of cells, learning curves, axes labels."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from study.read.progress import progress
from study.read.stats import SCORE_SCALE, interval_estimates
from study.read.study_data import StudyData, matrix
from study.read.study_data import title as title
from study.reports import style

FRAMES = "environment frames"
IQM_LABEL = "IQM normalised return (return / 1000)"
PAPER_TASKS = {"cup": "cup_catch", "finger": "finger_spin", "cheetah": "cheetah_run"}
"""Tasks of the appendix figures fig:*_cup, fig:*_finger, fig:*_cheetah."""


def drawn_by(sd: StudyData, *cells) -> pd.Series:
    """Which runs of ``sd`` any of ``cells`` (:class:`study.reports.registry.Cells`) selects."""
    keep = pd.Series(False, index=sd.runs.index)
    for sel in cells:
        keep |= sel.mask(sd.runs)
    return keep


def drawn(ctx, sd: StudyData, *which: int) -> pd.Series:
    """Which runs of ``sd`` the current artifact declares it draws: its ``draws`` (those numbered ``which``,
    default all of them; an artifact that declares none draws every run)."""
    return declared(ctx.current, sd, *which)


def declared(art, sd: StudyData, *which: int) -> pd.Series:
    """Which runs of ``sd`` artifact ``art`` declares it draws (see :func:`drawn`)."""
    if not art.draws:
        return pd.Series(True, index=sd.runs.index)
    return drawn_by(sd, *[art.draws[i] for i in which] if which else art.draws)


def iqm_by(ctx, sd: StudyData, by: list[str], where: pd.Series | None = None,
           suite: str = "dmc") -> pd.DataFrame:
    """IQM of normalised final scores over runs x tasks per group of counted runs, with a 95% interval.

    Columns: *by, iqm, low, high, runs, seeds, run_ids (a list). Groups follow ``by`` in sorted order.
    """
    runs = sd.counted if where is None else sd.counted[where.reindex(sd.counted.index, fill_value=False)]
    cols = [*by, "iqm", "low", "high", "runs", "seeds", "run_ids"]
    if runs.empty or sd.finals.empty:
        return pd.DataFrame(columns=cols)
    scale = SCORE_SCALE[suite]
    matrices, meta = {}, {}
    for key, group in runs.groupby(by, dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        finals = sd.finals[sd.finals.run_id.isin(group.run_id)]
        if finals.empty:
            continue
        m = matrix(finals, ctx.protocol)
        if m.size == 0:
            continue
        name = repr(key)
        matrices[name], meta[name] = m / scale, (key, group)
    est = interval_estimates(matrices, reps=ctx.reps, seed=ctx.seed, method=ctx.bootstrap)
    rows = []
    for name, (iqm, lo, hi) in est.items():
        key, group = meta[name]
        rows.append({**dict(zip(by, key, strict=True)), "iqm": iqm, "low": lo, "high": hi,
                     "runs": len(group), "seeds": group.seed.nunique(), "run_ids": list(group.run_id)})
    return pd.DataFrame(rows, columns=cols).sort_values(by, kind="stable").reset_index(drop=True)


def curves_by(sd: StudyData, by: list[str], where: pd.Series | None = None, normalise: bool = False
              ) -> pd.DataFrame:
    """Mean and std over runs of each run's mean evaluation return, per group and frame: counted runs, and
    unfinished runs up to their latest evaluation (``sd.partial``; data.POLICY: curves are not scores).

    The mean at a frame averages only the runs evaluated at that frame: a run that has reached 1000 frames
    is absent at 2000 (nothing is padded or carried forward), so an unfinished run never drags a curve
    down past where it has got; :func:`plot_curve` draws that part of a curve apart. Runs of several tasks
    in one group are averaged after normalising by 1000 when ``normalise``. Columns: *by, frame, mean, std,
    runs (runs with a finite mean there), reached (runs evaluated there), drawn (runs in the group's curve),
    unfinished (how many of those are not done).
    """
    keep = sd.runs.counted.astype(bool) | sd.unfinished
    if where is not None:
        keep &= where.reindex(sd.runs.index, fill_value=False).astype(bool)
    runs = sd.runs[keep].assign(open_id=lambda r: r.run_id.where(sd.unfinished))
    c = pd.concat([sd.curves, sd.partial], ignore_index=True)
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


def progress_table(runs: pd.DataFrame) -> pd.DataFrame:
    """How far each cell of a study's ``runs`` has got, as the index and the per-study report print it: cell,
    runs done (done / all), frames done (environment frames done / all of the budgets, and the percentage,
    rounded down so that 100% means finished). The numbers: :func:`study.read.progress.progress`."""
    p = progress(runs, ["cell"])
    percent = [f"{math.floor(v)}%" if math.isfinite(v) else "-" for v in p.percent.astype(float)]
    return pd.DataFrame({"cell": p.cell, "runs done": [f"{d:,} / {n:,}" for d, n in zip(p.done, p.runs, strict=True)],
                         "frames done": [f"{int(f):,} / {int(t):,} ({pc})" for f, t, pc
                                         in zip(p.frames_done, p.train_frames, percent, strict=True)]})


def frames_axis(ax, ylabel: str = "evaluation return") -> None:
    ax.set_xlabel(FRAMES)
    ax.set_ylabel(ylabel)
    ax.xaxis.set_major_formatter(style.FRAMES_FORMATTER)
    ax.grid(alpha=0.3)


def used(*frames: pd.DataFrame) -> set[str]:
    out: set[str] = set()
    for f in frames:
        if "run_ids" in f:
            for ids in f.run_ids:
                out.update(ids)
        elif "run_id" in f:
            out.update(f.run_id)
    return out


def d_ticks(ax, values) -> None:
    """Spatial diversity on a log2 axis; unlimited (inf) is drawn one octave past the largest finite D."""
    finite = sorted({float(v) for v in values if math.isfinite(v)})  # each D once: repeated ticks run together
    top = (finite[-1] * 2) if finite else 1
    ticks = finite + ([top] if any(math.isinf(v) for v in values) else [])
    ax.set_xscale("log", base=2)
    ax.set_xticks(ticks)
    ax.set_xticklabels([f"{t:g}" for t in finite] + (["∞"] if len(ticks) > len(finite) else []))


def d_positions(values: pd.Series) -> np.ndarray:
    finite = values[np.isfinite(values)]
    top = (finite.max() * 2) if len(finite) else 1
    return np.where(np.isfinite(values), values, top)


PAPER_DATA = Path(__file__).resolve().parent / "paper_data"
"""The paper's numbers, copied from the paper's tables (the product never reads ../shared)."""


def paper_csv(name: str) -> pd.DataFrame:
    return pd.read_csv(PAPER_DATA / name)


def pm(mean, std, digits: int = 0, std_digits: int | None = None) -> str:
    """``mean ± std`` as the paper prints it; empty when there is no mean."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return ""
    if std is None or (isinstance(std, float) and math.isnan(std)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits if std_digits is None else std_digits}f}"


def strength_unit(op: str) -> str:
    """The unit of ``op``'s strength in words (the op declares it: pixels, degrees, fraction)."""
    from study.read.study_data import declared

    return declared(op, "strength_unit", "") or "strength units"


def task_title(task: str) -> str:
    """cartpole_swingup_sparse -> Cartpole Swingup Sparse (the paper's spelling)."""
    return task.replace("_", " ").title()
