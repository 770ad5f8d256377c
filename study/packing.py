"""Several runs per GPU: k jobs in k processes of one scheduler job, the CPU threads split between them.

One DrQ-v2 run leaves most of an H100 idle (the environment and rendering are on the CPU), so the
local and Slurm executors can submit a :class:`PackedJob` of k :class:`study.runner.RunJob` s instead
of k jobs. Each run gets its own process (own torch thread pool, own EGL context, own crash) with
``threads / k`` torch threads; every run records its own results and failure in the database, so a
failing run never takes the others' results with it. The launcher decides k and which runs share a GPU.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from study.errors import LaunchError


def split_threads(total: int, k: int) -> list[int]:
    """``total`` CPU threads over ``k`` jobs as evenly as possible, at least one each."""
    if k < 1:
        raise LaunchError(f"a packed job needs at least one run; got {k}")
    return [max(1, total // k + (i < total % k)) for i in range(k)]


def available_cpus() -> int:
    """CPUs this process may use (the Slurm allocation, not the whole node)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _run_one(job: Any, threads: int) -> Any:
    os.environ["OMP_NUM_THREADS"] = str(threads)  # for libraries that read it after this point
    import torch

    torch.set_num_threads(threads)
    if dataclasses.is_dataclass(job) and any(f.name == "threads" for f in dataclasses.fields(job)):
        job = dataclasses.replace(job, threads=threads)  # RunJob sets torch threads itself
    return job()


@dataclasses.dataclass
class PackedJob:
    """Run ``jobs`` (picklable callables, e.g. RunJobs on one GPU) at once, one process each."""

    jobs: Sequence[Any]
    threads: int = 0
    """CPU threads of the whole pack (0: every CPU this process may use)."""

    def __call__(self) -> list[Any]:
        """Results in job order; raises LaunchError naming every job that failed, after all have ended."""
        k = len(self.jobs)
        per_job = split_threads(self.threads or available_cpus(), k)
        ctx = multiprocessing.get_context("spawn")  # fresh interpreters: no forked CUDA or GL state
        with ProcessPoolExecutor(max_workers=k, mp_context=ctx, max_tasks_per_child=1) as pool:
            futures = [pool.submit(_run_one, job, t) for job, t in zip(self.jobs, per_job, strict=True)]
            outcomes = []
            for future in futures:
                try:
                    outcomes.append((True, future.result()))
                except BaseException as e:  # noqa: BLE001 - every failure is reported below
                    outcomes.append((False, e))
        failed = [(i, e) for i, (ok, e) in enumerate(outcomes) if not ok]
        if failed:
            names = "; ".join(f"job {i} ({getattr(self.jobs[i], 'run_id', type(self.jobs[i]).__name__)}): "
                              f"{type(e).__name__}: {e}" for i, e in failed)
            raise LaunchError(f"{len(failed)} of {k} packed runs failed: {names}")
        return [value for _, value in outcomes]
