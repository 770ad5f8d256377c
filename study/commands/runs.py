"""``study launch`` and ``study status``."""

from __future__ import annotations

import sys

import click
from rich.console import Console
from rich.table import Table

from study.commands.common import db_option, resolve_db
from study.grid import EXECUTORS, load_grid
from study.store import RUN_STATUSES, Store

# DrQ-v2 (Yarats et al., 2021): about 1M frames in 8 hours on one V100, i.e. ~35 frames/s; rounded up to
# 40 for a current GPU. An estimate only: measure yours and pass --fps.
DEFAULT_FPS = 40.0


def print_plan(grid, fps: float, console: Console) -> None:
    """The dry run: what launching ``grid`` would register and cost."""
    runs_per_cell: dict[str, int] = {}
    frames_per_cell: dict[str, int] = {}
    for run in grid.runs:
        runs_per_cell[run.cell_key] = runs_per_cell.get(run.cell_key, 0) + 1
        frames_per_cell[run.cell_key] = frames_per_cell.get(run.cell_key, 0) + run.config.train_frames
    table = Table(title=f"study {grid.name}: {grid.path}")
    for col in ("#", "cell", "runs", "frames"):
        table.add_column(col, justify="left" if col == "cell" else "right")
    for i, cell in enumerate(grid.cells):
        table.add_row(str(i + 1), cell.label, str(runs_per_cell[cell.key]), f"{frames_per_cell[cell.key]:,}")
    console.print(table)
    frames = sum(frames_per_cell.values())
    hours = frames / fps / 3600
    console.print(f"{grid.name}: {len(grid.cells)} cells x {len(grid.tasks)} tasks x {len(grid.seeds)} seeds = "
                  f"{len(grid.runs)} runs, {frames:,} frames, ~{hours:,.1f} GPU-hours at {fps:g} frames/s"
                  + (f"; probe: {len(grid.probe.augmentations)} augmentations x {grid.probe.episodes} episodes "
                     f"per run" if grid.probe else "") + " (dry run: nothing written)", soft_wrap=True)


@click.command()
@click.argument("grid_path", metavar="GRID", type=click.Path(dir_okay=False))
@db_option
@click.option("--executor", type=click.Choice(EXECUTORS), default=None,
              help="Where runs execute: debug (in this process), local (child processes), slurm. "
                   "Default: the grid's launcher.executor.")
@click.option("--max-parallel", type=click.IntRange(min=1), default=None,
              help="Runs executing at once with the local executor. Default: the grid's launcher.max_parallel.")
@click.option("--device", default=None, metavar="DEVICE",
              help="Torch device of each run: auto, cpu, cuda or cuda:N. Default: the grid's launcher.device.")
@click.option("--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Folder holding one directory per run (named by run id), with its logs.")
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
@click.option("--dry-run", is_flag=True,
              help="Validate GRID and print its cells, runs, total frames and estimated GPU-hours; write nothing.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=DEFAULT_FPS, show_default=True,
              help="Training speed in environment frames per second per run, for the --dry-run GPU-hour "
                   "estimate (default: DrQ-v2's reported speed on one GPU).")
def launch(grid_path, db_url, executor, max_parallel, device, run_root, no_progress, dry_run, fps):
    """Run every run of GRID that is not finished yet, recording results in the database.

    Runs already done are skipped and none is registered twice; an interrupted run resumes from its
    latest checkpoint. Local executors wait for the runs; slurm returns once the jobs are submitted.
    Exits 1 if any run failed.
    """
    grid = load_grid(grid_path)  # validated before anything is written
    if dry_run:
        print_plan(grid, fps, Console(width=None if sys.stdout.isatty() else 160))
        return
    from study.launcher import launch as run_launch

    report = run_launch(grid, resolve_db(db_url), executor=executor, max_parallel=max_parallel, device=device,
                        run_root=run_root, progress=not no_progress)
    click.echo(f"{grid.name}: {report.already_done + report.done}/{report.total} runs done"
               + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report.failed else "")
               + (f", {report.still_running} still running elsewhere" if report.still_running else ""))
    if not report.ok:
        sys.exit(1)


@click.command()
@db_option
@click.option("--study", "study_name", default=None, metavar="NAME", help="Only this study. Default: every study.")
def status(db_url, study_name):
    """Print a table of runs by state (pending, running, done, failed, preempted) per study and cell."""
    store = Store(resolve_db(db_url))
    counts = store.status_counts(study_name)
    console = Console(width=None if sys.stdout.isatty() else 160)
    if counts.empty:
        console.print(f"no runs in {store.url}" + (f" for study {study_name!r}" if study_name else ""))
        return
    table = Table(title=f"runs in {store.url}")
    for col in ("study", "cell", *RUN_STATUSES, "total"):
        table.add_column(col, justify="left" if col in ("study", "cell") else "right")
    wide = counts.pivot_table(index=["study", "cell"], columns="status", values="runs", fill_value=0)
    for (study, cell), row in wide.iterrows():
        values = [int(row.get(s, 0)) for s in RUN_STATUSES]
        table.add_row(study, cell, *(str(v) for v in values), str(sum(values)))
    console.print(table)


COMMANDS = [launch, status]
