"""``study status`` (runs by state, how far each cell has got, the unfinished runs) and ``study bench launch``."""

from __future__ import annotations

import sys

import click
import pandas as pd
from rich.table import Table

from study.clock import utcnow
from study.commands.journals import sync_first
from study.commands.options import db_option, resolve_db, run_root_option
from study.commands.plan import DEFAULT_FPS
from study.console import data_console
from study.store import RUN_STATUSES, Store, reading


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
    unfinished = int(counts.loc[~counts.status.isin(("done", "skipped")), "runs"].sum())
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
            result = CliRunner().invoke(status, ["--db", url])  # the command itself, as `study status` runs it
            times.append(time.perf_counter() - start)
            if result.exit_code != 0:
                raise click.ClickException(f"study status failed: {result.output}")
    click.echo(f"grids: {len(grids)} ({runs:,} runs, {sum(len(g.cells) for g in grids)} cells)"
               + (f"; skipped {len(skipped)}: {'; '.join(skipped)}" if skipped else ""))
    click.echo(f"parse + validate: {t1 - t0:.2f} s; register in a fresh DB: {t2 - t1:.2f} s "
               f"({runs / max(t2 - t1, 1e-9):,.0f} runs/s)")
    click.echo(f"study status on {runs:,} runs: median {statistics.median(times):.2f} s over {repeat}")


COMMANDS = [status]
BENCH_COMMANDS = [bench_launch]
