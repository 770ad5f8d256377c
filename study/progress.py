"""How far runs have got: :func:`progress` over a runs frame (the one rule, for ``study status``, the reports
and their index), and progress lines in a run's log: one per training episode and per evaluation, flushed as
they come, so that
``tail -f`` on the job's log (local or Slurm alike: submitit sends a job's stdout there; ``study logs``
finds it) shows how a run is doing while it trains:

    augstudy: run e7ff57a19af495d2 frame 12,000/1,500,000 (0.8%) episode return 412.3 · 38 frames/s · ETA 10:56:12
    augstudy: run e7ff57a19af495d2 frame 20,000/1,500,000 (1.3%) evaluation return 503.1 ± 40.2 (10 episodes)

Frames per second are the run's own since this process started it (updates and evaluations included: what
the ETA needs), not the episode's.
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


class ProgressRecorder:
    """An :class:`agent.train.Recorder` that forwards every record to ``inner`` and prints a progress line for
    each training episode (``metrics`` with an ``episode_return``) and each evaluation."""

    def __init__(self, inner: Any, run_id: str, total_frames: int, out: TextIO | None = None,
                 clock=time.monotonic):
        self.inner, self.run_id, self.total = inner, run_id, int(total_frames)
        self.out, self.clock = out, clock
        self._start: tuple[float, int] | None = None  # (time, frame) of the first record of this process

    def __getattr__(self, name: str):  # schedule, checkpoint, probe, ...: the inner recorder's own
        return getattr(self.inner, name)

    def metrics(self, frame: int, values: Mapping[str, float]) -> None:
        self.inner.metrics(frame, values)
        if "episode_return" in values:
            self._line(frame, f"episode return {values['episode_return']:.1f}")

    def evaluation(self, frame: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        self.inner.evaluation(frame, returns, lengths)
        r = np.asarray(returns, dtype=float)
        spread = f" ± {r.std():.1f}" if len(r) > 1 else ""
        self._line(frame, f"evaluation return {r.mean():.1f}{spread} ({len(r)} episode{'s' * (len(r) != 1)})")

    def _line(self, frame: int, what: str) -> None:
        now = self.clock()
        if self._start is None:
            self._start = (now, frame)
        (t0, f0), done = self._start, frame / self.total if self.total else 1.0
        fps = (frame - f0) / (now - t0) if now > t0 and frame > f0 else float("nan")
        speed = f" · {fps:,.0f} frames/s · ETA {eta((self.total - frame) / fps)}" if np.isfinite(fps) else ""
        print(f"{PREFIX} {self.run_id} frame {frame:,}/{self.total:,} ({100 * done:.1f}%) {what}{speed}",
              file=self.out or sys.stdout, flush=True)


__all__ = ["PREFIX", "PROGRESS_COLUMNS", "ProgressRecorder", "eta", "is_unfinished", "progress"]
