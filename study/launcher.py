"""Launch a grid: register its runs, then execute those not done through submitit.

Executors differ by one setting: ``debug`` runs in this process, ``local`` in child processes
(at most ``max_parallel`` at once), ``slurm`` as job arrays (:mod:`study.slurm`). A run whose process
died (launcher killed, machine rebooted) is found by its host and pid and launched again: it resumes
its attempt from its latest checkpoint (see :mod:`agent.checkpoint`); one still alive is left alone,
so relaunching never runs anything twice at once.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import time
from pathlib import Path

import submitit
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from study.errors import LaunchError
from study.grid import EXECUTORS, Grid
from study.runner import RunJob, code_version
from study.store import Store


@dataclasses.dataclass
class LaunchReport:
    total: int
    already_done: int
    still_running: int
    launched: int
    done: int
    failed: list[str]

    @property
    def ok(self) -> bool:
        return not self.failed


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _alive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def plan(store: Store, grid: Grid) -> tuple[list[str], list[str], int]:
    """Split the grid's runs into (to launch, still running, done); mark dead 'running' runs preempted."""
    states = store.run_states([r.run_id for r in grid.runs])
    host = socket.gethostname()
    todo, running, done, dead = [], [], 0, []
    for run in grid.runs:
        state = states[run.run_id]
        if state["status"] == "done":
            done += 1
        elif state["status"] == "running" and not (state["host"] == host and not _alive(state["pid"])):
            running.append(run.run_id)
        else:
            if state["status"] == "running":
                dead.append(run.run_id)
            todo.append(run.run_id)
    if dead:
        store.mark(dead, "preempted", error="its process died before it finished")
    return todo, running, done


def launch(grid: Grid, db_url: str, *, executor: str | None = None, max_parallel: int | None = None,
           device: str | None = None, run_root: str | Path = "runs", console: Console | None = None,
           progress: bool = True) -> LaunchReport:
    settings = grid.launcher
    executor = executor or settings.executor
    max_parallel = max_parallel or settings.max_parallel
    device = device or settings.device
    if executor not in EXECUTORS:
        raise LaunchError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if executor == "slurm":
        raise LaunchError("the slurm executor is not available yet; valid here: debug, local")
    if max_parallel < 1:
        raise LaunchError(f"max_parallel must be >= 1; got {max_parallel}")
    console = console or Console(stderr=True)
    store = Store(db_url, migrate=True)  # the one place migrations run before jobs start
    counts = store.register(grid)
    todo, running, done = plan(store, grid)
    console.print(f"study [bold]{grid.name}[/]: {counts['runs']} runs ({counts['new']} new), "
                  f"{done} done, {len(running)} running elsewhere, {len(todo)} to launch "
                  f"[dim]({executor} executor, db {store.url})[/]")
    report = LaunchReport(total=counts["runs"], already_done=done, still_running=len(running),
                          launched=len(todo), done=0, failed=[])
    if not todo:
        return report
    root = Path(run_root).resolve() / grid.name
    parallel = 1 if executor == "debug" else max_parallel
    threads = max(1, cpu_count() // parallel)
    version = code_version()
    jobs = [RunJob(run_id=rid, db_url=store.url, run_dir=str(root / rid), device=device, device_index=i,
                   threads=threads, code_version=version, checkpointing=settings.checkpoint)
            for i, rid in enumerate(todo)]
    store.close()
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, disable=not progress) as bar:
        task = bar.add_task(f"{grid.name} runs done", total=report.total, completed=done)
        _execute(jobs, executor, parallel, settings.timeout_min, report,
                 on_done=lambda: bar.advance(task), console=console)
    return report


def _executor(kind: str, folder: Path, timeout_min: int, cpus: int) -> submitit.Executor:
    ex = submitit.AutoExecutor(folder=folder, cluster=kind)
    ex.update_parameters(timeout_min=timeout_min, cpus_per_task=cpus)
    return ex


def _execute(jobs: list[RunJob], kind: str, parallel: int, timeout_min: int, report: LaunchReport,
             on_done, console: Console) -> None:
    queue = list(jobs)
    in_flight: list[tuple[RunJob, submitit.Job]] = []

    def collect(job: RunJob, handle: submitit.Job) -> None:
        try:
            handle.result()
            report.done += 1
        except Exception as e:  # the run marked itself failed; say which and go on
            report.failed.append(job.run_id)
            console.print(f"[red]run {job.run_id} failed[/]: {str(e).strip().splitlines()[-1] if str(e) else e}"
                          f"  [dim](log: {_log_of(handle)})[/]")
        on_done()

    interrupted = False

    def stop(signum, _frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop) if kind != "debug" else None
    try:
        while queue or in_flight:
            while queue and len(in_flight) < parallel:
                job = queue.pop(0)
                ex = _executor(kind, Path(job.run_dir) / "submitit", timeout_min, job.threads)
                in_flight.append((job, ex.submit(job)))
                if kind == "debug":
                    collect(*in_flight.pop())
            for pair in [p for p in in_flight if p[1].done()]:
                in_flight.remove(pair)
                collect(*pair)
            if in_flight:
                time.sleep(0.5)
    except KeyboardInterrupt:
        interrupted = True
        for _job, handle in in_flight:
            handle.cancel(check=False)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if interrupted and in_flight:
            store = Store(jobs[0].db_url)
            store.mark([j.run_id for j, _ in in_flight], "preempted", error="launch interrupted")
            store.close()


def _log_of(handle: submitit.Job) -> str:
    try:
        return str(handle.paths.stdout)
    except Exception:
        return "?"
