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
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import ClassVar

from study.console import say
from study.errors import LauncherSettingError
from study.grid.launcher_settings import EXECUTORS, LauncherSettings
from study.launch.outcomes import Outcome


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
        from study.launch.pool import Pool

        return Pool(self, jobs, store, console, on_done, lines).run()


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
