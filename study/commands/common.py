"""Options shared by several commands."""

from __future__ import annotations

import click

from study.store.store import ENV_VAR, default_url

db_option = click.option(
    "--db", "db_url", default=None, metavar="URL",
    help=f"Results database, any SQLAlchemy URL. Default: ${ENV_VAR}, else sqlite:///study.db in the "
         "current directory.")


def resolve_db(db_url: str | None) -> str:
    return db_url or default_url()

run_root_option = click.option(
    "--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
    help="Folder holding one directory per run; the run journals found there are ingested first.")


def sync_first(store, run_root: str) -> None:
    """Land every run journal under ``run_root`` in ``store`` before reading it (``study sync``)."""
    counts = store.sync(run_root)
    for line in counts.set_aside:  # one bad journal stops nothing: the rest landed; say which and why
        click.echo(f"warning: set aside: {line}", err=True)
    if counts.foreign:
        click.echo(f"note: {len(counts.foreign)} journals under {run_root} belong to another results database; "
                   "left alone (study sync lists them)", err=True)
    if counts.inserted:
        click.echo(f"synced {counts.inserted} new records from {counts.journals - counts.skipped} journals "
                   f"under {run_root}", err=True)
