"""``study launch`` and ``study status``."""

from __future__ import annotations

import sys

import click
from rich.console import Console
from rich.table import Table

from study.commands.common import db_option, resolve_db, run_root_option, sync_first
from study.grid import EXECUTORS, load_grid
from study.store import RUN_STATUSES, Store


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
def launch(grid_path, db_url, executor, max_parallel, device, run_root, no_progress):
    """Run every run of GRID that is not finished yet, recording results in the database.

    Runs already done are skipped and none is registered twice; a run whose process died is run
    again from scratch. Exits 1 if any run failed.
    """
    from study.launcher import launch as run_launch

    grid = load_grid(grid_path)  # validated before anything is written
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
@run_root_option
def status(db_url, study_name, run_root):
    """Print a table of runs by state (pending, running, done, failed, preempted) per study and cell."""
    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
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
