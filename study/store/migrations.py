"""Versioned, transactional schema migrations (a small Alembic-like ladder).

Each migration is frozen once released: it builds the tables of its own version with Core
definitions of its own, never from the live ORM models, so an old database always upgrades along
the same path. A test checks that the ladder's result equals the ORM models.
"""

from __future__ import annotations

import contextlib
import dataclasses
import uuid
from collections.abc import Callable

from sqlalchemy import (
    BigInteger,
    CheckConstraint,
    Column,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
    inspect,
    select,
    text,
)
from sqlalchemy.engine import Connection, Engine

from study.clock import utcnow
from study.errors import SchemaVersionError
from study.store.models import NAMING, SCHEMA_VERSION


@dataclasses.dataclass(frozen=True)
class Migration:
    version: int
    description: str
    upgrade: Callable[[Connection], None]


def _v1(conn: Connection) -> None:
    md = MetaData(naming_convention=NAMING)
    Table("schema_version", md, Column("version", Integer, primary_key=True),
          Column("description", String(200), nullable=False), Column("applied_at", DateTime, nullable=False))
    Table("studies", md, Column("id", Integer, primary_key=True, autoincrement=True),
          Column("name", String(200), nullable=False, unique=True), Column("grid_path", Text, nullable=False),
          Column("grid_text", Text, nullable=False), Column("grid_hash", String(64), nullable=False),
          Column("created_at", DateTime, nullable=False))
    Table("cells", md, Column("id", Integer, primary_key=True, autoincrement=True),
          Column("study_id", Integer, ForeignKey("studies.id", ondelete="CASCADE"), nullable=False),
          Column("key", String(64), nullable=False), Column("label", Text, nullable=False),
          Column("params", Text, nullable=False), UniqueConstraint("study_id", "key"))
    runs = Table(
        "runs", md, Column("id", String(32), primary_key=True),
        Column("study_id", Integer, ForeignKey("studies.id", ondelete="CASCADE"), nullable=False),
        Column("cell_id", Integer, ForeignKey("cells.id", ondelete="CASCADE"), nullable=False),
        Column("task", String(100), nullable=False), Column("seed", Integer, nullable=False),
        Column("config", Text, nullable=False), Column("train_frames", Integer, nullable=False),
        Column("status", String(16), nullable=False), Column("attempt", Integer, nullable=False),
        Column("host", String(200)), Column("pid", Integer), Column("device", String(100)),
        Column("job_id", String(100)), Column("code_version", String(100)), Column("run_dir", Text),
        Column("log_path", Text), Column("created_at", DateTime, nullable=False),
        Column("started_at", DateTime), Column("finished_at", DateTime), Column("wall_seconds", Float),
        Column("frames_done", Integer, nullable=False), Column("error", Text),
        CheckConstraint("status IN ('pending', 'running', 'done', 'failed', 'preempted')", name="status"))
    Index(None, runs.c.study_id, runs.c.status)
    Index(None, runs.c.cell_id)
    for name, cols in (("eval_episodes", [Column("frame", Integer, nullable=False),
                                          Column("episode", Integer, nullable=False),
                                          Column("return", Float), Column("length", Integer, nullable=False)]),
                       ("train_metrics", [Column("frame", Integer, nullable=False),
                                          Column("name", String(100), nullable=False), Column("value", Float)]),
                       ("aug_schedule", [Column("step", Integer, nullable=False),
                                         Column("op", String(100), nullable=False)])):
        key = {"eval_episodes": ("frame", "episode"), "train_metrics": ("frame", "name"),
               "aug_schedule": ("step",)}[name]
        Table(name, md, Column("id", Integer, primary_key=True, autoincrement=True),
              Column("run_id", String(32), ForeignKey("runs.id", ondelete="CASCADE"), nullable=False),
              Column("attempt", Integer, nullable=False), *cols, UniqueConstraint("run_id", "attempt", *key))
    md.create_all(conn)


# Views for plain-SQL users (sqlite3 shell, DuckDB, psql). NULL in a float column means NaN (see
# models.NaNFloat); v_curves keeps that: a frame with a NaN episode has a NULL mean, never a mean of the rest.
V2_VIEWS = {
    "v_runs": """
        SELECT r.id AS run_id, s.name AS study, c.label AS cell, c.key AS cell_key, c.params AS params,
               r.task, r.seed, r.status, r.attempt, r.train_frames, r.frames_done, r.host, r.device,
               r.job_id, r.code_version, r.run_dir, r.log_path, r.created_at, r.started_at,
               r.finished_at, r.wall_seconds, r.error, r.config
        FROM runs r JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id""",
    "v_eval_episodes": """
        SELECT r.id AS run_id, s.name AS study, c.label AS cell, r.task, r.seed, r.status, e.attempt,
               e.frame, e.episode, e."return" AS "return", e.length
        FROM eval_episodes e JOIN runs r ON r.id = e.run_id AND e.attempt = r.attempt
        JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id""",
    "v_curves": """
        SELECT run_id, study, cell, task, seed, status, frame,
               CASE WHEN COUNT("return") < COUNT(*) THEN NULL ELSE AVG("return") END AS mean_return,
               COUNT(*) AS episodes
        FROM v_eval_episodes GROUP BY run_id, study, cell, task, seed, status, frame""",
    "v_train_metrics": """
        SELECT r.id AS run_id, s.name AS study, c.label AS cell, r.task, r.seed, m.attempt, m.frame,
               m.name, m.value
        FROM train_metrics m JOIN runs r ON r.id = m.run_id AND m.attempt = r.attempt
        JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id""",
    "v_probe_results": """
        SELECT r.id AS run_id, s.name AS study, c.label AS cell, r.task, r.seed, p.attempt, p.frame,
               p.op, p.op_spec, p.strength, p.episode, p."return" AS "return"
        FROM probe_results p JOIN runs r ON r.id = p.run_id AND p.attempt = r.attempt
        JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id""",
}


def _v2(conn: Connection) -> None:
    md = MetaData(naming_convention=NAMING)
    runs = Table("runs", md, Column("id", String(32), primary_key=True), Column("study_id", Integer),
                 Column("task", String(100)), Column("seed", Integer))  # the existing table, for FKs
    probes = Table(
        "probe_results", md, Column("id", Integer, primary_key=True, autoincrement=True),
        Column("run_id", String(32), ForeignKey("runs.id", ondelete="CASCADE"), nullable=False),
        Column("attempt", Integer, nullable=False), Column("frame", Integer, nullable=False),
        Column("op", String(100), nullable=False), Column("op_spec", String(500), nullable=False),
        Column("strength", Float, nullable=False), Column("episode", Integer, nullable=False),
        Column("return", Float), Column("created_at", DateTime, nullable=False),
        UniqueConstraint("run_id", "attempt", "frame", "op_spec", "strength", "episode",
                         name="uq_probe_results_key"))
    checkpoints = Table(
        "checkpoints", md, Column("id", Integer, primary_key=True, autoincrement=True),
        Column("run_id", String(32), ForeignKey("runs.id", ondelete="CASCADE"), nullable=False),
        Column("attempt", Integer, nullable=False), Column("frame", Integer, nullable=False),
        Column("step", Integer, nullable=False), Column("path", Text, nullable=False),
        Column("created_at", DateTime, nullable=False), UniqueConstraint("run_id", "attempt", "frame"))
    progress = Table(
        "journal_progress", md, Column("path", String(1000), primary_key=True),
        Column("run_id", String(32), nullable=False), Column("bytes_done", Integer, nullable=False),
        Column("records", Integer, nullable=False), Column("updated_at", DateTime, nullable=False))
    md.create_all(conn, tables=[probes, checkpoints, progress])
    Index("ix_runs_study_id_task_seed", runs.c.study_id, runs.c.task, runs.c.seed).create(conn)
    for name, sql in V2_VIEWS.items():
        conn.execute(text(f"CREATE VIEW {name} AS {sql}"))


V3_V_RUNS = """
        SELECT r.id AS run_id, s.name AS study, c.label AS cell, c.key AS cell_key, c.params AS params,
               r.task, r.seed, r.status, r.attempt, r.train_frames, r.frames_done, r.host, r.device,
               r.job_id, r.code_version, r.run_dir, r.log_path, r.created_at, r.started_at,
               r.finished_at, r.wall_seconds, r.error, r.config, r.runtime
        FROM runs r JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id"""


def _v3(conn: Connection) -> None:
    conn.execute(text("ALTER TABLE runs ADD COLUMN runtime TEXT"))
    conn.execute(text("DROP VIEW v_runs"))  # a view lists its columns when created: v_runs gains runtime
    conn.execute(text(f"CREATE VIEW v_runs AS {V3_V_RUNS}"))


# Schema 4: every view reads a run's studies through study_runs (a run shared by two studies is listed under
# each, with that study's cell).
_MEMBERSHIP = ("JOIN study_runs sr ON sr.run_id = r.id JOIN studies s ON s.id = sr.study_id "
               "JOIN cells c ON c.id = sr.cell_id")
V4_VIEWS = {
    "v_runs": V3_V_RUNS.replace("JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id", _MEMBERSHIP),
    **{name: sql.replace("JOIN studies s ON s.id = r.study_id JOIN cells c ON c.id = r.cell_id", _MEMBERSHIP)
       for name, sql in V2_VIEWS.items() if name != "v_runs"},
}


def _v4(conn: Connection) -> None:
    md = MetaData(naming_convention=NAMING)
    Table("studies", md, Column("id", Integer, primary_key=True))  # the existing tables, for FKs
    Table("runs", md, Column("id", String(32), primary_key=True))
    Table("cells", md, Column("id", Integer, primary_key=True))
    members = Table(
        "study_runs", md,
        Column("study_id", Integer, ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True),
        Column("run_id", String(32), ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True),
        Column("cell_id", Integer, ForeignKey("cells.id", ondelete="CASCADE"), nullable=False))
    Index(None, members.c.run_id)
    Index(None, members.c.cell_id)
    md.create_all(conn, tables=[members])
    when = DateTime().compile(dialect=conn.dialect)
    conn.execute(text(f"ALTER TABLE runs ADD COLUMN resumed_at {when}"))
    conn.execute(text(f"ALTER TABLE runs ADD COLUMN lease_owner {String(64).compile(dialect=conn.dialect)}"))
    conn.execute(text(f"ALTER TABLE runs ADD COLUMN lease_until {when}"))
    conn.execute(text("INSERT INTO study_runs (study_id, run_id, cell_id) SELECT study_id, id, cell_id FROM runs"))
    for name in reversed(VIEWS):  # v_curves reads v_eval_episodes: drop it first, create it last
        conn.execute(text(f"DROP VIEW {name}"))
    for name in VIEWS:
        conn.execute(text(f"CREATE VIEW {name} AS {V4_VIEWS[name]}"))


def _v5(conn: Connection) -> None:
    md = MetaData(naming_convention=NAMING)
    info = Table("database_info", md, Column("key", String(64), primary_key=True),
                 Column("value", String(200), nullable=False))
    md.create_all(conn, tables=[info])
    conn.execute(info.insert().values(key="database_id", value=uuid.uuid4().hex))


def _v6(conn: Connection) -> None:
    dialect = conn.dialect
    conn.execute(text(f"ALTER TABLE checkpoints ADD COLUMN kind {String(16).compile(dialect=dialect)} "
                      "NOT NULL DEFAULT 'resume'"))
    conn.execute(text(f"ALTER TABLE checkpoints ADD COLUMN bytes {BigInteger().compile(dialect=dialect)}"))
    conn.execute(text(f"ALTER TABLE checkpoints ADD COLUMN deleted_at {DateTime().compile(dialect=dialect)}"))


def _v7(conn: Connection) -> None:
    token = String(64).compile(dialect=conn.dialect)
    conn.execute(text(f"ALTER TABLE runs ADD COLUMN claim {token}"))
    conn.execute(text(f"ALTER TABLE journal_progress ADD COLUMN head {token}"))


_V1_STATUSES = "status IN ('pending', 'running', 'done', 'failed', 'preempted')"
_V8_STATUSES = "status IN ('pending', 'running', 'done', 'failed', 'preempted', 'skipped')"
V8_V_RUNS = V4_VIEWS["v_runs"].replace("r.config, r.runtime", "r.config, r.runtime, r.skip_reason")


def _v8(conn: Connection) -> None:
    """Runs may be ``skipped`` (an adaptive study will not run them), with why in ``runs.skip_reason``. SQLite
    cannot alter a CHECK constraint: its runs table is rebuilt from its own stored definition with only the
    status list changed (every column, named constraint and foreign key kept), its rows copied, its indexes made
    again; the tables whose foreign keys name runs name the new one (rebuilt under the same name, with
    foreign-key actions off: :func:`upgrade`). The views read runs: made again, v_runs with skip_reason."""
    for name in reversed(VIEWS):
        conn.execute(text(f"DROP VIEW {name}"))
    if conn.dialect.name == "sqlite":
        _rebuild_sqlite_runs(conn, _V1_STATUSES, _V8_STATUSES)
    else:
        conn.execute(text("ALTER TABLE runs DROP CONSTRAINT ck_runs_status"))
        conn.execute(text(f"ALTER TABLE runs ADD CONSTRAINT ck_runs_status CHECK ({_V8_STATUSES})"))
    conn.execute(text("ALTER TABLE runs ADD COLUMN skip_reason TEXT"))
    for name in VIEWS:
        conn.execute(text(f"CREATE VIEW {name} AS {V8_V_RUNS if name == 'v_runs' else V4_VIEWS[name]}"))


def _rebuild_sqlite_runs(conn: Connection, old: str, new: str) -> None:
    """SQLite's table rebuild (https://sqlite.org/lang_altertable.html#otheralter): a new table from the stored
    CREATE with ``old`` replaced by ``new``, the rows copied, the old table dropped, the new one renamed."""
    table_sql = conn.execute(text("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'runs'")).scalar()
    indexes = conn.execute(text("SELECT sql FROM sqlite_master WHERE type = 'index' AND tbl_name = 'runs' "
                                "AND sql IS NOT NULL")).scalars().all()
    head = "CREATE TABLE runs ("
    if not table_sql or not table_sql.startswith(head) or table_sql.count(old) != 1:
        raise SchemaVersionError("the runs table is not as this schema version made it (its status constraint "
                                 "differs): not an augstudy database, or one changed by hand")
    conn.execute(text("CREATE TABLE runs_rebuilt (" + table_sql[len(head):].replace(old, new)))
    columns = ", ".join(f'"{row[1]}"' for row in conn.execute(text("PRAGMA table_info(runs)")))
    conn.execute(text(f"INSERT INTO runs_rebuilt ({columns}) SELECT {columns} FROM runs"))
    conn.execute(text("DROP TABLE runs"))
    conn.execute(text("ALTER TABLE runs_rebuilt RENAME TO runs"))
    for sql in indexes:
        conn.execute(text(sql))


MIGRATIONS: tuple[Migration, ...] = (
    Migration(1, "initial schema: studies, cells, runs, eval_episodes, train_metrics, aug_schedule", _v1),
    Migration(2, "probe_results, checkpoints, journal_progress, index runs(study, task, seed), SQL views", _v2),
    Migration(3, "runs.runtime: what the current attempt ran with (rendering backend, torch/CUDA, threads, speed)", _v3),
    Migration(4, "study_runs: a run (identified by its configuration) belongs to every study that needs it; "
                 "runs.resumed_at: a resume is applied once; runs.lease_*: a run is claimed before it runs", _v4),
    Migration(5, "database_info.database_id: runs write it into their journals; a journal lands only in its own "
                 "database", _v5),
    Migration(6, "checkpoints.kind (resume or policy), bytes and deleted_at: what a run keeps on disk, and what "
                 "its release or `study gc` deleted", _v6),
    Migration(7, "runs.claim: ingest refuses a record of a job that lost its claim; journal_progress.head: a "
                 "journal is known by its first record", _v7),
    Migration(8, "runs.status may be skipped (a seed an adaptive study does not run), runs.skip_reason says why",
              _v8),
)
VIEWS = tuple(V2_VIEWS)
"""Names of the SQL views of the current schema."""
assert MIGRATIONS[-1].version == SCHEMA_VERSION, "every schema version needs its migration"


def current_version(conn: Connection) -> int | None:
    """Schema version of the database, 0 for an empty one, None for a database that is not ours."""
    tables = set(inspect(conn).get_table_names())
    if "schema_version" not in tables:
        return 0 if not tables else None
    md = MetaData()
    table = Table("schema_version", md, autoload_with=conn)
    return conn.execute(select(table.c.version).order_by(table.c.version.desc()).limit(1)).scalar() or 0


def upgrade(engine: Engine, url_for_messages: str) -> list[int]:
    """Apply pending migrations, each in its own transaction; return the versions applied.

    Two launchers may open a new database at once: each migration holds the database's write lock
    and re-reads the version inside it, so the second one waits and then finds nothing left to do.
    """
    applied = []
    while True:
        with engine.connect() as conn, _foreign_key_actions_off(conn), conn.begin():
            _hold_write_lock(conn)
            version = _ours_and_not_newer(current_version(conn), url_for_messages)
            pending = [m for m in MIGRATIONS if m.version > version]
            if not pending:
                return applied
            migration = pending[0]
            migration.upgrade(conn)
            _refuse_broken_keys(conn, migration)
            md = MetaData()
            table = Table("schema_version", md, autoload_with=conn)
            conn.execute(table.insert().values(version=migration.version, description=migration.description,
                                               applied_at=utcnow()))
        applied.append(migration.version)


@contextlib.contextmanager
def _foreign_key_actions_off(conn: Connection):
    """SQLite: foreign keys off while a migration runs (a table rebuilt drops the old one: with them on, that drop
    would cascade to every row that names it); checked before it commits (:func:`_refuse_broken_keys`), and on
    again before the connection goes back to the pool. The pragma is a no-op inside a transaction: set before."""
    sqlite = conn.dialect.name == "sqlite"
    if sqlite:
        conn.exec_driver_sql("PRAGMA foreign_keys=OFF")
        conn.commit()  # ends SQLAlchemy's autobegun transaction (the driver began none for a pragma)
    try:
        yield
    finally:
        if sqlite:
            conn.rollback()  # whatever a failed migration left open, before the pragma
            conn.exec_driver_sql("PRAGMA foreign_keys=ON")
            conn.commit()


def _refuse_broken_keys(conn: Connection, migration: Migration) -> None:
    """SQLite: a migration that leaves a row whose foreign key names nothing is rolled back, never committed."""
    if conn.dialect.name == "sqlite":
        broken = conn.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
        if broken:
            raise SchemaVersionError(f"schema migration {migration.version} would leave {len(broken)} rows whose "
                                     f"foreign key names nothing (first: table {broken[0][0]}); nothing was changed")


_MIGRATION_LOCK_KEY = 0x61756773  # "augs": PostgreSQL advisory-lock key, held only while migrating


def _hold_write_lock(conn: Connection) -> None:
    """Take the lock that serialises migrations, released when the transaction ends."""
    dialect = conn.dialect.name
    if dialect == "sqlite":
        conn.exec_driver_sql("BEGIN IMMEDIATE")  # waits up to busy_timeout for another writer
    elif dialect == "postgresql":
        conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _MIGRATION_LOCK_KEY})


def check(engine: Engine, url_for_messages: str) -> None:
    """Refuse a database whose version is not this code's, saying what to do."""
    with engine.connect() as conn:
        version = current_version(conn)
    if _ours_and_not_newer(version, url_for_messages) == SCHEMA_VERSION:
        return
    raise SchemaVersionError(
        f"{url_for_messages} has schema version {version}; this code needs {SCHEMA_VERSION}. "
        f"Run: study db upgrade --db {url_for_messages}")


def _ours_and_not_newer(version: int | None, url: str) -> int:
    """``version`` of a database this code can use or upgrade; refuse another program's or a newer one."""
    if version is None:
        raise SchemaVersionError(f"{url} holds tables that are not an augstudy database")
    if version > SCHEMA_VERSION:
        raise SchemaVersionError(f"{url} has schema version {version}, newer than this code's {SCHEMA_VERSION}: "
                                 "upgrade augstudy (pip install -U augstudy) before using this database")
    return version
