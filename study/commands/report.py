"""``study report``."""

from __future__ import annotations

import click

from study.analysis.stats import DEFAULT_REPS
from study.commands.common import db_option, resolve_db, run_root_option, sync_first
from study.store import Store


@click.command()
@db_option
@click.option("--study", "study_name", default=None, metavar="NAME",
              help="Study to report on. Default: every study in the database.")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Output folder. Default: reports/<study>/.")
@click.option("--reps", default=DEFAULT_REPS, show_default=True, type=click.IntRange(min=100),
              help="Bootstrap repetitions for the confidence intervals.")
@click.option("--seed", default=0, show_default=True, type=int,
              help="Seed of the bootstrap: the same database and seed give identical tables.")
@run_root_option
def report(db_url, study_name, out_dir, reps, seed, run_root):
    """Write learning curves (PNG, PDF) and a table of final returns with IQM and 95% CIs (CSV, Markdown)."""
    from study.report import write_report

    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
    studies = [study_name] if study_name else store.studies()
    if not studies:
        raise click.ClickException(f"no studies in {store.url}: run `study launch GRID` first")
    for name in studies:
        for path in write_report(store, name, out_dir or f"reports/{name}", reps=reps, seed=seed):
            click.echo(str(path))


COMMANDS = [report]
