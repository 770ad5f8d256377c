"""Launch a grid: register its runs, then execute those not done through submitit.

Executors differ by one setting: ``debug`` runs in this process, ``local`` in child processes
(at most ``max_parallel`` at once), ``slurm`` as job arrays (:mod:`study.slurm`). A run whose process
died (launcher killed, machine rebooted) is found by its host and pid and launched again: it resumes
its attempt from its latest checkpoint (see :mod:`agent.checkpoint`); one still alive is left alone,
so relaunching never runs anything twice at once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import socket
import time
import uuid
from pathlib import Path

import submitit
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from study import names, packing
from study.errors import LaunchError
from study.grid import EXECUTORS, Grid, LauncherSettings
from study.liveness import plan
from study.runner import RunJob, code_version
from study.store import Store

JOB_LOG_LINES, JOB_LOG_WIDTH = 40, 300
"""How much of a dead job's error log its failure message keeps: the last lines, each cut to a width
(faulthandler's list of extension modules is one line of thousands of characters)."""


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


def claim(store: Store, todo: list[str], running: list[str], console: Console) -> tuple[list[str], str]:
    """Claim the runs ``todo`` for this launcher (a lease in the database, see ``Store.claim``); the runs
    another launcher claimed first join ``running``. Returns the claimed runs and this launcher's token,
    ``host:pid:random`` (so that a relaunch on the same host knows a killed launcher's claims lapsed)."""
    owner = f"{socket.gethostname()[:40]}:{os.getpid()}:{uuid.uuid4().hex[:16]}"
    claimed = store.claim(todo, owner)
    lost = [rid for rid in todo if rid not in set(claimed)]
    if lost:
        console.print(f"{len(lost)} runs were claimed by another launcher meanwhile: not run twice")
        running.extend(lost)
    return claimed, owner


def settings_for(grid: Grid, **overrides) -> LauncherSettings:
    """The grid's launcher settings with command-line overrides (None: keep the grid's)."""
    values = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(values) - {f.name for f in dataclasses.fields(LauncherSettings)}
    if unknown:
        raise LaunchError(f"unknown launcher setting {sorted(unknown)[0]!r}")
    settings = dataclasses.replace(grid.launcher, **values)
    if settings.executor not in EXECUTORS:
        raise LaunchError(f"unknown executor {settings.executor!r}; valid: {', '.join(EXECUTORS)}")
    if settings.max_parallel < 1:
        raise LaunchError(f"max_parallel must be >= 1; got {settings.max_parallel}")
    return settings


def launch(grid: Grid, db_url: str, *, executor: str | None = None, max_parallel: int | None = None,
           device: str | None = None, run_root: str | Path = "runs", console: Console | None = None,
           progress: bool = True, settings: LauncherSettings | None = None) -> LaunchReport:
    settings = settings or settings_for(grid, executor=executor, max_parallel=max_parallel, device=device)
    console = console or Console(stderr=True)
    store = Store(db_url, migrate=True)  # the one place migrations run before jobs start
    counts = store.register(grid)
    store.sync(run_root)  # land journal-only results first, so finished runs are not run again
    todo, running, done = plan(store, [r.run_id for r in grid.runs])
    todo, owner = claim(store, todo, running, console)
    joined = f", {counts['shared']} registered by other studies" if counts["shared"] else ""
    console.print(f"study [bold]{grid.name}[/]: {counts['runs']} runs ({counts['new']} new{joined}), "
                  f"{done} done, {len(running)} running elsewhere, {len(todo)} to launch "
                  f"[dim]({settings.executor} executor, db {store.url})[/]")
    report = LaunchReport(total=counts["runs"], already_done=done, still_running=len(running),
                          launched=len(todo), done=0, failed=[])
    root = Path(run_root).resolve() / grid.name
    run_dirs = {rid: str(root / rid) for rid in todo}
    start_runs(store, todo, run_dirs, settings, report, console, progress, title=grid.name, owner=owner)
    return report


def start_runs(store: Store, todo: list[str], run_dirs: dict[str, str], settings: LauncherSettings,
               report: LaunchReport, console: Console, progress: bool, title: str, owner: str,
               from_scratch: bool = False) -> None:
    """Execute (local, debug) or submit (slurm) the runs ``todo``, claimed by ``owner`` (:func:`claim`);
    closes ``store``. Local executions drop their claims when they end; Slurm jobs hold theirs (each job
    renews its run's lease while it trains, and Slurm's queue holds the rest)."""
    if not todo:
        store.close()
        return
    if settings.tensorboard:  # missing tensorboard: one line now, not a failure in every run
        from study import tensorboard_events

        try:
            tensorboard_events.require()
        except Exception:
            with contextlib.suppress(Exception):  # nothing started: the runs are free for the next launch
                store.release(owner)
            store.close()
            raise
    if settings.executor == "slurm":
        _start_runs(store, todo, run_dirs, settings, report, console, progress, title, owner, from_scratch)
        return
    try:
        _start_runs(store, todo, run_dirs, settings, report, console, progress, title, owner, from_scratch)
    finally:
        with contextlib.suppress(Exception):  # a lapsed lease frees the runs all the same
            ending = Store(store.url)
            ending.release(owner)
            ending.close()


def _start_runs(store: Store, todo: list[str], run_dirs: dict[str, str], settings: LauncherSettings,
                report: LaunchReport, console: Console, progress: bool, title: str, owner: str,
                from_scratch: bool = False) -> None:
    kind = settings.executor
    if kind == "simulate":
        simulate_runs(store, todo, run_dirs, settings, report, console, progress, title, owner)
        return
    parallel = 1 if kind == "debug" else settings.max_parallel
    per_job = 1 if kind == "debug" else settings.runs_per_job  # a pack shares its job's GPU and CPUs
    threads = settings.cpus_per_task or max(1, cpu_count() // parallel)
    version = code_version()
    # Journal-only runs cannot read their config from the database: it travels with the job.
    configs = {rid: store.run_config(rid) for rid in todo} if not settings.direct_db else {}
    jobs = [RunJob(run_id=rid, db_url=store.url, run_dir=run_dirs[rid], device=settings.device,
                   device_index=i // per_job, threads=threads, code_version=version, checkpointing=settings.checkpoint,
                   direct_db=settings.direct_db, config=configs.get(rid), speed=dict(settings.speed), lease=owner,
                   database=store.database_id, from_scratch=from_scratch, tensorboard=settings.tensorboard)
            for i, rid in enumerate(todo)]
    if kind == "slurm":
        from study import slurm

        folder = Path(run_dirs[todo[0]]).parent / "submitit" / time.strftime("%Y%m%d-%H%M%S")
        ids = slurm.submit(jobs, settings, folder)
        store.set_job_ids(ids)
        store.close()
        arrays = sorted({j.split("_")[0] for j in ids.values()})
        console.print(f"submitted {len(ids)} runs as Slurm job array(s) {', '.join(arrays)} "
                      f"[dim](submitit logs: {folder}); follow with: study status --watch[/]")
        return
    store.close()
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, disable=not progress) as bar:
        task = bar.add_task(f"{title} runs done", total=report.total, completed=report.already_done)
        _execute(packing.units(jobs, per_job), kind, parallel, settings.timeout_min, report,
                 on_done=lambda: bar.advance(task), console=console)


def simulate_runs(store: Store, todo: list[str], run_dirs: dict[str, str], settings: LauncherSettings,
                  report: LaunchReport, console: Console, progress: bool, title: str, owner: str) -> None:
    """The simulate executor (:mod:`study.simulate`): each run in this process, journal only, then one sync
    lands every journal through the ingest path, as ``study sync`` would. Closes ``store``."""
    from study.simulate import SimulatedRunJob

    version = code_version()
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    try:
        with Progress(*columns, console=console, disable=not progress) as bar:
            task = bar.add_task(f"{title} runs simulated", total=report.total, completed=report.already_done)
            for rid in todo:
                job = SimulatedRunJob(run_id=rid, db_url=store.url, run_dir=run_dirs[rid], code_version=version,
                                      config=store.run_config(rid), direct_db=False, checkpointing=False,
                                      speed=dict(settings.speed), database=store.database_id,
                                      tensorboard=settings.tensorboard)
                try:
                    job()
                    report.done += 1
                except Exception as e:  # noqa: BLE001 - one bad run must not stop the others; its journal says why
                    report.failed.append(rid)
                    console.print(f"[red]run {rid} failed[/]: {type(e).__name__}: {e}")
                bar.advance(task)
        landed = sum(store.sync(folder).inserted for folder in sorted({Path(run_dirs[r]).parent for r in todo}))
        console.print(f"simulated {report.done} runs; landed {landed} records")
    finally:
        store.close()


def retry(db_url: str, *, statuses: tuple[str, ...] = ("failed",), study: str | None = None,
          settings: LauncherSettings, console: Console | None = None, progress: bool = True,
          run_root: str | Path = "runs", from_scratch: bool = False) -> LaunchReport:
    """Launch again the runs in ``statuses`` (of one study or all): each resumes from its checkpoint, or
    with ``from_scratch`` starts a new attempt without reading it."""
    console = console or Console(stderr=True)
    store = Store(db_url, migrate=True)
    runs = store.runs_frame(study)
    chosen = runs[runs["status"].isin(statuses)].drop_duplicates("run_id")  # a shared run is one run
    todo, running, _ = plan(store, list(chosen["run_id"]))
    todo, owner = claim(store, todo, running, console)
    report = LaunchReport(total=len(chosen), already_done=0, still_running=len(running), launched=len(todo),
                          done=0, failed=[])
    console.print(f"retrying {len(todo)} {'/'.join(statuses)} runs" + (f" of {study}" if study else "")
                  + (f" ({len(running)} still held by the scheduler)" if running else ""))
    run_dirs = _retry_dirs(store, chosen.set_index("run_id"), todo, run_root, console)
    start_runs(store, todo, run_dirs, settings, report, console, progress, title=study or "retry", owner=owner,
               from_scratch=from_scratch)
    return report


def _retry_dirs(store: Store, runs, todo: list[str], run_root: str | Path, console: Console) -> dict[str, str]:
    """Where each retried run resumes: its recorded directory if that lies inside ``run_root`` (a path from
    the database or an export is never followed outside it), else a fresh one there."""
    root, states, out = Path(run_root).resolve(), store.run_states(todo), {}
    for rid in todo:
        recorded = states[rid]["run_dir"]
        here = names.inside(root, recorded)
        if recorded and here is None:
            console.print(f"[yellow]run {rid}: its recorded directory {recorded} is outside the run root {root}; "
                          f"not followed, the run starts in a directory of its own there[/]")
        out[rid] = str(here or root / names.check_study_name(runs.loc[rid, "study"], f"run {rid}") / rid)
    return out


def cancel(db_url: str, study: str) -> list[str]:
    """Cancel the Slurm jobs of a study's unfinished runs and mark those runs failed ('cancelled')."""
    from study import slurm

    store = Store(db_url)
    runs = store.runs_frame(study)
    if runs.empty:
        raise LaunchError(f"no study {study!r} in {store.url}; studies: {', '.join(store.studies()) or '(none)'}")
    open_runs = runs[(runs["status"] != "done") & runs["job_id"].notna()]
    job_ids = sorted(set(open_runs["job_id"]))
    slurm.cancel(job_ids)
    store.mark(list(open_runs["run_id"]), "failed", error="cancelled with study cancel")
    store.close()
    return job_ids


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


def _executor(kind: str, folder: Path, timeout_min: int, cpus: int) -> submitit.Executor:
    ex = submitit.AutoExecutor(folder=folder, cluster=kind)
    ex.update_parameters(timeout_min=timeout_min, cpus_per_task=cpus)
    return ex


def _execute(units: list[list[RunJob]], kind: str, parallel: int, timeout_min: int, report: LaunchReport,
             on_done, console: Console) -> None:
    """Run each unit (one RunJob, or several packed into one job: study.packing) as one submitit job,
    ``parallel`` jobs at a time."""
    queue = list(units)
    in_flight: list[tuple[list[RunJob], submitit.Job]] = []

    def collect(unit: list[RunJob], handle: submitit.Job) -> None:
        try:
            handle.result()
            failed: set[str] = set()
        except Exception as e:  # the runs marked themselves failed in the database; say why and go on
            failed, job_error = _failed_runs(unit), _job_error(e)
            if "is claimed by another launcher" in job_error:  # RunClaimedError: the job did not run it
                claimed = {j.run_id for j in unit if j.run_id in failed}
                console.print(f"[yellow]{', '.join(sorted(claimed))}: claimed by another launcher before the "
                              "job started; not run twice[/]")
                report.still_running += len(claimed)
                report.launched -= len(claimed)
                failed -= claimed
                unit = [j for j in unit if j.run_id not in claimed]
            if not failed:  # e.g. a crash while the process tore down, after every result had landed
                console.print(f"[yellow]job of {', '.join(j.run_id for j in unit)} ended badly after its runs "
                              f"finished[/]: {job_error.splitlines()[0]}  [dim](log: {_log_of(handle)})[/]")
        for job in unit:
            if job.run_id not in failed:
                report.done += 1
            else:
                report.failed.append(job.run_id)
                own, error = _run_error(job, job_error)
                # A run's own error keeps its traceback in the database; a job that died without a
                # result left only the end of its log, which is worth seeing here.
                shown = error.strip().splitlines()[0] if own else error.replace("\n", "\n  ")
                console.print(f"[red]run {job.run_id} failed[/]: {shown}  [dim](log: {_log_of(handle)})[/]")
            on_done()

    interrupted = False

    def stop(signum, _frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop) if kind != "debug" else None
    try:
        while queue or in_flight:
            while queue and len(in_flight) < parallel:
                unit = queue.pop(0)
                call = packing.submission(unit, threads=unit[0].threads)
                folder = Path(unit[0].run_dir) / "submitit"
                ex = _executor(kind, folder, timeout_min, unit[0].threads)
                with _controller_stderr(folder if kind == "local" else None):
                    in_flight.append((unit, ex.submit(call)))
                if kind == "debug":
                    collect(*in_flight.pop())
            for pair in [p for p in in_flight if p[1].done()]:
                in_flight.remove(pair)
                collect(*pair)
            if in_flight:
                time.sleep(0.5)
    except KeyboardInterrupt:
        interrupted = True
        for _unit, handle in in_flight:
            handle.cancel(check=False)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if interrupted and in_flight:
            store = Store(in_flight[0][0][0].db_url)
            store.mark([j.run_id for unit, _ in in_flight for j in unit], "preempted", error="launch interrupted")
            store.close()


def _failed_runs(unit: list[RunJob]) -> set[str]:
    """Which runs of a job that raised did not finish: those the database does not call done (all, if
    it cannot say). A job can fail after its runs finished, e.g. a crash while its process exits."""
    ids = [j.run_id for j in unit]
    return set(ids) - (packing.done_runs(unit[0].db_url, ids) or set())


def _job_error(e: Exception) -> str:
    """What a job's failure says: the run's exception, or for a process that died without a result
    (killed, or a crash in native code) submitit's account with the end of the job's error log."""
    lines = f"{type(e).__name__}: {e}".strip().splitlines()
    kept = lines[:2] + lines[2:][-JOB_LOG_LINES:]
    return "\n".join(line if len(line) <= JOB_LOG_WIDTH else line[:JOB_LOG_WIDTH] + " ..." for line in kept)


def _run_error(job: RunJob, job_error: str) -> tuple[bool, str]:
    """``(True, the error the run recorded)``, or when its process died before it could record one,
    ``(False, job_error)``, which becomes the run's error so that ``study status`` says why, not 'running'."""
    store = Store(job.db_url)
    try:
        error = store.run_error(job.run_id)
        if error:
            return True, error
        if store.run_states([job.run_id])[job.run_id]["status"] == "running":
            store.mark([job.run_id], "failed", error=job_error)
        return False, job_error
    finally:
        store.close()


def _log_of(handle: submitit.Job) -> str:
    try:
        return str(handle.paths.stdout)
    except Exception:
        return "?"
