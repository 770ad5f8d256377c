"""What became of the jobs an executor ran: one :class:`Outcome` per run, and a launch's :class:`LaunchReport`."""

from __future__ import annotations

import dataclasses

OUTCOMES = ("done", "failed", "submitted", "claimed")
"""What became of one job's run: it finished, it failed, it was handed to Slurm (which now holds it), or
another launcher claimed it before the job started (so it was not run twice)."""


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What :func:`study.launch.launcher.run_jobs` says of one job's run."""

    run_id: str
    state: str
    """One of OUTCOMES."""
    job_id: str | None = None
    """The scheduler's job id (``submitted``)."""
    log_path: str | None = None
    """The file the scheduler's job writes its stdout to (``submitted``)."""
    error: str = ""
    """Why it failed (``failed``): the run's own error, or the end of a dead job's log."""


@dataclasses.dataclass(frozen=True)
class LaunchReport:
    """The account of a launch, retry or probe: runs asked for, found done or held elsewhere, and the
    outcome of each job started."""

    total: int
    already_done: int
    held: int
    """Runs another launcher or the scheduler already held (not started again)."""
    outcomes: tuple[Outcome, ...] = ()

    def _ids(self, state: str) -> list[str]:
        return [o.run_id for o in self.outcomes if o.state == state]

    @property
    def done(self) -> int:
        return len(self._ids("done"))

    @property
    def failed(self) -> list[str]:
        return self._ids("failed")

    @property
    def submitted(self) -> int:
        return len(self._ids("submitted"))

    @property
    def launched(self) -> int:
        """Jobs started or submitted (a run claimed elsewhere first was not)."""
        return len(self.outcomes) - len(self._ids("claimed"))

    @property
    def still_running(self) -> int:
        return self.held + len(self._ids("claimed"))

    @property
    def ok(self) -> bool:
        return not self.failed
