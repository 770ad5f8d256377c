"""Several runs per GPU: k jobs in k processes of one scheduler job, the CPU threads split between them.

Used by the local and Slurm executors when ``runs_per_job`` is above 1.

One DrQ-v2 run leaves most of an H100 idle (the environment and rendering are on the CPU), so the
local and Slurm executors can submit a :class:`PackedJob` of k :class:`study.job.runner.RunJob` s instead
of k jobs. Each run gets its own process (own torch thread pool, own EGL context, own crash) with
``threads / k`` torch threads; every run records its own results and failure in the database, so a
failing run never takes the others' results with it. The launcher decides k and which runs share a GPU.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from study.errors import LaunchError, PackFailedError, RunClaimedError


def split_threads(total: int, k: int) -> list[int]:
    """``total`` CPU threads over ``k`` jobs as evenly as possible, at least one each."""
    if k < 1:
        raise LaunchError(f"a packed job needs at least one run; got {k}")
    return [max(1, total // k + (i < total % k)) for i in range(k)]


def available_cpus() -> int:
    """CPUs this process may use (the Slurm allocation, not the whole node), at most ``OMP_NUM_THREADS`` where
    that is set: the cap torch's own thread pool follows, so a host shared with others (a test suite, a user's
    login node) caps the threads of every run it starts with that one variable."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    cap = os.environ.get("OMP_NUM_THREADS", "").strip()
    return min(cpus, int(cap)) if cap.isdigit() and int(cap) > 0 else cpus


def units(jobs: Sequence[Any], per_job: int) -> list[list[Any]]:
    """``jobs`` in consecutive groups of ``per_job``: the runs each scheduler job holds."""
    return [list(jobs[i:i + per_job]) for i in range(0, len(jobs), per_job)]


def submission(unit: Sequence[Any], threads: int = 0) -> Any:
    """What one scheduler job runs for ``unit``: its only run, or a PackedJob of its runs."""
    return unit[0] if len(unit) == 1 else PackedJob(list(unit), threads=threads)


def done_runs(db_url: str, run_ids: Sequence[str]) -> set[str] | None:
    """Which of ``run_ids`` the database calls done; None when it cannot say (e.g. a journal-only cluster)."""
    from study.store import Store

    try:
        store = Store(db_url)
        try:
            states = store.run_states(list(run_ids))
        finally:
            store.close()
    except Exception:  # noqa: BLE001 - the caller decides what "unknown" means
        return None
    return {rid for rid in run_ids if (states.get(rid) or {}).get("status") == "done"}


def _run_one(job: Any, threads: int) -> Any:
    os.environ["OMP_NUM_THREADS"] = str(threads)  # for libraries that read it after this point
    import torch

    torch.set_num_threads(threads)
    if dataclasses.is_dataclass(job) and any(f.name == "threads" for f in dataclasses.fields(job)):
        job = dataclasses.replace(job, threads=threads)  # RunJob sets torch threads itself
    return job()


@dataclasses.dataclass
class PackedJob:
    """Run ``jobs`` (RunJobs sharing one GPU, or any picklable callables) at once, one process each.

    A requeued pack (Slurm preemption or time limit) starts again: runs already done are skipped and
    the others resume from their checkpoints.
    """

    jobs: Sequence[Any]
    threads: int = 0
    """CPU threads of the whole pack (0: every CPU this process may use)."""

    def __call__(self) -> list[Any]:
        """Results in job order (None for a run already done); raises PackFailedError naming every job
        that failed, after all have ended (and which of them another launcher held)."""
        from study.job.runner import stop_on_sigterm

        todo = [i for i, job in enumerate(self.jobs) if not _already_done(job)]
        outcomes: dict[int, tuple[bool, Any]] = {i: (True, None) for i in range(len(self.jobs)) if i not in todo}
        if todo:
            per_job = split_threads(self.threads or available_cpus(), len(todo))
            ctx = multiprocessing.get_context("spawn")  # fresh interpreters: no forked CUDA or GL state
            with ProcessPoolExecutor(max_workers=len(todo), mp_context=ctx, max_tasks_per_child=1) as pool:
                futures = {i: pool.submit(_run_one, self.jobs[i], t) for i, t in zip(todo, per_job, strict=True)}
                stop_on_sigterm(_pass_on)  # each run records that it was interrupted; their ends end the pack
                for i, future in futures.items():
                    try:
                        outcomes[i] = (True, future.result())
                    except BaseException as e:  # noqa: BLE001 - every failure is reported below
                        outcomes[i] = (False, e)
        failed = [(i, outcomes[i][1]) for i in sorted(outcomes) if not outcomes[i][0]]
        if failed:
            names = "; ".join(f"job {i} ({getattr(self.jobs[i], 'run_id', type(self.jobs[i]).__name__)}): "
                              f"{type(e).__name__}: {e}" for i, e in failed)
            claimed = tuple(self.jobs[i].run_id for i, e in failed if isinstance(e, RunClaimedError))
            raise PackFailedError(f"{len(failed)} of {len(self.jobs)} packed runs failed: {names}", claimed,
                                  len(failed))
        return [outcomes[i][1] for i in range(len(self.jobs))]

    def checkpoint(self, *args, **kwargs):
        """submitit's preemption/timeout hook: mark the runs preempted and requeue the whole pack."""
        import submitit

        for job in self.jobs:
            if hasattr(job, "checkpoint"):
                job.checkpoint()
        return submitit.helpers.DelayedSubmission(self)


def _pass_on(signum, _frame) -> None:
    """A pack's SIGTERM to its runs' processes (each stops as told: study.job.runner.stop_on_sigterm)."""
    for child in multiprocessing.active_children():
        with contextlib.suppress(OSError):  # ended meanwhile
            os.kill(child.pid, signum)


def _already_done(job: Any) -> bool:
    """Whether the database says ``job``'s run is done (a requeued pack skips it), or for a journal-only job
    (the database is not its host's to read) its journal; False when unknown: the run's own start decides, and
    for a job whose run is done by design (a probe: ``of_done_run``)."""
    run_id, db_url = getattr(job, "run_id", None), getattr(job, "db_url", None)
    if run_id is None or db_url is None or getattr(job, "of_done_run", False):
        return False
    if getattr(job, "direct_db", True) is False:
        from study import journal

        return journal.finished(journal.journal_path(job.run_dir), run_id)
    return run_id in (done_runs(db_url, [run_id]) or set())
