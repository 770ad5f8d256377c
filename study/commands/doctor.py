"""``study doctor``: is this machine ready to run a study? One table; non-zero exit on a failure."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import click

from study.commands.options import db_option, resolve_db
from study.launch.preflight import FAIL, OK, SKIP, WARN, check_render, check_torch, gpu_of

__all__ = ["FAIL", "OK", "SKIP", "WARN", "check_render", "check_torch", "doctor"]


def check_db(db_url: str) -> tuple[str, str, str]:
    from sqlalchemy import text

    from agent.errors import AugstudyError
    from study.errors import DatabaseError, NoDatabaseError, SchemaVersionError
    from study.store import Store

    try:
        store = Store(db_url)  # never created nor migrated here: the doctor changes nothing
        try:  # a no-op write (DML, since SQLite's driver commits DDL at once), rolled back all the same
            with store.engine.connect() as conn:
                trans = conn.begin()
                conn.execute(text("UPDATE schema_version SET version = version"))
                trans.rollback()
        finally:
            store.close()
    except SchemaVersionError as e:
        return FAIL, f"{db_url}: {e}", "run the command it names (study db upgrade) before launching jobs"
    except NoDatabaseError:
        return _creatable(db_url)
    except DatabaseError as e:
        return FAIL, f"{db_url}: {e}", "check the --db URL / $AUGSTUDY_DB, the file's folder permissions, " \
                                      "or that the database server is up"
    except (AugstudyError, Exception) as e:  # any driver error means the same advice
        return FAIL, f"{db_url}: {e}", "check the --db URL / $AUGSTUDY_DB, the file's folder permissions, " \
                                      "or that the database server is up"
    return OK, f"{db_url} takes writes (schema migrated)", ""


def _creatable(db_url: str) -> tuple[str, str, str]:
    """A missing SQLite file: whether `study launch` could create it (its folder, or the nearest existing
    folder above, is a writable directory). Nothing is created."""
    from sqlalchemy.engine import make_url

    folder = Path(make_url(db_url).database).resolve().parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        return FAIL, f"{db_url}: cannot be created: {folder} is not a writable folder", \
            "give --db a path in a folder you can write, or fix the folder's permissions"
    return OK, f"no database yet at {db_url}: `study launch` creates it ({folder} is writable)", ""


def check_writes(db_url: str, run_root: str) -> tuple[str, str, str]:
    """How jobs of each executor will write their results (study.launch.placement), naming the filesystem of the
    SQLite file or the run root where it is a network one; a warning for a SQLite file there."""
    from study.launch.placement import writes_line

    warn, line = writes_line(None, db_url, run_root)
    if warn:
        return WARN, line, "keep the SQLite file on a local disk of the launching host (--db sqlite:////local/" \
                           "study.db), or use PostgreSQL"
    return OK, line, ""


def check_slurm() -> tuple[str, str, str]:
    if shutil.which("sinfo") is None:
        return SKIP, "sinfo not installed (only the debug and local executors can run here)", ""
    try:
        out = subprocess.run(["sinfo", "-h", "-o", "%P %a %D %T"], capture_output=True, text=True, timeout=20)
    except subprocess.TimeoutExpired:
        return WARN, "sinfo did not answer within 20 s", "is slurmctld up? (scontrol ping)"
    if out.returncode != 0:
        err = "; ".join(line.strip() for line in out.stderr.splitlines() if line.strip())
        return WARN, f"sinfo failed: {err[:160]}", "is slurmctld up? (scontrol ping)"
    parts = sorted({line.split()[0] for line in out.stdout.splitlines() if line.strip()})
    return OK, f"Slurm answers; partitions: {', '.join(parts) or '(none)'}", ""


def check_carla() -> tuple[str, str, str]:
    """Whether the CARLA servers of a CARLA run answer ($CARLA_HOST, $CARLA_PORT, $CARLA_EVAL_PORT): a warning,
    not a failure, when not (only CARLA runs need them); the detail is the line such a run fails with."""
    from agent import carla
    from agent.errors import AugstudyError

    try:
        return OK, carla.check_servers(), ""
    except AugstudyError as e:
        return WARN, str(e), f"only CARLA runs (grids/carla.yaml) need servers: see {carla.SERVER_DOC}"


def check_native() -> tuple[str, str, str]:
    """The C compiler behind the fast CPU augmentation kernels (agent/augment/native.c): ok once they build and
    load, a warning otherwise (the torch kernels then run: same values, slower on CPU)."""
    from agent.augment import native

    state = native.status()
    if state["kernels"] == "native":
        return OK, f"augmentation kernels compiled with {native.compiler()}: {state['library']}", ""
    return WARN, f"augmentation kernels: torch's ({state['reason']})", \
        "install a C compiler (cc, gcc or clang) for the faster CPU kernels; results are the same without"


def check_disk(run_root: str, min_free_gb: float) -> tuple[str, str, str]:
    path = Path(run_root).resolve()
    while not path.exists():
        path = path.parent
    free = shutil.disk_usage(path).free / 2**30
    detail = f"{free:.1f} GiB free under {path}"
    if free < min_free_gb:
        return FAIL, detail, f"free space below --min-free-gb {min_free_gb}: clean old run directories or use " \
                             "--run-root on a larger disk"
    return OK, detail, ""


@click.command()
@db_option
@click.option("--device", default="auto", show_default=True, metavar="DEVICE",
              help="Device runs will use (auto, cpu, cuda, cuda:N); cuda fails the check if no GPU is visible.")
@click.option("--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Folder that will hold run directories (its free disk is checked).")
@click.option("--min-free-gb", default=5.0, show_default=True, type=click.FloatRange(min=0),
              help="Free disk under --run-root below which the disk check fails, in GiB.")
def doctor(db_url, device, run_root, min_free_gb):
    """Check rendering (backend, renderer), torch and CUDA, the database and how jobs will write it, Slurm, CARLA servers, the C compiler of the fast augmentation kernels and free disk; print a table.

    Exits 1 if any check fails; the last column says what to do about it.
    """
    from rich.table import Table

    from study.console import data_console

    checks = [("render a frame", lambda: check_render(gpu_of(device))), ("torch device", lambda: check_torch(device)),
              ("database", lambda: check_db(resolve_db(db_url))),
              ("results writes", lambda: check_writes(resolve_db(db_url), run_root)), ("slurm", check_slurm),
              ("carla servers", check_carla), ("c compiler", check_native),
              ("disk for runs", lambda: check_disk(run_root, min_free_gb))]
    table = Table(title="study doctor")
    for col in ("check", "status", "detail", "what to do"):
        table.add_column(col, overflow="fold")
    failed = False
    for name, fn in checks:
        status, detail, advice = fn()
        failed |= status == FAIL
        table.add_row(name, status, detail, advice)
    data_console(width=None if sys.stdout.isatty() else 160).print(table)
    if failed:
        sys.exit(1)


COMMANDS = [doctor]
