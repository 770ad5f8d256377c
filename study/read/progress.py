"""How far runs have got: :func:`progress` over a runs frame (the one rule, for ``study status``, the reports
and their index), and the one speed and ETA rule behind every progress line (the run's log lines are
:mod:`study.job.progress`'s).

The one speed and ETA rule (:func:`speed`, :func:`remaining_seconds`), the same in the log, ``study status``
(``--watch`` too) and TensorBoard: the speed is environment frames per wall-clock second over this process's
update phase, from its last record at or before the seed frames (or, for a process that resumed past them,
its first record) to its latest record: training, updates, evaluations and checkpoints included, the
seed-frame start-up left out. Each training episode records it as the metric
:data:`study.journal.records.SPEED_METRIC`, with the record's wall time as
:data:`study.journal.records.CLOCK_METRIC`; the ETA is the frames left at that speed, counted down by the
wall time since that record (so it moves between records rather than freezing until the next episode).
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd


def is_unfinished(runs: pd.DataFrame) -> pd.Series:
    """Which of ``runs`` (a runs frame) are not done yet (pending, running, failed, preempted): their curves are
    drawn in progress, their scores never count. A skipped run (a seed an adaptive study does not run) is not
    unfinished: nothing waits for it."""
    return ~runs.status.isin(("done", "skipped"))


PROGRESS_COLUMNS = ["runs", "done", "unfinished", "frames_done", "train_frames", "percent", "latest_frame"]


def progress(runs: pd.DataFrame, by: list[str] | tuple[str, ...] = ("cell",)) -> pd.DataFrame:
    """How far each group of ``runs`` has got: one row per group ``by``, in sorted order.

    ``runs`` is a runs frame (:func:`study.store.reading.runs`, ``StudyData.runs``, ``study.results.runs``):
    it needs the ``by`` columns, status, frames_done and train_frames. Columns: *by, runs (all of the group's),
    done (status done), unfinished (the others but the skipped, which count in ``runs`` alone), frames_done (environment frames trained, summed over runs:
    a done run's whole budget, since its last frame is its budget in whole agent steps and may fall short of
    ``train_frames`` by part of an action repeat; an unfinished run's ``frames_done``, its latest evaluation
    or the checkpoint it resumed from), train_frames (the budgets, summed), percent (100 frames_done /
    train_frames; a skipped run's budget is not in it), latest_frame (the furthest frame an unfinished run has reached; 0 when none has started;
    NaN when every run is done).
    """
    by = list(by)
    if runs.empty:
        return pd.DataFrame(columns=[*by, *PROGRESS_COLUMNS])
    open_, done = is_unfinished(runs), runs.status == "done"
    budget = pd.to_numeric(runs.train_frames).astype(float).where(open_ | done, 0.0)
    frames = pd.to_numeric(runs.frames_done).astype(float).where(open_, budget)
    table = runs[by].assign(runs=1, done=done.astype(int), unfinished=open_.astype(int), frames_done=frames,
                            train_frames=budget, latest_frame=frames.where(open_))
    out = table.groupby(by, sort=True, dropna=False).agg(
        runs=("runs", "sum"), done=("done", "sum"), unfinished=("unfinished", "sum"),
        frames_done=("frames_done", "sum"), train_frames=("train_frames", "sum"),
        latest_frame=("latest_frame", "max")).reset_index()
    out["percent"] = 100 * out.frames_done / out.train_frames.where(out.train_frames > 0)
    return out[[*by, *PROGRESS_COLUMNS]]


def eta(seconds: float) -> str:
    """``h:mm:ss`` (days as ``Nd h:mm:ss``); ``?`` for an unknown or infinite time."""
    if not np.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    days, s = divmod(s, 86_400)
    text = f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
    return f"{days}d {text}" if days else text


def speed(anchor: tuple[float, int] | None, now: float, frame: int) -> float:
    """Frames per second from ``anchor`` (``(wall time, frame)`` of the record the update phase is measured
    from) to ``(now, frame)``; NaN without an anchor or before time or frames have moved."""
    if anchor is None or now <= anchor[0] or frame <= anchor[1]:
        return float("nan")
    return (frame - anchor[1]) / (now - anchor[0])


def remaining_seconds(total: int, frame: int, fps: float, recorded_at: float, now: float) -> float:
    """The ETA: the ``total - frame`` frames left at ``fps`` (measured at ``recorded_at``), less the wall time
    since then, never below 0; NaN when the speed is unknown."""
    if not np.isfinite(fps) or fps <= 0:
        return float("nan")
    return max(0.0, (total - frame) / fps - max(0.0, now - recorded_at))


def stamp(t: float | None = None) -> str:
    """The time a line is printed, ``YYYY-MM-DD HH:MM:SS`` (local time): every progress line starts with it."""
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(time.time() if t is None else t))


__all__ = ["PROGRESS_COLUMNS", "eta", "is_unfinished", "progress", "remaining_seconds", "speed", "stamp"]
