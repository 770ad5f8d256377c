"""``study gc``: the files done runs no longer need, listed or deleted."""

from __future__ import annotations

import click

from study.commands.journals import sync_first
from study.commands.options import db_option, resolve_db
from study.store import Store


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


COMMANDS = [gc]
