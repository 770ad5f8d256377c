"""How far runs have got: :func:`progress` over a runs frame (the one rule, for ``study status``, the reports
and their index), and progress lines in a run's log: one per training episode and per evaluation, each
stamped with its time and flushed as it comes, so that ``tail -f`` on the job's log (local or Slurm alike:
submitit sends a job's stdout there; ``study logs`` finds it) shows how a run is doing while it trains:

    2026-12-21 20:15:02 augstudy: run e7ff57a19af495d2 frame 12,000/1,500,000 (0.8%) episode return 412.3
        · 38 frames/s · ETA 10:56:12
    2026-12-21 20:19:27 augstudy: run e7ff57a19af495d2 frame 20,000/1,500,000 (1.3%) evaluation return 503.1
        ± 40.2 (10 episodes)

(each one line in the log).

The one speed and ETA rule (:func:`speed`, :func:`remaining_seconds`), the same in the log, ``study status``
(``--watch`` too) and TensorBoard: the speed is environment frames per wall-clock second over this process's
update phase, from its last record at or before the seed frames (or, for a process that resumed past them,
its first record) to its latest record: training, updates, evaluations and checkpoints included, the
seed-frame start-up left out. Each training episode records it as the metric :data:`SPEED_METRIC`, with the
record's wall time as :data:`CLOCK_METRIC`; the ETA is the frames left at that speed, counted down by the
wall time since that record (so it moves between records rather than freezing until the next episode).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

import numpy as np
import pandas as pd

PREFIX = "augstudy: run"


def is_unfinished(runs: pd.DataFrame) -> pd.Series:
    """Which of ``runs`` (a runs frame) are not done yet (pending, running, failed, preempted): their curves are
    drawn in progress, their scores never count."""
    return runs.status != "done"


PROGRESS_COLUMNS = ["runs", "done", "unfinished", "frames_done", "train_frames", "percent", "latest_frame"]


def progress(runs: pd.DataFrame, by: list[str] | tuple[str, ...] = ("cell",)) -> pd.DataFrame:
    """How far each group of ``runs`` has got: one row per group ``by``, in sorted order.

    ``runs`` is a runs frame (:func:`study.store.reading.runs`, ``StudyData.runs``, ``study.results.runs``):
    it needs the ``by`` columns, status, frames_done and train_frames. Columns: *by, runs (all of the group's),
    done (status done), unfinished (the others), frames_done (environment frames trained, summed over runs:
    a done run's whole budget, since its last frame is its budget in whole agent steps and may fall short of
    ``train_frames`` by part of an action repeat; an unfinished run's ``frames_done``, its latest evaluation
    or the checkpoint it resumed from), train_frames (the budgets, summed), percent (100 frames_done /
    train_frames), latest_frame (the furthest frame an unfinished run has reached; 0 when none has started;
    NaN when every run is done).
    """
    by = list(by)
    if runs.empty:
        return pd.DataFrame(columns=[*by, *PROGRESS_COLUMNS])
    open_ = is_unfinished(runs)
    budget = pd.to_numeric(runs.train_frames).astype(float)
    frames = pd.to_numeric(runs.frames_done).astype(float).where(open_, budget)
    table = runs[by].assign(runs=1, done=(~open_).astype(int), unfinished=open_.astype(int), frames_done=frames,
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


SPEED_METRIC = "speed"
"""The training metric of a run's speed in frames/s (:func:`speed`), recorded with each training episode."""
CLOCK_METRIC = "recorded_at"
"""The training metric of the wall time (Unix seconds) of that record: what the ETA counts down from."""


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


class ProgressRecorder:
    """An :class:`agent.train.Recorder` that forwards every record to ``inner`` and prints a timestamped progress
    line for each training episode (``metrics`` with an ``episode_return``) and each evaluation; each training
    episode's metrics gain :data:`SPEED_METRIC` (once known) and :data:`CLOCK_METRIC`, so the database,
    ``study status`` and TensorBoard read the speed this line prints."""

    def __init__(self, inner: Any, run_id: str, total_frames: int, out: TextIO | None = None,
                 clock=time.time, seed_frames: int = 0):
        self.inner, self.run_id, self.total = inner, run_id, int(total_frames)
        self.out, self.clock, self.seed_frames = out, clock, int(seed_frames)
        self._anchor: tuple[float, int] | None = None  # (time, frame) the update phase is measured from

    def __getattr__(self, name: str):  # schedule, checkpoint, probe, ...: the inner recorder's own
        return getattr(self.inner, name)

    def metrics(self, frame: int, values: Mapping[str, float]) -> None:
        if "episode_return" not in values:
            self.inner.metrics(frame, values)
            return
        now = self.clock()
        fps = self._speed(now, frame)
        timed = {**values, CLOCK_METRIC: now, **({SPEED_METRIC: fps} if np.isfinite(fps) else {})}
        self.inner.metrics(frame, timed)
        self._line(now, frame, fps, f"episode return {values['episode_return']:.1f}")

    def evaluation(self, frame: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        self.inner.evaluation(frame, returns, lengths)
        now = self.clock()
        r = np.asarray(returns, dtype=float)
        spread = f" ± {r.std():.1f}" if len(r) > 1 else ""
        self._line(now, frame, self._speed(now, frame),
                   f"evaluation return {r.mean():.1f}{spread} ({len(r)} episode{'s' * (len(r) != 1)})")

    def _speed(self, now: float, frame: int) -> float:
        """The speed at this record; the anchor moves to every record up to the seed frames (and takes this
        process's first record after them), so the speed covers the update phase only."""
        if self._anchor is None or frame <= self.seed_frames:
            self._anchor = (now, frame)
            return float("nan")
        return speed(self._anchor, now, frame)

    def _line(self, now: float, frame: int, fps: float, what: str) -> None:
        done = frame / self.total if self.total else 1.0
        left = remaining_seconds(self.total, frame, fps, now, now)
        pace = f" · {fps:,.0f} frames/s · ETA {eta(left)}" if np.isfinite(fps) else ""
        print(f"{stamp(now)} {PREFIX} {self.run_id} frame {frame:,}/{self.total:,} ({100 * done:.1f}%) {what}{pace}",
              file=self.out or sys.stdout, flush=True)


__all__ = ["CLOCK_METRIC", "PREFIX", "PROGRESS_COLUMNS", "SPEED_METRIC", "ProgressRecorder", "eta", "is_unfinished",
           "progress", "remaining_seconds", "speed", "stamp"]
