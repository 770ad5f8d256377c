"""The ``study`` command line. Each command lives in :mod:`study.commands`; this file only wires them."""

from __future__ import annotations

import sys

import click

from agent.errors import AugstudyError


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 110})
@click.version_option(package_name="augstudy")
def cli() -> None:
    """Run, store and analyse data-augmentation studies for visual RL (DrQ-v2 on the DeepMind Control Suite)."""


@cli.group()
def bench() -> None:
    """Benchmarks that print figures (ratios measured in one run); they never assert timings."""


def register_commands() -> None:
    """Add every command family of :mod:`study.commands` to the ``study`` group (again: no change); ``main`` does it
    first, and so does whatever runs :data:`cli` itself (tests: ``CliRunner().invoke(cli, ...)``)."""
    # Imported here so that `study --help` stays cheap and each module stays independent.
    from study.commands import (
        augment,
        bench_agent,
        bench_report,
        db,
        doctor,
        export,
        gc,
        launch,
        logs,
        report,
        status,
    )

    for module in (launch, status, gc, report, bench_report, augment, db, export, bench_agent, doctor, logs):
        for command in getattr(module, "COMMANDS", ()):
            cli.add_command(command)
        for command in getattr(module, "BENCH_COMMANDS", ()):
            bench.add_command(command)


def main() -> None:
    register_commands()
    try:
        cli.main(standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except AugstudyError as e:
        click.echo(f"error: {e}", err=True)
        sys.exit(2)
    except OSError as e:  # a folder that cannot be written, a disk full: the path and why, in one line
        where = f"{e.filename}: " if e.filename else ""
        click.echo(f"error: {where}{e.strerror or e}", err=True)
        sys.exit(2)
