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
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import submitit
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from agent.plugins import Plugin
from study import journal, names, packing, placement, resources, retention
from study.console import data_console, say
from study.errors import ConfigError, DatabaseError, LaunchError
from study.grid import Grid
from study.liveness import claim_token, plan, recover
from study.preflight import refuse_unready
from study.runner import RunJob, code_version
from study.settings import LauncherSettings
from study.store import Store, reading

JOB_LOG_LINES, JOB_LOG_WIDTH = 40, 300
"""How much of a dead job's error log its failure message keeps: the last lines, each cut to a width
(faulthandler's list of extension modules is one line of thousands of characters)."""


OUTCOMES = ("done", "failed", "submitted", "claimed")
"""What became of one job's run: it finished, it failed, it was handed to Slurm (which now holds it), or
another launcher claimed it before the job started (so it was not run twice)."""


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What :func:`run_jobs` says of one job's run."""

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


def launcher_console() -> Console:
    """Where the launcher speaks: stderr, each message on one line however wide the terminal (a run id, a
    path or an error stays whole for grep and for a log file; a terminal wraps it for the eye)."""
    return data_console(stderr=True, soft_wrap=True)


def threads_per_job(settings: LauncherSettings) -> int:
    """CPU threads of each job: ``cpus_per_task``, else this host's CPUs shared by ``max_parallel`` jobs (one
    job at a time for the in-process executors)."""
    parallel = 1 if settings.executor in ("debug", "simulate") else settings.max_parallel
    return settings.cpus_per_task or max(1, packing.available_cpus() // parallel)


def claim(store: Store, todo: list[str], console: Console) -> tuple[list[str], list[str], str]:
    """Claim the runs ``todo`` for this launcher (a lease in the database, see ``Store.claim``). Returns the
    runs claimed, those another launcher claimed first, and this launcher's token, ``host:pid:random`` (so
    that a relaunch on the same host knows a killed launcher's claims lapsed)."""
    owner = claim_token(socket.gethostname(), os.getpid(), uuid.uuid4().hex)
    claimed = store.claim(todo, owner)
    lost = [rid for rid in todo if rid not in set(claimed)]
    if lost:
        say(console, f"{len(lost)} runs were claimed by another launcher meanwhile: not run twice")
    return claimed, lost, owner


def launch(grid: Grid, db_url: str, settings: LauncherSettings | None = None, *, run_root: str | Path = "runs",
           console: Console | None = None, progress: bool = True, only: Collection[str] | None = None
           ) -> LaunchReport:
    """Register ``grid`` and run (or submit) every run of it that is neither done nor held elsewhere, with
    ``settings`` (default: the grid's own; overrides go through ``LauncherSettings.with_overrides``); with
    ``only``, of those runs only these (an adaptive study's wave: study.adaptive)."""
    settings = settings or grid.launcher
    console = console or launcher_console()
    refuse_unready(settings)  # a device or rendering this host lacks: one line, before anything is written
    store = Store(db_url, migrate=True)  # the one place migrations run before jobs start
    try:
        refuse_changed_plugins(store, grid)
        counts = store.register(grid)
        store.sync(run_root)  # land journal-only results first, so finished runs are not run again
        todo, running, done = plan(store, [r.run_id for r in grid.runs if only is None or r.run_id in only])
        todo, lost, owner = claim(store, todo, console)
        joined = f", {counts['shared']} registered by other studies" if counts["shared"] else ""
        say(console, "study ", (grid.name, "bold"), f": {counts['runs']} runs ({counts['new']} new{joined}), "
            f"{done} done, {len(running) + len(lost)} running elsewhere, {len(todo)} to launch ",
            (f"({settings.executor} executor, db {store.url})", "dim"))
        if todo and not placement.is_quiet(settings, store.url, run_root):
            say(console, placement.writes_line(settings, store.url, run_root)[1])
        release_leftovers(store, [r.run_id for r in grid.runs], run_root, console)
        root = Path(run_root).resolve() / grid.name
        outcomes = start_runs(store, {rid: str(root / rid) for rid in todo}, settings, owner, console,
                              progress=progress, title=grid.name, total=counts["runs"], already_done=done,
                              plugins=grid.plugins)
    finally:
        store.close()
    return LaunchReport(total=counts["runs"], already_done=done, held=len(running) + len(lost),
                        outcomes=tuple(outcomes))


def refuse_changed_plugins(store: Store, grid: Grid) -> None:
    """A plugin whose file changed since the study registered runs with it would mix two versions of an op in one
    study's results: refused in one line, before anything is written."""
    hashes = {p.module: p.sha256 for p in grid.plugins}
    if not hashes or grid.name not in store.studies():
        return
    for config in reading.runs(store, grid.name)["config"]:
        for entry in config.get("plugins", ()):
            now = hashes.get(entry["module"])
            if now is not None and now != entry["sha256"]:
                raise LaunchError(f"{grid.path}: plugin {entry['module']} changed since study {grid.name} registered "
                                  f"its runs (sha256 {entry['sha256'][:12]}, now {now[:12]}): restore the file, or "
                                  "register the new version as a study of its own (a new study: name in the grid, "
                                  "then study launch GRID)")


def release_leftovers(store: Store, run_ids: Sequence[str], run_root: str | Path, console: Console) -> None:
    """Delete what done runs of ``run_ids`` still hold that their keep setting does not keep (a job killed between
    its finish record and its release: study.retention), in one line when there was any."""
    found, _held = retention.leftovers(store, run_root, run_ids)
    if found:
        freed = sum(retention.collect(store, leftover) for leftover in found)
        console.print(f"released {freed / 1e6:,.1f} MB that {len(found)} done runs no longer need")


def start_runs(store: Store, run_dirs: dict[str, str], settings: LauncherSettings, owner: str, console: Console,
               *, progress: bool = True, title: str = "", total: int = 0, already_done: int = 0,
               from_scratch: bool = False, plugins: Sequence[Plugin] = ()) -> list[Outcome]:
    """Run (debug, local, simulate) or submit (slurm) the runs of ``run_dirs`` (``{run_id: its directory}``),
    claimed by ``owner`` (:func:`claim`). Local executions drop their claims when they end; Slurm jobs hold
    theirs (each job renews its run's lease while it trains, and Slurm's queue holds the rest)."""
    if not run_dirs:
        return []
    try:
        _refuse_linked_folders(run_dirs)
        if settings.tensorboard:  # missing tensorboard: one line now, not a failure in every run
            from study import tensorboard_events

            tensorboard_events.require()
        jobs = run_jobs_for(store, run_dirs, settings, owner, from_scratch, plugins)
        columns = (TextColumn("{task.description}", style="bold", markup=False), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn())
        lines = _launch_lines(console, settings, progress, title, total or len(jobs), already_done, store, len(jobs))
        with Progress(*columns, console=console, disable=not progress or settings.executor == "slurm") as bar:
            task = bar.add_task(f"{title} runs done", total=total or len(jobs), completed=already_done)
            outcomes = run_jobs(jobs, settings, console=console, store=store, on_done=lambda: bar.advance(task),
                                lines=lines)
        if lines is not None:
            lines.close()
    except BaseException:
        with contextlib.suppress(Exception):  # nothing more starts: the runs are free for the next launch
            store.release(owner, list(run_dirs))
        raise
    if settings.executor == "slurm":
        store.set_submitted({o.run_id: o.job_id for o in outcomes}, run_dirs,
                            {o.run_id: o.log_path for o in outcomes if o.log_path})
    else:
        with contextlib.suppress(Exception):  # a lapsed lease frees the runs all the same
            store.release(owner, list(run_dirs))
    if settings.executor == "simulate":  # one sync lands every simulated journal, as `study sync` would
        landed = sum(store.sync(folder).inserted for folder in sorted({Path(d).parent for d in run_dirs.values()}))
        say(console, f"simulated {sum(o.state == 'done' for o in outcomes)} runs; landed {landed} records")
    return outcomes


def _launch_lines(console: Console, settings: LauncherSettings, progress: bool, title: str, total: int,
                  done: int, store: Store, queued: int):
    """Off a terminal (a log file, a pipe: rich's bar is silent there), the stamped line per run of
    :mod:`study.launch_lines`; None on a terminal, without progress, or for Slurm (which returns at once)."""
    if not progress or console.is_terminal or settings.executor == "slurm":
        return None
    from study.launch_lines import LaunchLines

    return LaunchLines(console, title or "runs", total, done, store, queued=queued)


def _refuse_linked_folders(run_dirs: Mapping[str, str]) -> None:
    """Paths are resolved before anything is written: a run's folder (named inside the resolved run root) that
    resolves elsewhere, a link, would take its journal, checkpoints and job files out of the run root, where
    sync never looks. Refused in one line before any job starts or any file is made."""
    linked = {rid: Path(d).resolve() for rid, d in run_dirs.items() if Path(d).resolve() != Path(d)}
    if linked:
        rid, target = next(iter(linked.items()))
        raise LaunchError(f"run {rid}: its folder {run_dirs[rid]} is a link to {target} ({len(linked)} such runs); "
                          "a run folder is a real folder inside the run root: remove the link and launch again")


def run_jobs_for(store: Store, run_dirs: dict[str, str], settings: LauncherSettings, owner: str,
                 from_scratch: bool = False, plugins: Sequence[Plugin] = ()) -> list[RunJob]:
    """One job per run of ``run_dirs``, as ``settings`` say (a :class:`study.simulate.SimulatedRunJob` for the
    simulate executor). A pack of ``runs_per_job`` runs shares one GPU (``device_index``). ``plugins``: the
    grid's (the job imports those its run's config records; none when the runs are read from the database)."""
    job_class: type[RunJob] = RunJob
    if settings.executor == "simulate":
        from study.simulate import SimulatedRunJob as job_class
    simulated = settings.executor == "simulate"
    direct = placement.direct_writes(settings, store.url)
    per_job = settings.runs_per_job if settings.executor in ("local", "slurm") else 1
    # Journal-only runs cannot read their config from the database: it travels with the job.
    configs = {rid: store.run_config(rid) for rid in run_dirs} if not direct else {}
    threads, version = threads_per_job(settings), code_version()
    keep = retention.keeps(store, list(run_dirs))
    return [job_class(run_id=rid, db_url=store.url, run_dir=run_dir, device=settings.device, device_index=i // per_job,
                      threads=threads, code_version=version, checkpointing=settings.checkpoint and not simulated,
                      direct_db=direct, config=configs.get(rid), speed=dict(settings.speed),
                      lease=None if simulated else owner, database=store.database_id, from_scratch=from_scratch,
                      tensorboard=settings.tensorboard, keep=keep[rid], plugins=[p.to_dict() for p in plugins])
            for i, (rid, run_dir) in enumerate(run_dirs.items())]


def run_jobs(jobs: Sequence, settings: LauncherSettings, *, console: Console | None = None,
             store: Store | None = None, on_done: Callable[[], None] = lambda: None, lines=None) -> list[Outcome]:
    """The one way jobs run: each of ``jobs`` (a :class:`study.runner.RunJob`, a :class:`study.probe.ProbeJob`:
    any picklable callable with ``run_id``, ``run_dir`` and ``db_url``) on the executor of ``settings``, with
    its resources; returns one :class:`Outcome` per job's run, in order.

    debug: in this process, through submitit; local: child processes, ``max_parallel`` jobs at once (a pack of
    ``runs_per_job`` runs is one job); slurm: job arrays with the settings' resources, returned once submitted;
    simulate: in this process, one after the other. ``store`` (default: opened from the jobs' ``db_url``) is
    asked why a job failed; ``on_done`` is called once per run that ends here; ``lines``
    (:class:`study.launch_lines.LaunchLines`, None: none) hears of each run started and ended.
    """
    if not jobs:
        return []
    console = console or launcher_console()
    settings = resources.for_jobs(jobs, settings, store)  # packs that fit a node; Slurm's --mem from the plan
    if settings.executor == "slurm":
        return _submit(jobs, settings, console)
    own = store is None
    store = store or Store(jobs[0].db_url)
    try:
        if settings.executor == "simulate":
            return _in_this_process(jobs, console, on_done, lines)
        return _execute(jobs, settings, store, console, on_done, lines)
    finally:
        if own:
            store.close()


def _submit(jobs: Sequence, settings: LauncherSettings, console: Console) -> list[Outcome]:
    from study import slurm

    folder = Path(jobs[0].run_dir).parent / "submitit" / time.strftime("%Y%m%d-%H%M%S")
    ids = slurm.submit(jobs, settings, folder)
    arrays = sorted({j.split("_")[0] for j, _ in ids.values()})
    say(console, f"submitted {len(ids)} runs as Slurm job array(s) {', '.join(arrays)} ",
        (f"(submitit logs: {folder}); follow with: study status --watch", "dim"))
    return [Outcome(job.run_id, "submitted", job_id=ids[job.run_id][0], log_path=ids[job.run_id][1])
            for job in jobs]


def _in_this_process(jobs: Sequence, console: Console, on_done: Callable[[], None], lines=None) -> list[Outcome]:
    """The simulate executor: each job called here, one after the other (no environment, network or GPU)."""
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


def retry(db_url: str, *, statuses: tuple[str, ...] = ("failed",), study: str | None = None,
          overrides: Mapping[str, Any] | None = None, console: Console | None = None, progress: bool = True,
          run_root: str | Path = "runs", from_scratch: bool = False) -> LaunchReport:
    """Launch again the runs in ``statuses`` (of one study or all), each with the launcher settings of its
    study's grid as registered (Slurm resources included) under ``overrides`` (``{setting: value}``, None:
    the grid's): each resumes from its checkpoint, or with ``from_scratch`` starts a new attempt without it."""
    console = console or launcher_console()
    store = Store(db_url, migrate=True)
    try:
        store.sync(run_root)  # land journal-only results first, so finished runs are not run again
        recover(store, study)  # runs whose process or Slurm job is gone, failed or preempted as they are
        runs = reading.runs(store, study)
        chosen = runs[runs["status"].isin(statuses)].drop_duplicates("run_id").set_index("run_id")  # shared: once
        groups = _settings_groups(store, chosen["study"], overrides or {})
        for settings, _members in groups:
            refuse_unready(settings)
        todo, running, _ = plan(store, list(chosen.index))
        todo, lost, owner = claim(store, todo, console)
        held = len(running) + len(lost)
        say(console, f"retrying {len(todo)} {'/'.join(statuses)} runs" + (f" of {study}" if study else "")
                      + (f" ({held} still held by the scheduler or another launcher)" if held else ""))
        run_dirs = _retry_dirs(store, chosen, todo, run_root, console)
        outcomes: list[Outcome] = []
        for settings, members in groups:
            group = {rid: run_dirs[rid] for rid in todo if rid in members}
            outcomes += start_runs(store, group, settings, owner, console, progress=progress,
                                   title=study or "retry", total=len(group), from_scratch=from_scratch)
    finally:
        store.close()
    return LaunchReport(total=len(chosen), already_done=0, held=held, outcomes=tuple(outcomes))


def registered_settings(store: Store, study: str) -> LauncherSettings:
    """The launcher settings of ``study``'s grid as it was registered (the defaults for a study registered
    without one, e.g. imported curves)."""
    from study.grid import parse_grid
    from study.importers import IMPORTED

    path, text = store.study_grid(study)
    if not text.strip() or path == IMPORTED:
        return LauncherSettings()
    try:
        return parse_grid(text, path or study, import_plugins=False).launcher
    except ConfigError as e:
        raise LaunchError(f"study {study}: its grid as registered no longer reads ({e}); launch it again with "
                          "`study launch GRID`") from None


def _settings_groups(store: Store, study_of, overrides: Mapping[str, Any]) -> list[tuple[LauncherSettings, set]]:
    """The runs of ``study_of`` (``run_id -> study``) grouped by the settings they run with: their study's,
    under ``overrides``. Studies with the same settings share one group (one pool of parallel jobs)."""
    groups: dict[str, tuple[LauncherSettings, set]] = {}
    for name in sorted(set(study_of)):
        settings = registered_settings(store, name).with_overrides(**overrides)
        members = set(study_of.index[study_of == name])
        groups.setdefault(repr(settings), (settings, set()))[1].update(members)
    return list(groups.values())


def recorded_dirs(store: Store, run_ids: Sequence[str], run_root: str | Path,
                  console: Console) -> dict[str, Path | None]:
    """Each run's recorded directory if it lies inside ``run_root``, else None: a path from the database (or
    an export) is never followed outside the run root, and one that would be is said on ``console``."""
    root, states, out = Path(run_root).resolve(), store.run_states(list(run_ids)), {}
    for rid in run_ids:
        recorded = states[rid]["run_dir"]
        out[rid] = names.inside(root, recorded)
        if recorded and out[rid] is None:
            say(console, (f"run {rid}: its recorded directory {recorded} is outside the run root {root}; "
                          "not followed", "yellow"))
    return out


def _retry_dirs(store: Store, runs, todo: list[str], run_root: str | Path, console: Console) -> dict[str, str]:
    """Where each retried run resumes: its recorded directory inside ``run_root`` (:func:`recorded_dirs`), else
    a directory of its own there, as its launch would have made."""
    root = Path(run_root).resolve()
    return {rid: str(here or root / names.check_study_name(runs.loc[rid, "study"], f"run {rid}") / rid)
            for rid, here in recorded_dirs(store, todo, run_root, console).items()}


def cancel(db_url: str, study: str) -> list[str]:
    """Cancel the Slurm jobs of a study's unfinished runs and mark those runs failed ('cancelled')."""
    from study import slurm

    store = Store(db_url)
    runs = reading.runs(store, study)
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


def _execute(jobs: Sequence, settings: LauncherSettings, store: Store, console: Console,
             on_done: Callable[[], None], lines=None) -> list[Outcome]:
    """The debug and local executors: each unit (one job, or several packed into one: study.packing) as one
    submitit job, ``max_parallel`` at a time (debug: one, in this process). Returns outcomes in job order."""
    kind = settings.executor
    parallel = 1 if kind == "debug" else settings.max_parallel
    queue = packing.units(jobs, 1 if kind == "debug" else settings.runs_per_job)
    in_flight: list[tuple[list, submitit.Job]] = []
    outcomes: dict[str, Outcome] = {}

    def collect(unit: list, handle: submitit.Job) -> None:
        for outcome in _collect(unit, handle, store, console):
            outcomes[outcome.run_id] = outcome
            if outcome.state != "claimed":
                on_done()
            if lines is not None:
                lines.ended(outcome.run_id, outcome.state)

    def stop(signum, _frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop) if kind != "debug" else None
    try:
        while queue or in_flight:
            while queue and len(in_flight) < parallel:
                unit = queue.pop(0)
                folder = Path(unit[0].run_dir) / "submitit"
                ex = _executor(kind, folder, settings.timeout_min, unit[0].threads)
                with _controller_stderr(folder if kind == "local" else None):
                    in_flight.append((unit, ex.submit(packing.submission(unit, threads=unit[0].threads))))
                if lines is not None:
                    lines.started([j.run_id for j in unit])
                if kind == "debug":
                    collect(*in_flight.pop())
            for pair in [p for p in in_flight if p[1].done()]:
                in_flight.remove(pair)
                collect(*pair)
            if in_flight:
                time.sleep(0.5)
                if lines is not None:
                    lines.poll()
    except KeyboardInterrupt:
        for _unit, handle in in_flight:
            handle.cancel(check=False)
        if in_flight:
            store.mark([j.run_id for unit, _ in in_flight for j in unit], "preempted", error="launch interrupted")
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return [outcomes[job.run_id] for job in jobs]


def _collect(unit: list, handle: submitit.Job, store: Store, console: Console) -> list[Outcome]:
    """The outcome of each run of a finished submitit job (one run, or a pack), said on ``console``."""
    try:
        handle.result()
        return [Outcome(job.run_id, "done") for job in unit]
    except Exception as e:  # the runs marked themselves failed in the database; say why and go on
        job_error = _job_error(e)
    failed, claimed = _failed_runs(unit, store), set()
    if "is claimed by another launcher" in job_error:  # RunClaimedError: the job did not run it
        claimed, failed = failed, set()
        say(console, (f"{', '.join(sorted(claimed))}: claimed by another launcher before the job started; not run "
                      "twice", "yellow"))
    if not failed and len(claimed) < len(unit):  # e.g. a crash while the process tore down, after every result
        say(console, (f"job of {', '.join(j.run_id for j in unit if j.run_id not in claimed)} ended badly after its "
                      "runs finished", "yellow"), f": {job_error.splitlines()[0]}  ", (f"(log: {_log_of(handle)})", "dim"))
    outcomes = []
    for job in unit:
        if job.run_id in claimed:
            outcomes.append(Outcome(job.run_id, "claimed"))
        elif job.run_id not in failed:
            outcomes.append(Outcome(job.run_id, "done"))
        else:
            own, error = _run_error(job, store, job_error)
            # A run's own error keeps its traceback in the database; a job that died without a
            # result left only the end of its log, which is worth seeing here.
            shown = error.strip().splitlines()[0] if own else error.replace("\n", "\n  ")
            say(console, (f"run {job.run_id} failed", "red"), f": {shown}  ", (f"(log: {_log_of(handle)})", "dim"))
            outcomes.append(Outcome(job.run_id, "failed", error=error))
    return outcomes


def _failed_runs(unit: list, store: Store) -> set[str]:
    """Which runs of a job that raised did not finish: those the database does not call done (all, if
    it cannot say). A job can fail after its runs finished, e.g. a crash while its process exits."""
    ids = [j.run_id for j in unit]
    try:
        states = store.run_states(ids)
    except Exception:  # noqa: BLE001 - unknown: every run of the job counts failed
        return set(ids)
    return {rid for rid in ids if (states.get(rid) or {}).get("status") != "done"}


def _job_error(e: Exception) -> str:
    """What a job's failure says: the run's exception, or for a process that died without a result
    (killed, or a crash in native code) submitit's account with the end of the job's error log."""
    lines = f"{type(e).__name__}: {e}".strip().splitlines()
    kept = lines[:2] + lines[2:][-JOB_LOG_LINES:]
    return "\n".join(line if len(line) <= JOB_LOG_WIDTH else line[:JOB_LOG_WIDTH] + " ..." for line in kept)


def _run_error(job, store: Store, job_error: str) -> tuple[bool, str]:
    """``(True, the error the run recorded)`` (its journal landed first: a journal-only run's), or when its
    process died before it could record one, ``(False, job_error)``, which becomes the run's error so that
    ``study status`` says why, not 'running' or 'pending'."""
    run_id = job.run_id
    with contextlib.suppress(DatabaseError, OSError):  # unreadable: the journal stays for `study sync`
        store.sync_journal(journal.journal_path(job.run_dir))
    error = store.run_error(run_id)
    if error:
        return True, error
    if store.run_states([run_id])[run_id]["status"] in ("running", "pending"):
        store.mark([run_id], "failed", error=job_error)
    return False, job_error


def _log_of(handle: submitit.Job) -> str:
    try:
        return str(handle.paths.stdout)
    except Exception:
        return "?"
