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
