"""Options shared by several commands: the results database (``--db``), the run root (``--run-root``) and
the launcher settings ``launch``, ``retry`` and ``probe`` override."""

from __future__ import annotations

import functools

import click

from study.grid.launcher_settings import EXECUTORS
from study.store.engine import ENV_VAR, database_url

db_option = click.option(
    "--db", "db_url", default=None, metavar="PATH|URL",
    help=f"Results database: the path of an SQLite file (relative to the current folder) or any SQLAlchemy URL. "
         f"Default: ${ENV_VAR} (the same forms), else study.db in the current folder.")


def resolve_db(db_url: str | None) -> str:
    """``--db`` (None: ``$AUGSTUDY_DB``, else study.db) as a URL, by the one rule (``database_url``)."""
    return database_url(db_url)

run_root_option = click.option(
    "--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
    help="Folder holding one directory per run; the run journals found there are ingested first.")


_LAUNCHER_OPTIONS = (
    click.option("--executor", type=click.Choice(EXECUTORS), default=None,
                 help="Where runs execute: debug (in this process), local (child processes), slurm, or simulate "
                      "(planted, seeded results in seconds, marked simulated: for rehearsing the reports). "
                      "Default: the grid's launcher.executor."),
    click.option("--max-parallel", type=click.IntRange(min=1), default=None,
                 help="Jobs executing at once with the local executor. Default: the grid's launcher.max_parallel."),
    click.option("--device", default=None, metavar="DEVICE",
                 help="Torch device of each job: auto, cpu, cuda or cuda:N. Default: the grid's launcher.device."),
    click.option("--partition", default=None, help="Slurm partition. Default: the grid's launcher.partition."),
    click.option("--time", "timeout_min", type=click.IntRange(min=1), default=None,
                 help="Time limit of one job in minutes; longer runs requeue and resume. Default: "
                      "launcher.timeout_min."),
    click.option("--cpus", "cpus_per_task", type=click.IntRange(min=1), default=None,
                 help="CPUs per job (also the run's thread count). Default: launcher.cpus_per_task."),
    click.option("--mem-gb", type=click.IntRange(min=1), default=None, help="Memory per Slurm job in GB."),
    click.option("--gpus", "gpus_per_node", type=click.IntRange(min=0), default=None, help="GPUs per Slurm job."),
    click.option("--array-parallelism", type=click.IntRange(min=1), default=None,
                 help="Jobs of one Slurm array running at once."),
    click.option("--runs-per-job", type=click.IntRange(min=1), default=None,
                 help="Runs packed into one job (one GPU), run at once with the job's CPUs split between them."),
    click.option("--sbatch", "sbatch_opts", multiple=True, metavar="KEY=VALUE",
                 help="Extra sbatch option, repeatable (e.g. --sbatch account=rl --sbatch qos=high); added to "
                      "launcher.sbatch."),
)
_OVERRIDES = ("executor", "max_parallel", "device", "partition", "timeout_min", "cpus_per_task", "mem_gb",
              "gpus_per_node", "array_parallelism", "runs_per_job")


def launcher_options(command):
    """The launcher settings a command may override (``launch``, ``retry`` and ``probe`` alike), given to it as
    one ``overrides`` mapping for ``LauncherSettings.with_overrides`` (None: the grid's setting)."""

    @functools.wraps(command)
    def with_overrides(*args, **kwargs):
        overrides = {name: kwargs.pop(name) for name in _OVERRIDES}
        overrides["sbatch"] = _pairs(kwargs.pop("sbatch_opts")) or None
        return command(*args, overrides=overrides, **kwargs)

    for option in reversed(_LAUNCHER_OPTIONS):
        with_overrides = option(with_overrides)
    return with_overrides


def _pairs(options: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for opt in options:
        key, sep, value = opt.partition("=")
        if not sep or not key:
            raise click.BadParameter(f"expected KEY=VALUE; got {opt!r}", param_hint="--sbatch")
        out[key] = value
    return out
