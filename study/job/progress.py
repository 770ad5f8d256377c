"""Progress lines in a run's log: one per training episode and per evaluation, each stamped with its time and
flushed as it comes, so that ``tail -f`` on the job's log (local or Slurm alike: submitit sends a job's stdout
there; ``study logs`` finds it) shows how a run is doing while it trains:

    2026-12-21 20:15:02 augstudy: run e7ff57a19af495d2 frame 12,000/1,500,000 (0.8%) episode return 412.3
        · 38 frames/s · ETA 10:56:12
    2026-12-21 20:19:27 augstudy: run e7ff57a19af495d2 frame 20,000/1,500,000 (1.3%) evaluation return 503.1
        ± 40.2 (10 episodes)

(each one line in the log), by the one speed and ETA rule (:mod:`study.read.progress`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

import numpy as np

from study.journal.records import CLOCK_METRIC, SPEED_METRIC
from study.read.progress import eta, remaining_seconds, speed, stamp

PREFIX = "augstudy: run"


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
