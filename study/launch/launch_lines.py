"""What a launch says off a terminal (a log file, a pipe, ``nohup``), where rich's bar is silent: one stamped
line per run started, evaluated and finished, and every :data:`SUMMARY_SECONDS` a summary line, the facts the
bar shows on a terminal (runs done of all, time elapsed) with the runs running and failed:

    2026-12-21 20:15:02 started run e7ff57a19af495d2 (1 running, 0/4 done)
    2026-12-21 20:16:40 run e7ff57a19af495d2 evaluated at frame 2,000/2,000: return 12.3 (2 episodes)
    2026-12-21 20:16:44 finished run e7ff57a19af495d2: done (1/4 done)
    2026-12-21 20:20:02 micro: 1/4 runs done, 2 running, 0 failed, 1 to start · elapsed 0:05:00

Evaluations are read from the database (the latest of each running run, at most every
:data:`POLL_SECONDS`): one query over the runs in flight, never over the study.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from rich.console import Console

from study.console import say
from study.read.progress import eta, stamp
from study.store import reading

SUMMARY_SECONDS = 300.0
"""Seconds between two summary lines."""
POLL_SECONDS = 5.0
"""Seconds between two reads of the running runs' latest evaluations."""


class LaunchLines:
    """The lines of one launch's runs on ``console``: call :meth:`started`, :meth:`ended` and :meth:`poll` (often;
    it reads the database and prints only when something changed or a summary is due), :meth:`close` at the end."""

    def __init__(self, console: Console, title: str, total: int, already_done: int = 0, store=None, *,
                 queued: int = 0, clock=time.time, every: float = SUMMARY_SECONDS):
        self.console, self.title, self.total, self.store = console, title, total, store
        self.clock, self.every = clock, every
        self.done, self.failed, self.started_at = already_done, 0, clock()
        self.running: dict[str, int] = {}  # run id -> frame of the latest evaluation said
        self.queued = queued
        self._summary_at = self._polled_at = self.started_at

    def _say(self, text: str) -> None:
        say(self.console, f"{stamp(self.clock())} {text}")

    def started(self, run_ids: Sequence[str]) -> None:
        for rid in run_ids:
            self.running[rid] = -1
            self.queued = max(0, self.queued - 1)
            self._say(f"started run {rid} ({len(self.running)} running, {self.done}/{self.total} done)")

    def ended(self, run_id: str, state: str) -> None:
        """Run ``run_id`` ended as ``state`` (an Outcome's: done, failed, claimed)."""
        self.poll(force=True)  # its final evaluation before its end
        self.running.pop(run_id, None)
        self.done += state == "done"
        self.failed += state == "failed"
        self._say(f"finished run {run_id}: {state} ({self.done}/{self.total} done)")

    def poll(self, force: bool = False) -> None:
        now = self.clock()
        if self.store is not None and self.running and (force or now - self._polled_at >= POLL_SECONDS):
            self._polled_at = now
            self._evaluations()
        if now - self._summary_at >= self.every:
            self._summary_at = now
            self.summary()

    def _evaluations(self) -> None:
        try:
            latest = reading.latest_evaluations(self.store, list(self.running))
        except Exception:  # noqa: BLE001 - a busy database: the next poll says it
            return
        for r in latest.itertuples(index=False):
            if r.eval_frame > self.running.get(r.run_id, r.eval_frame):
                self.running[r.run_id] = int(r.eval_frame)
                value = "NaN" if not np.isfinite(r.eval_return) else f"{r.eval_return:.1f}"
                self._say(f"run {r.run_id} evaluated at frame {int(r.eval_frame):,}/{int(r.train_frames):,}: "
                          f"return {value} ({int(r.episodes)} episode{'s' * (int(r.episodes) != 1)})")

    def summary(self) -> None:
        self._say(f"{self.title}: {self.done}/{self.total} runs done, {len(self.running)} running, {self.failed} "
                  f"failed, {self.queued} to start · elapsed {eta(self.clock() - self.started_at)}")

    def close(self) -> None:
        self.summary()


__all__ = ["POLL_SECONDS", "SUMMARY_SECONDS", "LaunchLines"]
