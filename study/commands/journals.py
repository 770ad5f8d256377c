"""Landing the run journals in the results database before a command reads it."""

from __future__ import annotations

import click


def sync_first(store, run_root: str) -> None:
    """Land every run journal under ``run_root`` in ``store`` before reading it (``study sync``)."""
    counts = store.sync(run_root)
    for line in counts.stale:  # a job that lost its claim wrote on: its records are not the attempt's
        click.echo(f"warning: refused: {line}", err=True)
    for line in counts.set_aside:  # one bad journal stops nothing: the rest landed; say which and why
        click.echo(f"warning: set aside: {line}", err=True)
    if counts.foreign:
        click.echo(f"note: {len(counts.foreign)} journals under {run_root} belong to another results database; "
                   "left alone (study sync lists them)", err=True)
    if counts.inserted:
        click.echo(f"synced {counts.inserted} new records from {counts.journals - counts.skipped} journals "
                   f"under {run_root}", err=True)
