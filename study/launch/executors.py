"""Where jobs execute: one class per executor behind one interface, chosen by the name the grid gives.

``debug`` runs each job in this process through submitit, ``local`` in child processes (at most
``max_parallel`` at once), ``slurm`` as job arrays (:mod:`study.launch.slurm`), ``simulate`` in this process
without submitit (planted results: :mod:`study.job.simulate`). What sets one apart is said once, on its class:
the facts the launcher, the placement of results and the plan of resources ask (:class:`Executor`), and how it
runs jobs (:meth:`Executor.run`). Adding an executor is adding a class here and its name to the grid's
``EXECUTORS`` (:mod:`study.grid.launcher_settings`), which the registry follows.

Light to import (``study status`` reads the placement of results): submitit, the store and the jobs are imported
where a job is run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

from study.console import say
from study.errors import LauncherSettingError, PackFailedError, RunClaimedError
from study.grid.launcher_settings import EXECUTORS, LauncherSettings
from study.launch.outcomes import Outcome

JOB_LOG_LINES, JOB_LOG_WIDTH = 40, 300
"""How much of a dead job's error log its failure message keeps: the last lines, each cut to a width
(faulthandler's list of extension modules is one line of thousands of characters)."""


class Executor:
    """One way runs execute, bound to the launcher settings that name it. Subclasses set ``name`` (the grid's
    ``launcher.executor``), the facts below where they differ from the defaults, and :meth:`run`."""

    name: ClassVar[str] = ""
    in_process: ClassVar[bool] = False
    """Its jobs run in this process, one at a time (each gets every CPU of the host)."""
    packs: ClassVar[bool] = False
    """It packs ``runs_per_job`` runs into one job (study.launch.packing); else one run per job."""
    simulated: ClassVar[bool] = False
    """Its runs are simulated (study.job.simulate): planted results, no device, no checkpoint, no claim, journals
    only, landed by one sync as the launch ends."""
    submits: ClassVar[bool] = False
    """It hands the jobs to a scheduler and returns at once: the scheduler holds the runs (and their claims)."""
    on_other_hosts: ClassVar[bool] = False
    """Its jobs run on other hosts: this host's device and rendering are not theirs, nor SQLite's locks."""
    requests_memory: ClassVar[bool] = False
    """The scheduler is told each job's memory (``mem_gb``, else what the plan says: study.launch.resources)."""

    def __init__(self, settings: LauncherSettings):
        self.settings = settings

    def parallel(self) -> int:
        """Jobs executing at once."""
        return 1 if self.in_process else self.settings.max_parallel

    def runs_per_job(self) -> int:
        return self.settings.runs_per_job if self.packs else 1

    def threads_per_job(self) -> int:
        """CPU threads of each job: ``cpus_per_task``, else this host's CPUs shared by the jobs at once."""
        from study.launch.packing import available_cpus

        return self.settings.cpus_per_task or max(1, available_cpus() // self.parallel())

    def node_memory(self) -> tuple[int | None, str]:
        """Bytes of memory of the node its jobs run on, and where the figure comes from; None where unknown."""
        return None, "no node"

    def run(self, jobs: Sequence, store, console, on_done: Callable[[], None], lines=None) -> list[Outcome]:
        """Execute (or submit) ``jobs``; one :class:`Outcome` per job's run, in order. ``store`` is asked why a
        job failed; ``on_done`` is called once per run that ends here; ``lines`` hears of each run started and
        ended (study.launch.launch_lines)."""
        raise NotImplementedError

    def settle(self, store, outcomes: Sequence[Outcome], run_dirs: dict[str, str], owner: str, console) -> None:
        """Once its jobs ran: drop this launcher's claims on them (a lapsed lease frees them all the same)."""
        with contextlib.suppress(Exception):
            store.release(owner, list(run_dirs))


class _Submitit(Executor):
    """The executors that run each unit (one job, or a pack) as a submitit job on this host."""

    def run(self, jobs, store, console, on_done, lines=None):
        return _Pool(self, jobs, store, console, on_done, lines).run()


class DebugExecutor(_Submitit):
    name = "debug"
    in_process = True


class LocalExecutor(_Submitit):
    name = "local"
    packs = True

    def node_memory(self):
        try:
            pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
            return pages * size, "this host's memory"
        except (ValueError, OSError, AttributeError):
            return None, "this host's memory (unknown)"


class SlurmExecutor(Executor):
    name = "slurm"
    packs = submits = on_other_hosts = requests_memory = True

    def node_memory(self):
        from study.launch.slurm import partition_memory

        return partition_memory(self.settings.partition)

    def run(self, jobs, store, console, on_done, lines=None):
        from study.launch import slurm

        folder = Path(jobs[0].run_dir).parent / "submitit" / time.strftime("%Y%m%d-%H%M%S")
        ids = slurm.submit(jobs, self.settings, folder)
        arrays = sorted({j.split("_")[0] for j, _ in ids.values()})
        say(console, f"submitted {len(ids)} runs as Slurm job array(s) {', '.join(arrays)} ",
            (f"(submitit logs: {folder}); follow with: study status --watch", "dim"))
        return [Outcome(job.run_id, "submitted", job_id=ids[job.run_id][0], log_path=ids[job.run_id][1])
                for job in jobs]

    def settle(self, store, outcomes, run_dirs, owner, console):
        """The jobs hold the claims now (each renews its run's lease while it trains, Slurm's queue the rest)."""
        store.set_submitted({o.run_id: o.job_id for o in outcomes}, run_dirs,
                            {o.run_id: o.log_path for o in outcomes if o.log_path})


class SimulateExecutor(Executor):
    name = "simulate"
    in_process = simulated = True

    def run(self, jobs, store, console, on_done, lines=None):
        """Each job called here, one after the other (no environment, network or GPU)."""
        outcomes = []
        for job in jobs:
            if lines is not None:
                lines.started([job.run_id])
            try:
                job()
                outcomes.append(Outcome(job.run_id, "done"))
            except Exception as e:  # noqa: BLE001 - one bad run must not stop the others; its journal says why
                outcomes.append(Outcome(job.run_id, "failed", error=f"{type(e).__name__}: {e}"))
                say(console, (f"run {job.run_id} failed", "red"), f": {type(e).__name__}: {e}")
            on_done()
            if lines is not None:
                lines.ended(job.run_id, outcomes[-1].state)
        return outcomes

    def settle(self, store, outcomes, run_dirs, owner, console):
        """One sync lands every simulated journal, as `study sync` would."""
        super().settle(store, outcomes, run_dirs, owner, console)
        landed = sum(store.sync(folder).inserted for folder in sorted({Path(d).parent for d in run_dirs.values()}))
        say(console, f"simulated {sum(o.state == 'done' for o in outcomes)} runs; landed {landed} records")


def _registry() -> dict[str, type[Executor]]:
    """The executors by name, in the order of the grid's ``EXECUTORS`` (the names a grid may give): each name
    there has its class here and each class its name there, or nothing that launches imports."""
    classes, todo = {}, [Executor]
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if cls.name:
            classes[cls.name] = cls
    if set(classes) != set(EXECUTORS):
        raise ImportError(f"executor classes {sorted(classes)} differ from the grid's EXECUTORS {list(EXECUTORS)}")
    return {name: classes[name] for name in EXECUTORS}


REGISTRY = _registry()


def executor_for(settings: LauncherSettings) -> Executor:
    """The executor ``settings`` name (``launcher.executor``, ``--executor``)."""
    cls = REGISTRY.get(settings.executor)
    if cls is None:
        raise LauncherSettingError("executor", f"unknown executor {settings.executor!r}; valid: {', '.join(REGISTRY)}")
    return cls(settings)


# -- what a debug or local job returns for runs another launcher held -----------------------------------------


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
            failures = len(e.claimed) < e.failures
            return NotRun(tuple(e.claimed), error=f"{type(e).__name__}: {e}" if failures else "")
        except RunClaimedError:
            return NotRun((self.call.run_id,))

    def checkpoint(self, *args, **kwargs):
        """submitit's preemption/timeout hook: the unit's own (a run requeues itself, a pack its runs), requeued
        wrapped as it was submitted; None (not requeued) for a unit without one."""
        own = getattr(self.call, "checkpoint", None)
        delayed = own(*args, **kwargs) if own is not None else None
        if delayed is not None:
            delayed.function = ClaimAware(delayed.function)
        return delayed


# -- the debug and local executors: units through submitit, max_parallel at a time -----------------------------


def _stop(signum, _frame):
    raise KeyboardInterrupt


class _Pool:
    """The units of ``jobs`` (one job, or several packed into one: study.launch.packing) as submitit jobs,
    ``parallel`` at a time (in this process: one, each collected as it is submitted)."""

    def __init__(self, executor: _Submitit, jobs: Sequence, store, console, on_done, lines):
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
