"""``study db upgrade|info|export|load``, ``study sync`` and ``study import``: the results database itself."""

from __future__ import annotations

import sys

import click

from study.commands.options import db_option, resolve_db, run_root_option


@click.group()
def db() -> None:
    """Manage the results database: upgrade its schema, inspect it, export and load studies."""


@db.command()
@db_option
def upgrade(db_url):
    """Create the database or upgrade its schema to this code's version (run once, before jobs start)."""
    from study.store import Store

    store = Store(resolve_db(db_url), migrate=True)
    click.echo(f"{store.url}: schema version {store.schema_version()}" +
               (f" (applied {', '.join(map(str, store.applied))})" if store.applied else " (already current)"))
    store.close()


@db.command()
@db_option
def info(db_url):
    """Print the database URL, its schema version, and row counts per table and per study."""
    from study.errors import SchemaVersionError
    from study.store import Store, migrations
    from study.store.engine import make_engine

    url = resolve_db(db_url)
    try:
        store = Store(url)
    except SchemaVersionError:
        engine = make_engine(url)
        with engine.connect() as conn:
            click.echo(f"url: {url}\nschema version: {migrations.current_version(conn)}")
        engine.dispose()
        raise
    click.echo(f"url: {store.url}")
    click.echo(f"schema version: {store.schema_version()}")
    click.echo("rows per table:")
    for table, n in store.row_counts().items():
        click.echo(f"  {table:<18} {n}")
    per_study = store.study_row_counts()
    click.echo("rows per study:" + ("" if len(per_study) else " (no studies)"))
    if len(per_study):
        click.echo(per_study.to_string(index=False))


@db.command()
@db_option
@click.option("--study", "study_name", required=True, metavar="NAME", help="The study to export.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="File to write: JSON lines, gzip-compressed when the name ends in .gz.")
def export(db_url, study_name, out_path):
    """Write one study (grid, cells, runs, every result of every attempt) to a portable file."""
    from study.store import Store
    from study.store.exchange import export_study

    store = Store(resolve_db(db_url))
    counts = export_study(store, study_name, out_path)
    click.echo(f"{out_path}: study {study_name}, {counts['cells']} cells, {counts['runs']} runs, "
               f"{counts['records']} result records")


@db.command()
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@db_option
def load(file, db_url):
    """Load a file written by `study db export` into the database (creating it if needed).

    What is already there is checked, never duplicated; loading twice adds nothing."""
    from study.store import Store
    from study.store.exchange import load_export, read_export

    export = read_export(file)  # checked before the database is opened (or created)
    store = Store(resolve_db(db_url), migrate=True)
    name, counts = load_export(store, export)
    click.echo(f"{file}: study {name} into {store.url}: {counts.inserted} records added, "
               f"{counts.present} already there{_skips_said(counts)}")


def _skips_said(counts) -> str:
    """``; N runs skipped as exported, M kept ...`` for an export that carries skipped runs (empty when none)."""
    if not (counts.skips or counts.skips_kept):
        return ""
    return (f"; {counts.skips} runs skipped as exported, {counts.skips_kept} kept as this database has them "
            "(done, running, claimed, or skipped for another reason)")


def skipped_why(counts) -> str:
    """`` (N skipped: why)`` for the journals a sync did not read (empty when none): unchanged since the last
    sync, another database's, or of runs this database does not hold."""
    if not counts.skipped:
        return ""
    other = counts.skipped - counts.unchanged - len(counts.foreign)
    reasons = [f"{counts.unchanged} unchanged since the last sync" if counts.unchanged else "",
               f"{len(counts.foreign)} written for another database" if counts.foreign else "",
               f"{other} of runs this database does not hold" if other > 0 else ""]
    return f" ({counts.skipped} skipped: {', '.join(r for r in reasons if r)})"


@click.command()
@db_option
@run_root_option
def sync(db_url, run_root):
    """Ingest every run journal under the run root into the database; records already there are checked,
    never duplicated or overwritten (a disagreeing record is an error naming it)."""
    from study.store import Store

    store = Store(resolve_db(db_url))
    counts = store.sync(run_root)
    click.echo(f"{run_root}: {counts.journals} journals{skipped_why(counts)}, "
               f"{counts.inserted} records landed, {counts.present} already in {store.url}")
    if counts.unknown:
        click.echo(f"left alone: journals of {len(counts.unknown)} runs this database does not hold: "
                   f"{' '.join(counts.unknown[:10])}{' ...' if len(counts.unknown) > 10 else ''}", err=True)
    for line in counts.foreign:
        click.echo(f"left alone: {line}", err=True)
    for line in counts.stale:
        click.echo(f"refused: {line}", err=True)
    for line in counts.set_aside:
        click.echo(f"set aside: {line}", err=True)
    if counts.set_aside:
        sys.exit(1)


@click.group(name="import")
def import_() -> None:
    """Import published runs as an external study, beside our own in reports and notebooks."""


@import_.command(name="drqv2-curves")
@click.argument("files", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@db_option
@click.option("--study", "study_name", default="drqv2-published", show_default=True, metavar="NAME",
              help="Study the imported runs go to (one cell per agent, one run per task and seed).")
def drqv2_curves(files, db_url, study_name):
    """Load DrQ-v2's published curve CSVs (columns agent, task, seed, frame, episode_reward, hour).

    Importing the same files again adds nothing; a file disagreeing with an earlier import is an error."""
    from study.names import check_study_name
    from study.store import Store, reading
    from study.store.importers import drqv2_curves as run_import

    check_study_name(study_name, "--study")
    store = Store(resolve_db(db_url), migrate=True)
    counts = run_import(store, files, study=study_name)
    runs = reading.runs(store, study_name)
    click.echo(f"{study_name}: {len(runs)} runs in {store.url}; {counts.inserted} records added, "
               f"{counts.present} already there")


@click.command(name="db")
@click.option("--runs", default=4, show_default=True, type=click.IntRange(min=1),
              help="Journals to write and sync, each shaped like one full run (see --frames).")
@click.option("--frames", default=1_500_000, show_default=True, type=click.IntRange(min=10_000),
              help="Training frames of each simulated run: an evaluation of 10 episodes every 10,000 frames "
                   "and 8 training metrics every 1,000 frames, as the paper's runs write.")
def bench_db(runs, frames):
    """Print journal and sync throughput on a temporary SQLite database (figures, never assertions)."""
    import shutil
    import tempfile
    import time
    from pathlib import Path

    from study.grid import parse_grid
    from study.job.recorder import JournaledRecorder
    from study.store import Store

    tmp = Path(tempfile.mkdtemp(prefix="augstudy-bench-"))
    grid = parse_grid(f"study: bench\ntasks: [cartpole_balance]\nseeds: {runs}\ntrain_frames: {frames}\n"
                      "axes:\n  augmentation: [none]\n", "bench.yaml")
    store = Store(f"sqlite:///{tmp / 'bench.db'}", migrate=True)
    store.register(grid)
    start = time.perf_counter()
    for spec in grid.runs:
        rec = JournaledRecorder(spec.run_id, tmp / "runs" / spec.run_id, store.url, direct=False)
        rec.start(host="bench", pid=0, device="cpu", job_id=None, code_version="bench", log_path=None)
        for frame in range(0, frames + 1, 10_000):
            rec.evaluation(frame, [1.0] * 10, [500] * 10)
        for frame in range(1000, frames + 1, 1000):
            rec.metrics(frame, {f"metric_{i}": 0.5 for i in range(8)})
        rec.finish(frames=frames, wall_seconds=1.0)
        rec.close()
    written = time.perf_counter() - start
    timings = []
    for _ in range(2):
        start = time.perf_counter()
        counts = store.sync(tmp / "runs")
        timings.append((time.perf_counter() - start, counts))
    (first, c1), (second, _) = timings
    records = c1.inserted
    click.echo(f"journal writes (fsync'd): {records / written:,.0f} records/s ({written / runs:.2f} s per run)")
    click.echo(f"first sync: {records / first:,.0f} records/s ({first / runs:.3f} s per run, "
               f"{sum(store.row_counts()[t] for t in ('eval_episodes', 'train_metrics')):,} rows)")
    click.echo(f"second sync (unchanged journals): {second * 1000 / runs:.2f} ms per run")
    store.close()
    shutil.rmtree(tmp, ignore_errors=True)


COMMANDS = [db, sync, import_]
BENCH_COMMANDS = [bench_db]
