"""The debug and local executors' jobs on this host: each unit (one job, or several packed into one:
study.launch.packing) a submitit job, ``max_parallel`` at a time (debug: one, in this process), and what became
of each run once its job ended (:class:`study.launch.outcomes.Outcome`).

A run another launcher held comes back from its job as a :class:`NotRun` value: submitit hands a failed job's
exception back as the text of its traceback only, and no error is recognised by its text.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from study.console import say
from study.errors import PackFailedError, RunClaimedError
from study.launch.outcomes import Outcome

JOB_LOG_LINES, JOB_LOG_WIDTH = 40, 300
"""How much of a dead job's error log its failure message keeps: the last lines, each cut to a width
(faulthandler's list of extension modules is one line of thousands of characters)."""


@dataclasses.dataclass(frozen=True)
class NotRun:
    """What a debug or local job returns (through submitit's pickle) for its runs that another launcher held
    (:class:`study.errors.RunClaimedError`, or a claim lost while it ran): they were not run here. ``error``:
    the account of the job's other runs that failed (a pack), empty when none did."""

    run_ids: tuple[str, ...]
    error: str = ""


@dataclasses.dataclass
class ClaimAware:
    """A unit as the debug and local executors submit it: its claims come back as a :class:`NotRun` value
    (submitit hands a failed job's exception back as the text of its traceback only)."""

    call: Any
    """The unit: one job, or a :class:`study.launch.packing.PackedJob`."""

    def __call__(self) -> Any:
        try:
            return self.call()
        except PackFailedError as e:
            if not e.claimed:
                raise
            _said(e)
            failures = len(e.claimed) < e.failures
            return NotRun(tuple(e.claimed), error=f"{type(e).__name__}: {e}" if failures else "")
        except RunClaimedError as e:
            _said(e)
            return NotRun((self.call.run_id,))

    def checkpoint(self, *args, **kwargs):
        """submitit's preemption/timeout hook: the unit's own (a run requeues itself, a pack its runs), requeued
        wrapped as it was submitted; None (not requeued) for a unit without one."""
        own = getattr(self.call, "checkpoint", None)
        delayed = own(*args, **kwargs) if own is not None else None
        if delayed is not None:
            delayed.function = ClaimAware(delayed.function)
        return delayed


def _said(e: Exception) -> None:
    """The job's log keeps why it ran nothing more (it ends as a success in submitit's eyes)."""
    print(f"augstudy: {type(e).__name__}: {e}", file=sys.stderr, flush=True)


def _stop(signum, _frame):
    raise KeyboardInterrupt


class Pool:
    """The units of ``jobs`` (one job, or several packed into one: study.launch.packing) as submitit jobs,
    ``parallel`` at a time (in this process: one, each collected as it is submitted)."""

    def __init__(self, executor, jobs: Sequence, store, console, on_done, lines):
        from study.launch import packing

        self.executor, self.jobs, self.store, self.console, self.on_done, self.lines = \
            executor, jobs, store, console, on_done, lines
        self.queue = packing.units(jobs, executor.runs_per_job())
        self.in_flight: list[tuple[list, Any]] = []
        self.outcomes: dict[str, Outcome] = {}

    def run(self) -> list[Outcome]:
        """Outcomes in job order. SIGTERM or Ctrl-C cancels the jobs in flight and marks their runs preempted."""
        previous = None if self.executor.in_process else signal.signal(signal.SIGTERM, _stop)
        try:
            while self.queue or self.in_flight:
                self._fill()
                self._reap()
        except KeyboardInterrupt:
            self._cancel()
            raise
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
        return [self.outcomes[job.run_id] for job in self.jobs]

    def _fill(self) -> None:
        while self.queue and len(self.in_flight) < self.executor.parallel():
            unit = self.queue.pop(0)
            self.in_flight.append((unit, self._submit(unit)))
            if self.lines is not None:
                self.lines.started([j.run_id for j in unit])
            if self.executor.in_process:  # a debug job runs when its result is asked for
                self._collect(*self.in_flight.pop())

    def _submit(self, unit: list):
        import submitit

        from study.launch import packing

        folder = Path(unit[0].run_dir) / "submitit"
        ex = submitit.AutoExecutor(folder=folder, cluster=self.executor.name)
        ex.update_parameters(timeout_min=self.executor.settings.timeout_min, cpus_per_task=unit[0].threads)
        with _controller_stderr(None if self.executor.in_process else folder):
            return ex.submit(ClaimAware(packing.submission(unit, threads=unit[0].threads)))

    def _reap(self) -> None:
        for pair in [p for p in self.in_flight if p[1].done()]:
            self.in_flight.remove(pair)
            self._collect(*pair)
        if self.in_flight:
            time.sleep(0.5)
            if self.lines is not None:
                self.lines.poll()

    def _collect(self, unit: list, handle) -> None:
        for outcome in _collect(unit, handle, self.store, self.console):
            self.outcomes[outcome.run_id] = outcome
            if outcome.state != "claimed":
                self.on_done()
            if self.lines is not None:
                self.lines.ended(outcome.run_id, outcome.state)

    def _cancel(self) -> None:
        for _unit, handle in self.in_flight:
            handle.cancel(check=False)
        if self.in_flight:
            self.store.mark([j.run_id for unit, _ in self.in_flight for j in unit], "preempted",
                            error="launch interrupted")


@contextlib.contextmanager
def _controller_stderr(folder: Path | None):
    """While submitit starts a local job, point this process's stderr at ``folder/controller.err``: the job's
    controller process inherits it. A Ctrl-C reaches the controller too (it shares the terminal), and it then
    prints its own KeyboardInterrupt traceback; that belongs in a file next to the job's logs, not under the
    launcher's "aborted". Nothing when ``folder`` is None."""
    if folder is None:
        yield
        return
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "controller.err", "ab") as log:
        saved = os.dup(2)
        try:
            os.dup2(log.fileno(), 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _collect(unit: list, handle, store, console) -> list[Outcome]:
    """The outcome of each run of a finished submitit job (one run, or a pack), said on ``console``."""
    try:
        result = handle.result()
    except Exception as e:  # the runs marked themselves failed in the database; say why and go on
        result = NotRun((), error=_trimmed(f"{type(e).__name__}: {e}"))
    if not isinstance(result, NotRun):
        return [Outcome(job.run_id, "done") for job in unit]
    not_done = _failed_runs(unit, store)
    claimed = not_done & set(result.run_ids)
    failed = not_done - claimed if result.error else set()
    if claimed:
        say(console, (f"{', '.join(sorted(claimed))}: claimed by another launcher before the job started; not run "
                      "twice", "yellow"))
    if result.error and not failed and len(claimed) < len(unit):  # e.g. a crash while the process tore down
        say(console, (f"job of {', '.join(j.run_id for j in unit if j.run_id not in claimed)} ended badly after its "
                      "runs finished", "yellow"), f": {result.error.splitlines()[0]}  ",
            (f"(log: {_log_of(handle)})", "dim"))
    outcomes = []
    for job in unit:
        if job.run_id in claimed:
            outcomes.append(Outcome(job.run_id, "claimed"))
        elif job.run_id in failed:
            outcomes.append(_failed(job, store, result.error, handle, console))
        else:
            outcomes.append(Outcome(job.run_id, "done"))
    return outcomes


def _failed(job, store, job_error: str, handle, console) -> Outcome:
    """A failed run's outcome, said on ``console``. A run's own error keeps its traceback in the database; a job
    that died without a result left only the end of its log, which is worth seeing here."""
    own, error = _run_error(job, store, job_error)
    shown = error.strip().splitlines()[0] if own else error.replace("\n", "\n  ")
    say(console, (f"run {job.run_id} failed", "red"), f": {shown}  ", (f"(log: {_log_of(handle)})", "dim"))
    return Outcome(job.run_id, "failed", error=error)


def _failed_runs(unit: list, store) -> set[str]:
    """Which runs of a job that raised did not finish: those the database does not call done (all, if
    it cannot say). A job can fail after its runs finished, e.g. a crash while its process exits."""
    ids = [j.run_id for j in unit]
    try:
        states = store.run_states(ids)
    except Exception:  # noqa: BLE001 - unknown: every run of the job counts failed
        return set(ids)
    return {rid for rid in ids if (states.get(rid) or {}).get("status") != "done"}


def _trimmed(text: str) -> str:
    """What a job's failure says: the run's exception, or for a process that died without a result
    (killed, or a crash in native code) submitit's account with the end of the job's error log."""
    lines = text.strip().splitlines()
    kept = lines[:2] + lines[2:][-JOB_LOG_LINES:]
    return "\n".join(line if len(line) <= JOB_LOG_WIDTH else line[:JOB_LOG_WIDTH] + " ..." for line in kept)


def _run_error(job, store, job_error: str) -> tuple[bool, str]:
    """``(True, the error the run recorded)`` (its journal landed first: a journal-only run's), or when its
    process died before it could record one, ``(False, job_error)``, which becomes the run's error so that
    ``study status`` says why, not 'running' or 'pending'."""
    from study import journal
    from study.errors import DatabaseError

    run_id = job.run_id
    with contextlib.suppress(DatabaseError, OSError):  # unreadable: the journal stays for `study sync`
        store.sync_journal(journal.journal_path(job.run_dir))
    error = store.run_error(run_id)
    if error:
        return True, error
    if store.run_states([run_id])[run_id]["status"] in ("running", "pending"):
        store.mark([run_id], "failed", error=job_error)
    return False, job_error


def _log_of(handle) -> str:
    try:
        return str(handle.paths.stdout)
    except Exception:
        return "?"
