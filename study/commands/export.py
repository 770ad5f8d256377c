"""``study export tensorboard``: a study's runs as TensorBoard event files."""

from __future__ import annotations

import click

from study.commands.journals import sync_first
from study.commands.options import db_option, resolve_db, run_root_option


@click.group()
def export() -> None:
    """Write results from the database in other tools' formats (`study db export` moves studies between databases)."""


@export.command(short_help="A study's runs as TensorBoard event files.")
@db_option
@click.option("--study", "study_names", multiple=True, metavar="NAME",
              help="The study to write (repeatable). Default: every study in the database.")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder to write: one TensorBoard run per training run, OUT/<study>/<cell>/<task>/seed<k>/.")
@run_root_option
def tensorboard(db_url, study_names, out_dir, run_root):
    """Write a study's runs as TensorBoard events, one TensorBoard run per training run.

    Each run's current attempt goes to OUT/<study>/<cell>/<task>/seed<k>/, so that `tensorboard --logdir OUT`
    compares cells: eval/return_mean, eval/return_std, eval/length_mean and train/<metric> at each frame, the
    run's config as text, and study, cell, task and seed in the HParams tab. Exporting again replaces a run's
    events. Needs pip install "augstudy[tensorboard]"."""
    from study.job import tensorboard_events
    from study.names import study_name_problem
    from study.store import Store

    tensorboard_events.require()  # before the database is touched
    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
    names = list(study_names) or store.studies()
    if not names:
        raise click.ClickException(f"no studies in {store.url}: run `study launch GRID` first")
    for name in names:
        problem = None if study_names else study_name_problem(name)
        if problem:  # a name from the database becomes a folder: the one rule, wherever it came from
            click.echo(f"warning: study {name!r} in {store.url} not exported: {problem}", err=True)
            continue
        done = tensorboard_events.export(store, name, out_dir)
        empty = f" ({done.empty} without results yet, left out)" if done.empty else ""
        click.echo(f"{done.folder}: study {name}, {done.runs} runs, {done.scalars} scalars{empty}")
    click.echo(f"view with: tensorboard --logdir {out_dir}")


COMMANDS = [export]
