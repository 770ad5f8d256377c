"""``study launch`` and ``study status``."""

from __future__ import annotations

import sys
from pathlib import Path

import click
import pandas as pd
from rich.console import Console
from rich.table import Table

from study.clock import utcnow
from study.commands.common import db_option, launcher_options, resolve_db, run_root_option, sync_first
from study.console import data_console
from study.store import RUN_STATUSES, Store, reading

# DrQ-v2 (Yarats et al., 2021): about 1M frames in 8 hours on one V100, i.e. ~35 frames/s; rounded up to
# 40 for a current GPU. An estimate only: measure yours and pass --fps.
DEFAULT_FPS = 40.0


def print_plan(grid, fps: float, console: Console, db_url: str | None = None) -> None:
    """The dry run: what launching ``grid`` would register and cost, and which of its runs other studies
    already registered in ``db_url`` (those are trained once, not again)."""
    from study.job import retention
    from study.launch import resources

    runs_per_cell: dict[str, int] = {}
    frames_per_cell: dict[str, int] = {}
    keep = retention.resolve(grid.launcher.keep, grid.probe is not None)
    needs = {run.run_id: resources.of_run(run.config, keep) for run in grid.runs}
    per_cell: dict[str, list] = {}
    for run in grid.runs:
        runs_per_cell[run.cell_key] = runs_per_cell.get(run.cell_key, 0) + 1
        frames_per_cell[run.cell_key] = frames_per_cell.get(run.cell_key, 0) + run.config.train_frames
        per_cell.setdefault(run.cell_key, []).append(needs[run.run_id])
    from study.grid.overrides import recorded

    assignments = recorded(grid.text, grid.path)[0]
    table = Table(title=f"study {grid.name}: {grid.path}" + (f" with {' '.join(assignments)}" if assignments else ""))
    for col in ("#", "cell", "runs", "frames", "updates/run", "peak RAM/run", "disk/run running", "disk/run done"):
        table.add_column(col, justify="left" if col == "cell" else "right")
    for i, cell in enumerate(grid.cells):
        cell_needs = per_cell[cell.key]
        low, high = min(n.updates for n in cell_needs), max(n.updates for n in cell_needs)
        table.add_row(str(i + 1), cell.label, str(runs_per_cell[cell.key]), f"{frames_per_cell[cell.key]:,}",
                      f"{low:,}" if low == high else f"{low:,}-{high:,}",
                      *(resources.fmt(max(getattr(n, field) for n in cell_needs))
                        for field in ("ram", "disk_running", "disk_done")))
    console.print(table)
    console.print(_task_settings(grid), soft_wrap=True)
    console.print(_resources(grid, list(needs.values()), keep, fps), soft_wrap=True)
    frames = sum(frames_per_cell.values())
    hours = frames / fps / 3600
    console.print(f"{grid.name}: {len(grid.cells)} cells x {len(grid.tasks)} tasks x {len(grid.seeds)} seeds = "
                  f"{len(grid.runs)} runs, {frames:,} frames, ~{hours:,.1f} GPU-hours at {fps:g} frames/s"
                  + (f"; probe: {len(grid.probe.augmentations)} augmentations x {grid.probe.episodes} episodes "
                     f"per run" if grid.probe else "") + " (dry run: nothing written)", soft_wrap=True)
    console.print(_shared(grid, fps, resolve_db(db_url)), soft_wrap=True)


def _resources(grid, needs: list, keep: str, fps: float) -> str:
    """The grid's needs of a machine (study.launch.resources): per run at its peak, per packed job, and in all."""
    from study.errors import LaunchError
    from study.launch import resources
    from study.launch.executors import executor_for

    fmt, settings = resources.fmt, grid.launcher
    big = max(needs, key=lambda n: n.ram)
    per_job = resources.job_memory([n.ram for n in needs], settings.runs_per_job)
    hours = [run.config.train_frames / fps / 3600 for run in grid.runs]
    ram_hours = sum(n.ram / resources.GB * h for n, h in zip(needs, hours, strict=True))
    try:
        resources.check_fits([("a run", n.ram) for n in needs], settings.runs_per_job, settings)
        node, where = resources.node_memory(settings) if settings.runs_per_job > 1 else (None, "")
        fits = f"fits a node's {fmt(node)} ({where})" if node else "node memory not known"
    except LaunchError as e:
        fits = f"REFUSED: {e}"
    mem = f"{settings.mem_gb} GB (launcher.mem_gb)" if settings.mem_gb else \
        f"{max(1, -(-per_job * 1.1 // resources.GB)):,.0f} GB (the plan, 10% over)"
    return (f"resources per run (keep {keep} once done): peak RAM up to {fmt(big.ram)} (replay {fmt(big.replay)}: "
            f"{big.transitions:,} transitions x {big.bytes_per_transition:,} B; networks, Adam and gradients "
            f"{fmt(big.models)}); disk up to {fmt(max(n.disk_running for n in needs))} while it runs, "
            f"{fmt(max(n.disk_done for n in needs))} once done\n"
            f"RAM per job of {settings.runs_per_job} run(s): {fmt(per_job)}, {fits}"
            + (f"; Slurm --mem {mem}" if executor_for(settings).requests_memory else "") + "\n"
            f"{grid.name} in all: {ram_hours:,.0f} RAM-GB-hours at {fps:g} frames/s; disk "
            f"{fmt(sum(n.disk_running for n in needs))} if every run's state stayed, "
            f"{fmt(sum(n.disk_done for n in needs))} left once all are done")


def _shared(grid, fps: float, db_url: str) -> str:
    """One line: how many of ``grid``'s runs other studies in the database hold, and the GPU-hours that
    saves (a run's identity is its resolved configuration: it is trained once, for every study)."""
    from study.errors import DatabaseError

    try:
        store = Store(db_url)
    except DatabaseError as e:
        return f"shared runs: none counted ({e})"
    try:
        held = reading.run_studies(store, [r.run_id for r in grid.runs])
    finally:
        store.close()
    held = held[held.study != grid.name]
    if held.empty:
        return f"shared runs: none of these runs is registered by another study in {store.url}"
    frames = {r.run_id: r.config.train_frames for r in grid.runs}
    per_study = ", ".join(f"{name} {len(group)}" for name, group in held.groupby("study"))
    shared = held.run_id.unique()
    hours = sum(frames[rid] for rid in shared) / fps / 3600
    return (f"shared runs: {len(shared)} of {len(grid.runs)} are already registered by other studies in "
            f"{store.url} ({per_study}): trained once, saving ~{hours:,.1f} GPU-hours")


def _task_settings(grid) -> str:
    """Per task, the agent settings its runs use that differ from AgentConfig's (DrQ-v2's per-task settings,
    then the grid's): one line each, with DrQ-v2's difficulty of the task."""
    import dataclasses

    from agent.carla import WEATHERS
    from agent.config import AgentConfig, difficulty

    defaults = dataclasses.asdict(AgentConfig())
    lines = []
    for task in grid.tasks:
        agent = next(dataclasses.asdict(r.config.agent) for r in grid.runs if r.config.task == task)
        changed = ", ".join(f"{k} {v}" for k, v in agent.items() if v != defaults[k])
        origin = "CARLA: the grid's" if task in WEATHERS else f"DrQ-v2: {difficulty(task)}"
        lines.append(f"  {task} ({origin}): {changed or 'the defaults (table:DMC)'}")
    return "agent settings per task (DrQ-v2's per-task settings under the grid's own):\n" + "\n".join(lines)


@click.command()
@click.argument("grid_path", metavar="GRID", type=click.Path(dir_okay=False))
@click.argument("assignments", metavar="[KEY=VALUE]...", nargs=-1)
@db_option
@launcher_options
@click.option("--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Folder holding one directory per run (named by run id), with its logs.")
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
@click.option("--dry-run", is_flag=True,
              help="Validate GRID and print its cells, runs, total frames, estimated GPU-hours and the runs other "
                   "studies in the database already hold (trained once for all); write nothing.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=DEFAULT_FPS, show_default=True,
              help="Training speed in environment frames per second per run, for the --dry-run GPU-hour "
                   "estimate (default: DrQ-v2's reported speed on one GPU).")
@click.option("--adaptive", "waves", default=None, metavar="N,N,...|off",
              help="Run seeds in waves of these seed counts (the last: the grid's seeds); a cell gets the next wave "
                   "only while a claim on it is undecided (docs/reports.md, Adaptive studies). Overrides the grid's "
                   "adaptive: key; off: every seed, the skipped ones included.")
def launch(grid_path, assignments, db_url, overrides, run_root, no_progress, dry_run, fps, waves):
    """Run every run of GRID that is not finished yet, recording results in the database.

    KEY=VALUE overrides set keys of GRID as Hydra's do (seeds=1 train_frames=400 agent.batch_size=64), checked
    by the grid's own rules and recorded with the study (study retry uses them). Runs already done are
    skipped and none is registered twice; an interrupted run resumes from its latest checkpoint. Local
    executors wait for the runs; slurm returns once the jobs are submitted. Exits 1 if any run failed.
    """
    from study.grid import load_grid

    grid = load_grid(grid_path, assignments=assignments)  # validated before anything is written
    if dry_run:
        console = data_console(width=None if sys.stdout.isatty() else 160)
        print_plan(grid, fps, console, db_url)
        planned = grid.waves if waves is None else None if waves.strip() == "off" else _waves(waves, grid, "")
        if planned:  # the grid's or the option's waves (the database is not opened: a dry run writes nothing)
            from study.launch.adaptive import dry_run_line

            console.print(dry_run_line(grid, planned, fps), soft_wrap=True)
        return
    from study.launch.executors import executor_for
    from study.launch.launcher import launch as run_launch

    settings = grid.launcher.with_overrides(**overrides)
    waves = _waves(waves, grid, resolve_db(db_url))
    if waves:
        import dataclasses

        from study.launch import adaptive

        if grid.waves is None:  # the grid as registered says it was adaptive (its report states the rule)
            grid = dataclasses.replace(grid, waves=waves, text=grid.text.rstrip("\n") + "\nadaptive: {waves: "
                                       f"[{', '.join(map(str, waves))}]}}  # study launch --adaptive\n")

        report, now = adaptive.launch(grid, resolve_db(db_url), settings, waves, run_root=run_root,
                                      progress=not no_progress)
        click.echo(f"{grid.name}: adaptive, {now.done}/{len(grid.runs)} runs done, {len(now.skipped)} skipped"
                   + (", every wave done" if now.complete else f", in wave {now.wave + 1} of {len(waves)}")
                   + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report and report.failed else ""))
        if report is None or report.ok:
            return
        sys.exit(1)
    else:
        report = run_launch(grid, resolve_db(db_url), settings, run_root=run_root, progress=not no_progress)
    if executor_for(settings).submits:
        click.echo(f"{grid.name}: {report.already_done}/{report.total} runs done, {report.submitted} submitted"
                   + (f", {report.still_running} already queued or running" if report.still_running else ""))
        return
    click.echo(f"{grid.name}: {report.already_done + report.done}/{report.total} runs done"
               + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report.failed else "")
               + (f", {report.still_running} still running elsewhere" if report.still_running else ""))
    if not report.ok:
        sys.exit(1)


def _waves(text: str | None, grid, db_url: str) -> tuple[int, ...] | None:
    """The waves of ``--adaptive`` (``off``: none), else the grid's own, else those the study was registered
    with (a relaunch without the option continues as it began); a bad list is one line."""
    if text is None:
        return grid.waves or _registered_waves(db_url, grid)
    if text.strip() == "off":
        return None
    from study.grid.settings import check_waves

    try:
        waves = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"a comma-separated list of seed counts or off; got {text!r}",
                                 param_hint="--adaptive") from None
    problem = check_waves(waves, len(grid.seeds))
    if problem:
        raise click.BadParameter(problem, param_hint="--adaptive")
    if grid.waves and grid.waves != waves:
        raise click.BadParameter(f"{grid.path} says adaptive waves {list(grid.waves)}: change them there (the "
                                 "database keeps the grid as registered), or give --adaptive off", param_hint="--adaptive")
    return waves


def _registered_waves(db_url: str, grid) -> tuple[int, ...] | None:
    from sqlalchemy.engine import make_url

    from study.read.waves import registered_waves

    url = make_url(db_url)
    if url.get_backend_name() == "sqlite" and not (url.database and Path(url.database).is_file()):
        return None  # no database yet, so no study registered in it: never create one before the launch's checks
    store = Store(db_url, migrate=True)  # the launch writes it next in any case
    try:
        waves = registered_waves(store, grid.name)
    finally:
        store.close()
    return waves if waves and waves[-1] == len(grid.seeds) else None


@click.command()
@db_option
@click.option("--study", "study_name", default=None, metavar="NAME", help="Only this study. Default: every study.")
@click.option("--runs", "show_runs", type=click.IntRange(min=0), default=20, show_default=True,
              help="List up to this many unfinished runs with their scheduler job ids (0: none).")
@click.option("--watch", is_flag=True, help="Redraw every --interval seconds until interrupted (Ctrl-C).")
@click.option("--interval", type=click.FloatRange(min=0.5), default=5.0, show_default=True,
              help="Seconds between redraws with --watch.")
@run_root_option
def status(db_url, study_name, show_runs, watch, interval, run_root):
    """Print runs by state (pending, running, done, failed, preempted) and frames done per study and cell,
    and the unfinished runs: frames done, latest evaluation, frames/s, ETA, last heartbeat, scheduler job
    id and error. A run whose heartbeat stopped is shown stalled; one whose process is gone is recovered
    as preempted (study retry --preempted resumes it), one whose Slurm job ended before the run's first
    record as failed, with how the job ended and its log (study retry --failed)."""
    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
    _known_study(store, study_name)
    # Off a terminal (a pipe, a file) nothing is cut or wrapped to a width: every cell label stays whole.
    console = data_console(width=None if sys.stdout.isatty() else UNBOUNDED_WIDTH)
    if not watch:
        console.print(_status_view(store, study_name, show_runs))
        return
    import time

    if not console.is_terminal:  # a log file or a pipe: append one view per interval
        try:
            while True:
                console.print(_status_view(store, study_name, show_runs))
                sys.stdout.flush()
                time.sleep(interval)
        except KeyboardInterrupt:
            return

    from rich.live import Live

    with Live(_status_view(store, study_name, show_runs), console=console, refresh_per_second=1) as live:
        try:
            while True:
                time.sleep(interval)
                live.update(_status_view(store, study_name, show_runs))
        except KeyboardInterrupt:
            pass


UNBOUNDED_WIDTH = 100_000
"""The width `study status` draws at off a terminal: wider than any table, so none is cut."""


def _known_study(store: Store, study_name: str | None) -> None:
    """A one-line error naming the database's studies when ``study_name`` is not one of them."""
    from study.errors import ConfigError

    if study_name is not None:
        known = store.studies()
        if study_name not in known:
            raise ConfigError(f"--study: no study {study_name!r} in {store.url}; studies: {', '.join(known) or '(none)'}")


def _status_view(store: Store, study_name: str | None, show_runs: int):
    """Runs by state per study and cell with how far each cell has got, then the unfinished runs: frames done
    (the journal's latest record), latest evaluation, speed, ETA and last heartbeat. Runs whose process is
    gone are recovered as preempted first (:func:`study.launch.launcher.recover`)."""
    import datetime as dt

    from rich.console import Group

    from study.launch.liveness import recover
    from study.read.progress import progress

    recovered = recover(store, study_name)
    counts = reading.status_counts(store, study_name)
    now = dt.datetime.now()
    if counts.empty:
        return f"no runs in {store.url}" + (f" for study {study_name!r}" if study_name else "")
    table = Table(title=f"runs in {store.url} · {now:%Y-%m-%d %H:%M:%S}")
    for col in ("study", "cell", *RUN_STATUSES, "total", "frames done"):
        table.add_column(col, justify="left" if col in ("study", "cell") else "right")
    wide = counts.pivot_table(index=["study", "cell"], columns="status", values="runs", fill_value=0)
    percent = progress(reading.run_frames(store, study_name), by=["study", "cell"]).set_index(["study", "cell"]).percent
    for (study, cell), row in wide.iterrows():
        values = [int(row.get(s, 0)) for s in RUN_STATUSES]
        table.add_row(study, cell, *(str(v) for v in values), str(sum(values)), f"{percent.loc[(study, cell)]:.1f}%")
    parts = [table]
    from study.launch.adaptive import status_lines

    parts += status_lines(store, sorted(set(counts.study)), DEFAULT_FPS)
    states = store.run_states(recovered)
    unstarted = sum(states[rid]["status"] == "failed" for rid in recovered)
    if len(recovered) > unstarted:
        parts.append(f"recovered {len(recovered) - unstarted} run(s) whose process is gone (no heartbeat for a "
                     "lease's length, a dead process, or a job the scheduler no longer holds): now preempted; "
                     "`study retry --preempted` resumes them")
    if unstarted:
        parts.append(f"{unstarted} run(s) whose Slurm job ended before the run's first record: now failed, with how "
                     "the job ended and its log; `study retry --failed` runs them again")
    if show_runs:
        parts += _open_runs_table(store, study_name, show_runs, counts)
    return Group(*parts) if len(parts) > 1 else table


def _open_runs_table(store: Store, study_name: str | None, show_runs: int, counts) -> list:
    import datetime as dt
    import time

    import numpy as np

    from study.read.progress import eta, remaining_seconds
    from study.store.leases import LEASE_SECONDS, STALLED_SECONDS

    runs = reading.open_runs(store, study_name, limit=show_runs)
    short = reading.short_ids(store)
    if runs.empty:
        return _done_runs_table(store, study_name, show_runs, counts, short)
    unfinished = int(counts.loc[counts.status != "done", "runs"].sum())
    detail = Table(title=f"unfinished runs ({unfinished:,}" + (f", first {show_runs}" if unfinished > show_runs
                                                               else "") + f"; run ids by their first {short} "
                                                                          "characters, as `study logs` takes them)")
    for col in ("run", "study", "cell", "task", "seed", "status", "job id", "frames", "last eval", "frames/s", "ETA",
                "heartbeat", "attempt", "error"):
        detail.add_column(col, no_wrap=col in ("run", "status", "frames"))  # whole, for grep and for the eye
    utc_now = utcnow()  # the database's clock
    for r in runs.itertuples():
        beat = None if pd.isna(r.lease_until) else (
            utc_now - (r.lease_until - dt.timedelta(seconds=LEASE_SECONDS))).total_seconds()
        status = "stalled" if r.status == "running" and beat is not None and beat > STALLED_SECONDS else r.status
        error = (r.error or "").strip().splitlines()
        fps = r.fps if r.status == "running" and np.isfinite(r.fps) else float("nan")
        left = remaining_seconds(r.train_frames, r.pace_frame, fps, r.recorded_at, time.time())
        detail.add_row(r.run_id[:short], r.study, r.cell, r.task, str(r.seed), status, r.job_id or "-",
                       f"{r.frames_done:,}/{r.train_frames:,}",
                       "-" if not np.isfinite(r.eval_return) else f"{r.eval_return:.1f} @ {int(r.eval_frame):,}",
                       "-" if not np.isfinite(fps) else f"{fps:,.0f}",
                       "-" if not np.isfinite(left) else eta(left),
                       "-" if beat is None or r.status != "running" else f"{max(beat, 0):.0f} s ago",
                       str(r.attempt), error[0][:80] if error else "")
    return [detail]


def _done_runs_table(store: Store, study_name: str | None, show_runs: int, counts, short: int) -> list:
    """When every run is done: the done runs (their ids for `study logs`), frames and final evaluation."""
    import numpy as np

    runs = reading.open_runs(store, study_name, limit=show_runs, done=True)
    if runs.empty:
        return []
    total = int(counts.runs.sum())
    table = Table(title=f"runs, all done ({total:,}" + (f", first {show_runs}" if total > show_runs else "")
                  + f"; run ids by their first {short} characters, as `study logs` takes them)")
    for col in ("run", "study", "cell", "task", "seed", "frames", "last eval"):
        table.add_column(col, no_wrap=col in ("run", "frames"))
    for r in runs.itertuples():
        table.add_row(r.run_id[:short], r.study, r.cell, r.task, str(r.seed), f"{r.frames_done:,}",
                      "-" if not np.isfinite(r.eval_return) else f"{r.eval_return:.1f} @ {int(r.eval_frame):,}")
    return [table]


@click.command()
@db_option
@click.option("--failed", "statuses", flag_value="failed", default=True,
              help="Retry the failed runs (the default).")
@click.option("--preempted", "statuses", flag_value="preempted",
              help="Retry the preempted runs (their process died and nothing requeued them).")
@click.option("--study", "study_name", default=None, metavar="NAME", help="Only this study. Default: every study.")
@launcher_options
@click.option("--from-scratch", is_flag=True,
              help="Start each run over as a new attempt without reading its checkpoint (one that cannot be read "
                   "fails every resume; the earlier attempts' results stay in the database).")
@run_root_option
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
def retry(db_url, statuses, study_name, overrides, from_scratch, run_root, no_progress):
    """Launch the failed (or preempted) runs again; each resumes from its latest checkpoint.

    Each run gets the launcher settings of its study's grid as registered (its Slurm resources too), under
    the options given here. Runs handed to Slurm are pending until their job starts them. Give the --run-root
    the runs were launched under: a recorded run directory outside it is not followed. Exits 1 if any run failed.
    """
    from study.launch.launcher import retry as run_retry

    report = run_retry(resolve_db(db_url), statuses=(statuses,), study=study_name, overrides=overrides,
                       progress=not no_progress, run_root=run_root, from_scratch=from_scratch)
    click.echo(f"retried {report.launched}: "
               + (f"{report.submitted} submitted to Slurm, " if report.submitted else "") + f"{report.done} done"
               + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report.failed else "")
               + (f", {report.still_running} still held elsewhere" if report.still_running else ""))
    if not report.ok:
        sys.exit(1)


@click.command()
@db_option
@click.option("--study", "study_name", required=True, metavar="NAME", help="The study whose Slurm jobs to cancel.")
def cancel(db_url, study_name):
    """Cancel the Slurm jobs of a study's unfinished runs (scancel) and mark those runs failed."""
    from study.launch.launcher import cancel as run_cancel

    job_ids = run_cancel(resolve_db(db_url), study_name)
    click.echo(f"{study_name}: cancelled {len(job_ids)} jobs" + (f": {' '.join(job_ids)}" if job_ids else ""))


@click.command()
@click.argument("grid_path", metavar="GRID", type=click.Path(dir_okay=False))
@db_option
@launcher_options
@run_root_option
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
def probe(grid_path, db_url, overrides, run_root, no_progress):
    """Evaluate the final policy of every finished run of GRID under each augmentation of its `probe:`
    section (hardness = clean return / augmented return); results go to the database (probe_results) and
    probe.json in each run's directory under --run-root. Slurm probes return once submitted."""
    from study.grid import load_grid
    from study.launch.launcher import launcher_console
    from study.launch.probe import probe_grid

    grid = load_grid(grid_path)
    if grid.probe is None:
        raise click.UsageError(f"{grid_path} has no probe: section")
    settings = grid.launcher.with_overrides(**overrides)
    report = probe_grid(grid, resolve_db(db_url), settings, launcher_console(), run_root=run_root)
    if report is None:
        click.echo(f"{grid.name}: no finished run to probe yet (launch the grid first)")
        return
    click.echo(f"{grid.name}: " + (f"submitted {report.submitted} probe jobs to Slurm for {report.total} runs"
                                   if report.submitted else f"probed {report.done}/{report.total} runs")
               + (f", {len(report.failed)} failed" if report.failed else ""))
    if not report.ok:
        sys.exit(1)


@click.command()
@db_option
@click.option("--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Folder holding the run directories (its journals are landed first).")
@click.option("--yes", is_flag=True, help="Delete what is listed. Default: list only.")
def gc(db_url, run_root, yes):
    """List (or with --yes delete) the files done runs under --run-root no longer need: the checkpoint and replay
    chunks of a done run, and its policy file unless a grid registering it probes it or its grid's launcher.keep
    says to keep it. A run that is not done in the database, or that a launcher holds, is never touched (its
    state may still be resumed). One line per run, then the total."""
    from study.job import retention

    store = Store(resolve_db(db_url))
    try:
        sync_first(store, run_root)
        found, held = retention.leftovers(store, run_root)
        for line in held:
            click.echo(line)
        total = 0
        for leftover in found:
            size = leftover.bytes
            if yes:
                size = retention.collect(store, leftover)
            kinds = ", ".join(f"{kind} ({len(paths)} files)" for kind, paths in leftover.files.items())
            if leftover.unmarked:
                kinds += (", " if kinds else "") + f"{'/'.join(leftover.unmarked)} rows marked deleted (files gone)"
            click.echo(f"{'deleted' if yes else 'would delete'} {size / 1e6:,.1f} MB of run {leftover.run_id} "
                       f"(keep {leftover.keep}): {kinds}  [{leftover.run_dir}]")
            total += size
    finally:
        store.close()
    click.echo(f"{'deleted' if yes else 'would delete'} {total / 1e6:,.1f} MB of {len(found)} done runs under "
               f"{run_root}" + ("" if yes or not found else "; run again with --yes to delete"))


@click.command("launch")
@click.option("--grids", "grid_dir", default="grids", show_default=True, type=click.Path(file_okay=False),
              help="Folder whose *.yaml grids are all registered.")
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True,
              help="Times `study status` is timed (the median is printed).")
def bench_launch(grid_dir, repeat):
    """Time registering every grid (the whole paper) in a fresh SQLite database, and `study status` on it."""
    import statistics
    import tempfile
    import time
    from pathlib import Path

    from click.testing import CliRunner

    from study import cli
    from study.errors import GridError
    from study.grid import load_grid

    paths = sorted(Path(grid_dir).glob("*.yaml"))
    if not paths:
        raise click.BadParameter(f"no *.yaml grid in {grid_dir}", param_hint="--grids")
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        t0 = time.perf_counter()
        grids, skipped = [], []
        for path in paths:
            try:
                grids.append(load_grid(path))
            except GridError as e:  # e.g. an operation of another branch not merged yet
                skipped.append(f"{path.name} ({e})")
        t1 = time.perf_counter()
        store = Store(url, migrate=True)
        runs = sum(store.register(g)["runs"] for g in grids)
        t2 = time.perf_counter()
        store.close()
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            result = CliRunner().invoke(cli.cli, ["status", "--db", url])
            times.append(time.perf_counter() - start)
            if result.exit_code != 0:
                raise click.ClickException(f"study status failed: {result.output}")
    click.echo(f"grids: {len(grids)} ({runs:,} runs, {sum(len(g.cells) for g in grids)} cells)"
               + (f"; skipped {len(skipped)}: {'; '.join(skipped)}" if skipped else ""))
    click.echo(f"parse + validate: {t1 - t0:.2f} s; register in a fresh DB: {t2 - t1:.2f} s "
               f"({runs / max(t2 - t1, 1e-9):,.0f} runs/s)")
    click.echo(f"study status on {runs:,} runs: median {statistics.median(times):.2f} s over {repeat}")


COMMANDS = [launch, status, retry, cancel, probe, gc]
BENCH_COMMANDS = [bench_launch]
