"""Launch a grid: register its runs, then execute those not done on the executor its settings name.

The executors (debug in this process, local in child processes, slurm as job arrays, simulate) are classes
behind one interface: :mod:`study.launch.executors`. A run whose process
died (launcher killed, machine rebooted) is found by its host and pid and launched again: it resumes
its attempt from its latest checkpoint (see :mod:`agent.checkpoint`); one still alive is left alone,
so relaunching never runs anything twice at once.
"""

from __future__ import annotations

import contextlib
import os
import socket
import uuid
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from agent.plugins import Plugin
from study import names
from study.console import data_console, say
from study.errors import ConfigError, LaunchError
from study.grid import Grid
from study.grid.launcher_settings import LauncherSettings
from study.job import retention
from study.job.runner import RunJob, code_version
from study.launch import placement, resources
from study.launch.executors import Executor, executor_for
from study.launch.liveness import claim_token, plan, recover
from study.launch.outcomes import LaunchReport, Outcome
from study.launch.preflight import refuse_unready
from study.store import Store, reading


def launcher_console() -> Console:
    """Where the launcher speaks: stderr, each message on one line however wide the terminal (a run id, a
    path or an error stays whole for grep and for a log file; a terminal wraps it for the eye)."""
    return data_console(stderr=True, soft_wrap=True)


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
    ``only``, of those runs only these (an adaptive study's wave: study.launch.adaptive)."""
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
        taken_back = store.unskip(todo, f"study {grid.name}")
        if taken_back:
            say(console, f"{len(taken_back)} runs an adaptive study skipped are wanted here: pending again, run now")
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
    its finish record and its release: study.job.retention), in one line when there was any."""
    found, _held = retention.leftovers(store, run_root, run_ids)
    if found:
        freed = sum(retention.collect(store, leftover) for leftover in found)
        console.print(f"released {freed / 1e6:,.1f} MB that {len(found)} done runs no longer need")


def start_runs(store: Store, run_dirs: dict[str, str], settings: LauncherSettings, owner: str, console: Console,
               *, progress: bool = True, title: str = "", total: int = 0, already_done: int = 0,
               from_scratch: bool = False, plugins: Sequence[Plugin] = ()) -> list[Outcome]:
    """Run (debug, local, simulate) or submit (slurm) the runs of ``run_dirs`` (``{run_id: its directory}``),
    claimed by ``owner`` (:func:`claim`). Local executions drop their claims when they end; Slurm jobs hold
    theirs (each job renews its run's lease while it trains, and Slurm's queue holds the rest):
    :meth:`study.launch.executors.Executor.settle`."""
    if not run_dirs:
        return []
    try:
        _refuse_linked_folders(run_dirs)
        if settings.tensorboard:  # missing tensorboard: one line now, not a failure in every run
            from study.job import tensorboard_events

            tensorboard_events.require()
        jobs = run_jobs_for(store, run_dirs, settings, owner, from_scratch, plugins)
        columns = (TextColumn("{task.description}", style="bold", markup=False), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn())
        executor = executor_for(settings)
        lines = _launch_lines(console, executor, progress, title, total or len(jobs), already_done, store, len(jobs))
        with Progress(*columns, console=console, disable=not progress or executor.submits) as bar:
            task = bar.add_task(f"{title} runs done", total=total or len(jobs), completed=already_done)
            outcomes = run_jobs(jobs, settings, console=console, store=store, on_done=lambda: bar.advance(task),
                                lines=lines)
        if lines is not None:
            lines.close()
    except BaseException:
        with contextlib.suppress(Exception):  # nothing more starts: the runs are free for the next launch
            store.release(owner, list(run_dirs))
        raise
    executor.settle(store, outcomes, run_dirs, owner, console)
    return outcomes


def _launch_lines(console: Console, executor: Executor, progress: bool, title: str, total: int,
                  done: int, store: Store, queued: int):
    """Off a terminal (a log file, a pipe: rich's bar is silent there), the stamped line per run of
    :mod:`study.launch.launch_lines`; None on a terminal, without progress, or for an executor that submits
    (Slurm: it returns at once)."""
    if not progress or console.is_terminal or executor.submits:
        return None
    from study.launch.launch_lines import LaunchLines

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
    """One job per run of ``run_dirs``, as ``settings`` say (a :class:`study.job.simulate.SimulatedRunJob` for the
    simulate executor). A pack of ``runs_per_job`` runs shares one GPU (``device_index``). ``plugins``: the
    grid's (the job imports those its run's config records; none when the runs are read from the database)."""
    executor = executor_for(settings)
    simulated, per_job = executor.simulated, executor.runs_per_job()
    job_class: type[RunJob] = RunJob
    if simulated:
        from study.job.simulate import SimulatedRunJob as job_class
    direct, configs = placement.carried_configs(settings, store, list(run_dirs))
    threads, version = executor.threads_per_job(), code_version()
    keep = retention.keeps(store, list(run_dirs))
    return [job_class(run_id=rid, db_url=store.url, run_dir=run_dir, device=settings.device, device_index=i // per_job,
                      threads=threads, code_version=version, checkpointing=settings.checkpoint and not simulated,
                      direct_db=direct, config=configs.get(rid), speed=dict(settings.speed),
                      lease=None if simulated else owner, database=store.database_id, from_scratch=from_scratch,
                      tensorboard=settings.tensorboard, keep=keep[rid], plugins=[p.to_dict() for p in plugins])
            for i, (rid, run_dir) in enumerate(run_dirs.items())]


def run_jobs(jobs: Sequence, settings: LauncherSettings, *, console: Console | None = None,
             store: Store | None = None, on_done: Callable[[], None] = lambda: None, lines=None) -> list[Outcome]:
    """The one way jobs run: each of ``jobs`` (a :class:`study.job.runner.RunJob`, a :class:`study.job.probe.ProbeJob`:
    any picklable callable with ``run_id``, ``run_dir`` and ``db_url``) on the executor of ``settings``, with
    its resources; returns one :class:`Outcome` per job's run, in order.

    debug: in this process, through submitit; local: child processes, ``max_parallel`` jobs at once (a pack of
    ``runs_per_job`` runs is one job); slurm: job arrays with the settings' resources, returned once submitted;
    simulate: in this process, one after the other. ``store`` (default: opened from the jobs' ``db_url``) is
    asked why a job failed; ``on_done`` is called once per run that ends here; ``lines``
    (:class:`study.launch.launch_lines.LaunchLines`, None: none) hears of each run started and ended.
    """
    if not jobs:
        return []
    console = console or launcher_console()
    settings = resources.for_jobs(jobs, settings, store)  # packs that fit a node; Slurm's --mem from the plan
    executor = executor_for(settings)
    if executor.submits:  # the scheduler's jobs answer to the database themselves
        return executor.run(jobs, store, console, on_done, lines)
    own = store is None
    store = store or Store(jobs[0].db_url)
    try:
        return executor.run(jobs, store, console, on_done, lines)
    finally:
        if own:
            store.close()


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
    from study.store.importers import IMPORTED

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
    from study.launch import slurm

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
