"""The store layer: the only code that touches ORM rows and sessions.

One session scope commits or rolls back; writes retry with backoff while SQLite is locked.
Jobs open the store with ``migrate=False`` and refuse a database of another schema version:
migrations run from the launcher or ``study db upgrade`` (serialised by a lock), never from jobs.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import functools
import json
import os
import random
import re
import sqlite3
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import pandas as pd
from sqlalchemy import create_engine, event, func, or_, select, update
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError, DataError, IntegrityError, NoSuchModuleError, OperationalError
from sqlalchemy.exc import DatabaseError as SQLAlchemyDatabaseError
from sqlalchemy.orm import Session, sessionmaker

from study import names
from study.clock import utcnow
from study.errors import DatabaseError, ValueRefusedError
from study.store import migrations, reading
from study.store.models import (
    RUN_STATUSES,
    AugScheduleRow,
    CellRow,
    CheckpointRow,
    DatabaseInfoRow,
    EvalEpisodeRow,
    JournalProgressRow,
    ProbeResultRow,
    RunRow,
    StudyRow,
    StudyRunRow,
    TrainMetricRow,
)

T = TypeVar("T")
ENV_VAR = "AUGSTUDY_DB"
BUSY_TIMEOUT_MS = 30_000
REGISTER_RACES = 3
"""Times a registration runs again after losing a race to insert the same study, cell or run (PostgreSQL)."""
def _lease_seconds(default: float = 300.0) -> float:
    """``AUGSTUDY_LEASE_SECONDS`` if set (10 to 86,400 s; every launcher, job and ``status`` of a database must
    agree), else ``default``: a value outside that is said on stderr, once, and the default holds."""
    text = os.environ.get("AUGSTUDY_LEASE_SECONDS")
    if text is None:
        return default
    try:
        value = float(text)
        if not 10 <= value <= 86_400:
            raise ValueError
    except ValueError:
        print(f"augstudy: AUGSTUDY_LEASE_SECONDS={text!r} ignored: allowed are 10 to 86400 seconds; using {default:g}",
              file=sys.stderr)
        return default
    return value


LEASE_SECONDS = _lease_seconds()
"""How long a launcher's claim on a run holds without a heartbeat, in seconds (jobs renew it every
HEARTBEAT_SECONDS); ``AUGSTUDY_LEASE_SECONDS`` changes it (tests; clusters whose database is slow to reach)."""
HEARTBEAT_SECONDS = LEASE_SECONDS / 5
"""How often a running job renews its claim (its heartbeat), in seconds."""
STALLED_SECONDS = HEARTBEAT_SECONDS * 2.5
"""A running run whose last heartbeat is older than this, in seconds, is shown as stalled (``study status``);
once its lease lapses it is recovered as preempted."""
__all__ = ["RUN_STATUSES", "Store", "database_url", "default_url", "ENV_VAR"]


def default_url() -> str:
    """``$AUGSTUDY_DB`` if set, else the SQLite file ``study.db`` in the current directory (:func:`database_url`)."""
    return database_url(None)


URL_HINT = ("give a path to an SQLite file (study.db) or an SQLAlchemy URL (sqlite:///study.db, "
            "sqlite:////abs/study.db, postgresql+psycopg://user@host/db)")


def database_url(location: str | os.PathLike | None) -> str:
    """Where the results database is, by the one rule of every entry point (``--db``, ``$AUGSTUDY_DB``, the
    notebook API, :class:`Store`): None is ``$AUGSTUDY_DB``, else ``study.db``; a text with ``://`` is an
    SQLAlchemy URL; anything else is the path of an SQLite file. A relative SQLite path (bare or in a URL) is
    made absolute from the current folder here, so jobs started elsewhere open the same file. A bad form raises
    one :class:`DatabaseError` line naming it and the accepted forms."""
    if location is None and os.environ.get(ENV_VAR, "").strip():
        try:
            return _url_of(os.environ[ENV_VAR])
        except DatabaseError as e:
            raise DatabaseError(f"${ENV_VAR}: {e}") from None
    return _url_of("study.db" if location is None else location)


def _url_of(location: str | os.PathLike) -> str:
    text = os.fspath(location).strip()
    if not text:
        raise DatabaseError(f"the database location is empty; {URL_HINT}")
    if "://" not in text:
        if re.match(r"[A-Za-z][\w+.-]*:(?!\\)", text) and not Path(text).exists():
            raise DatabaseError(f"{text!r} is neither a database URL (no ://) nor an existing file; {URL_HINT}")
        path = Path(text).expanduser().resolve()
        if path.is_dir():
            raise DatabaseError(f"{text!r} is a folder, not a database file; {URL_HINT}")
        return f"sqlite:///{path}"
    try:
        parsed = make_url(text)
    except (ArgumentError, ValueError) as e:  # ValueError: a port that is not a number
        raise DatabaseError(f"{text!r} is not a database URL ({e}); {URL_HINT}") from None
    if parsed.get_backend_name() != "sqlite":
        return text
    if parsed.host or parsed.port or parsed.username:  # sqlite://study.db: the file's name was read as a host
        raise DatabaseError(f"{text!r}: an SQLite URL has no host; its file follows three slashes "
                            f"(sqlite:///{parsed.host or ''}{parsed.database or ''} relative, sqlite:////abs/study.db "
                            "absolute), or give the path itself")
    if parsed.database in (None, "", ":memory:") or parsed.database.startswith("file:"):
        return text
    database = Path(parsed.database).expanduser()
    if database.is_absolute() and str(database) == parsed.database:
        return text
    if database.resolve().is_dir():
        raise DatabaseError(f"{text!r} is a folder, not a database file; {URL_HINT}")
    return parsed.set(database=str(database.resolve())).render_as_string(hide_password=False)


def make_engine(url: str) -> Engine:
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        return create_engine(url, pool_pre_ping=True)
    if parsed.database and parsed.database != ":memory:":
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url, connect_args={"timeout": BUSY_TIMEOUT_MS / 1000})

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_conn, _record):
        cur = dbapi_conn.cursor()
        _switch_to_wal(cur)
        cur.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.close()

    return engine


def _switch_to_wal(cur) -> None:
    """Put a SQLite file in WAL mode. On a new file, connections that switch at the same moment hold a shared
    lock while each wants the exclusive one: SQLite answers "database is locked" at once, without waiting out
    the busy timeout (its deadlock rule), so the switch is retried with jitter for that long. A file already in
    WAL mode (every open but the first) needs no switch and so no lock."""
    deadline = time.monotonic() + BUSY_TIMEOUT_MS / 1000
    while True:
        try:
            if cur.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
                cur.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as e:
            if "locked" not in str(e).lower() or time.monotonic() > deadline:
                raise
            time.sleep(0.01 * (1 + random.random()))


# What to install for each database backend's default driver (pip extras of augstudy where there is one).
DRIVERS = {"postgresql": "pip install 'augstudy[postgres]' (psycopg)", "mysql": "pip install mysqlclient",
           "mariadb": "pip install mariadb"}


def _engine_or_error(url: str, parsed) -> Engine:
    """:func:`make_engine`, with a missing database driver said in one line (which package to install)."""
    try:
        return make_engine(url)
    except (NoSuchModuleError, ImportError) as e:
        backend = parsed.get_backend_name()
        hint = DRIVERS.get(backend, f"install the driver for {parsed.drivername}")
        raise DatabaseError(f"{url}: no driver for {parsed.drivername} ({e}); {hint}") from None


def damaged(url: str, error: BaseException) -> str:
    """The one line a damaged results database gets: which, what the driver says, and what to do."""
    said = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return (f"the results database {url} is damaged ({said}): restore it from a backup, or launch its grids against "
            "a new --db (each launch lands the run journals first, so finished runs are not run again)")


class Store:
    def __init__(self, url: str | None = None, *, migrate: bool = False):
        self.url = database_url(url or None)
        parsed = make_url(self.url)
        if (not migrate and parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:")
                and not Path(parsed.database).exists()):
            raise DatabaseError(f"no results database at {self.url}: run `study launch GRID` (or "
                                f"`study db upgrade --db {self.url}`) to create it")
        try:
            self.engine = _engine_or_error(self.url, parsed)
            self.applied: list[int] = []
            """Schema versions this open applied (``migrate=True``)."""
            if migrate:
                self.applied = migrations.upgrade(self.engine, self.url)
            else:
                migrations.check(self.engine, self.url)
        except OperationalError as e:
            raise DatabaseError(f"cannot open the results database {self.url}: {e.orig}") from None
        except SQLAlchemyDatabaseError as e:  # "file is not a database", "database disk image is malformed"
            raise DatabaseError(damaged(self.url, e.orig)) from None
        except OSError as e:  # e.g. the SQLite file's folder cannot be created
            raise DatabaseError(f"cannot open the results database {self.url}: {e}") from None
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def close(self) -> None:
        self.engine.dispose()

    @contextlib.contextmanager
    def session(self) -> Iterator[Session]:
        """One unit of work: commits on success, rolls back on any error. A database whose file is damaged is one
        line naming it and what to do, wherever it is read (its header may be whole, so that it opened)."""
        try:
            with self._sessions() as s, s.begin():
                yield s
        except (OperationalError, IntegrityError, DataError):
            raise  # locked, a lost race, a value out of range: the callers' (write) to handle
        except SQLAlchemyDatabaseError as e:
            raise DatabaseError(damaged(self.url, e.orig)) from None

    def ingest(self, records, attempts: int = 8):
        """Apply journal records ``[(where, record)]`` idempotently (see :mod:`study.store.ingest`)."""
        from study.store.ingest import ingest

        return ingest(self, records, attempts=attempts)

    def sync(self, run_root: str | Path):
        """Ingest every run journal under ``run_root``; returns :class:`study.store.ingest.IngestCounts`."""
        from study.store.ingest import sync

        return sync(self, run_root)

    def sync_journal(self, path: str | Path):
        """Ingest one run journal (its part not ingested yet)."""
        from study.store.ingest import sync_one

        return sync_one(self, Path(path)) if Path(path).exists() else None

    def write(self, fn: Callable[[Session], T], attempts: int = 8, races: int = 0) -> T:
        """Run ``fn`` in a transaction, retrying with jittered backoff while the database is locked.

        ``races``: times to run ``fn`` again when its transaction lost a race to insert the same key (an
        IntegrityError: on PostgreSQL two launchers registering one study both find it missing; the second
        attempt finds the first's rows). Where ``fn`` does not first look for what it inserts, a violated key
        is an error at once (``races=0``)."""
        delay = 0.05
        for i in range(attempts):
            try:
                with self.session() as s:
                    return fn(s)
            except IntegrityError as e:  # e.g. two writers inserting the same key at once
                if races > 0 and i < attempts - 1:
                    races -= 1
                    time.sleep(delay * (1 + random.random()))
                    continue
                raise DatabaseError(f"{self.url}: {e.orig}") from None
            except DataError as e:  # a value out of its column's range or width (PostgreSQL checks them)
                raise ValueRefusedError(f"the database {self.url} refused a value: "
                                        f"{str(e.orig).strip().splitlines()[0]}") from None
            except OperationalError as e:
                if "locked" not in str(e.orig).lower() and "busy" not in str(e.orig).lower():
                    raise DatabaseError(f"{self.url}: {e.orig}") from None
                if i == attempts - 1:
                    raise DatabaseError(f"{self.url} stayed locked through {attempts} tries") from None
                time.sleep(delay * (1 + random.random()))
                delay *= 2
        raise AssertionError("unreachable")

    # -- registering a grid -------------------------------------------------------------------------
    def register(self, grid) -> dict[str, int]:
        """Insert the grid's study, cells and runs that are missing; never touches existing rows.

        Returns counts ``{"runs": total, "new": inserted, "shared": joined}``: ``joined`` runs were
        registered by another study and now belong to this one too (they are trained once).
        """
        return self.register_rows(
            # the path whole: a retry reads the grid (and the profiles beside it) from whatever folder it runs in
            {"name": grid.name, "grid_path": str(Path(grid.path).resolve()), "grid_text": grid.text,
             "grid_hash": grid.text_hash},
            [{"key": c.key, "label": c.label, "params": c.params} for c in grid.cells],
            [{"run_id": r.run_id, "cell_key": r.cell_key, "task": r.config.task, "seed": r.config.seed,
              "config": r.config.to_dict(), "train_frames": r.config.train_frames} for r in grid.runs])

    def register_rows(self, study: Mapping[str, str], cells: Sequence[Mapping[str, Any]],
                      runs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
        """:meth:`register` from plain values (imported or loaded studies): study {name, grid_path, grid_text,
        grid_hash}, cells [{key, label, params}], runs [{run_id, cell_key, task, seed, config, train_frames}].
        Missing runs are inserted as pending; a run another study registered joins this study under its
        cell. A run id already there with another configuration is an error, and so is a study registered
        under the run identity before schema 4 (its runs would be held twice); nothing is written then."""

        self._check_names(study, runs)
        return self.write(lambda s: self._register_in(s, study, cells, runs), races=REGISTER_RACES)

    def register_and_ingest(self, study: Mapping[str, str], cells: Sequence[Mapping[str, Any]],
                            runs: Sequence[Mapping[str, Any]], records):
        """:meth:`register_rows` and :meth:`ingest` in one transaction (``study db load``, imports): a refused
        record leaves nothing of the study behind. Returns the ingest's counts."""
        from study.store.ingest import apply_records

        self._check_names(study, runs)

        def work(s: Session):
            self._register_in(s, study, cells, runs)
            return apply_records(s, records)

        return self.write(work, races=REGISTER_RACES)

    @staticmethod
    def _check_names(study: Mapping[str, str], runs: Sequence[Mapping[str, Any]]) -> None:
        names.check_study_name(study["name"], "study")
        for r in runs:
            names.check_run_id(r["run_id"], f"study {study['name']}")

    def _register_in(self, s: Session, study: Mapping[str, str], cells: Sequence[Mapping[str, Any]],
                     runs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
        row = s.scalar(select(StudyRow).where(StudyRow.name == study["name"]))
        if row is None:
            row = StudyRow(**study, created_at=utcnow())
            s.add(row)
            s.flush()
        known = {c.key: c for c in s.scalars(select(CellRow).where(CellRow.study_id == row.id))}
        for cell in cells:
            if cell["key"] not in known:
                known[cell["key"]] = CellRow(study_id=row.id, key=cell["key"], label=cell["label"],
                                             params=json.dumps(cell["params"], sort_keys=True))
                s.add(known[cell["key"]])
        s.flush()
        configs = {r["run_id"]: json.dumps(r["config"], sort_keys=True) for r in runs}
        existing: dict[str, str] = {}
        for chunk in _chunks(list(configs), 500):
            existing.update(s.execute(select(RunRow.id, RunRow.config).where(RunRow.id.in_(chunk))).all())
        differing = sorted(rid for rid, text in existing.items() if text != configs[rid])
        if differing:
            raise DatabaseError(f"{self.url}: run {differing[0]} is already there with another configuration "
                                f"({len(differing)} such runs); a run id names one configuration")
        members = set(s.scalars(select(StudyRunRow.run_id).where(StudyRunRow.study_id == row.id)))
        _refuse_old_identity(s, self.url, study["name"], members - set(configs), set(configs.values()))
        new = [RunRow(id=r["run_id"], study_id=row.id, cell_id=known[r["cell_key"]].id, task=r["task"],
                      seed=r["seed"], config=configs[r["run_id"]], train_frames=r["train_frames"],
                      status="pending", attempt=0, frames_done=0, created_at=utcnow())
               for r in runs if r["run_id"] not in existing]
        s.add_all(new)
        s.flush()
        joined = [StudyRunRow(study_id=row.id, run_id=r["run_id"], cell_id=known[r["cell_key"]].id)
                  for r in runs if r["run_id"] not in members]
        s.add_all(joined)
        return {"runs": len(configs), "new": len(new), "shared": len(joined) - len(new)}

    # -- a run's life ---------------------------------------------------------------------------------
    def run_states(self, run_ids: Sequence[str]) -> dict[str, dict[str, Any]]:
        """``{run_id: {status, host, pid, attempt, job_id, run_dir, log_path, leased, claimed}}`` for the given
        runs; ``leased``: the token of the launcher whose claim on the run holds now, else None; ``claimed``:
        whether a launcher claimed the run and has not released it (its lease may have lapsed)."""
        out: dict[str, dict[str, Any]] = {}
        now = utcnow()
        with self.session() as s:
            for chunk in _chunks(list(run_ids), 500):
                rows = s.execute(select(RunRow.id, RunRow.status, RunRow.host, RunRow.pid, RunRow.attempt,
                                        RunRow.job_id, RunRow.run_dir, RunRow.log_path, RunRow.lease_owner,
                                        RunRow.lease_until)
                                 .where(RunRow.id.in_(chunk)))
                for rid, status, host, pid, attempt, job_id, run_dir, log_path, owner, until in rows:
                    out[rid] = {"status": status, "host": host, "pid": pid, "attempt": attempt, "job_id": job_id,
                                "run_dir": run_dir, "log_path": log_path,
                                "leased": owner if until is not None and until > now else None,
                                "claimed": owner is not None}
        return out

    # -- claims: a run executes once however many launchers ask for it --------------------------------
    def claim(self, run_ids: Sequence[str], owner: str, seconds: float = LEASE_SECONDS) -> list[str]:
        """Claim the unfinished runs of ``run_ids`` that no other launcher's lease holds, for ``seconds``;
        return those claimed. Each claim is one conditional UPDATE: of launchers racing for a run, one wins."""

        def work(s: Session) -> list[str]:
            now, got = utcnow(), []
            for rid in run_ids:
                result = s.execute(update(RunRow).where(
                    RunRow.id == rid, RunRow.status != "done",
                    or_(RunRow.lease_owner.is_(None), RunRow.lease_owner == owner, RunRow.lease_until.is_(None),
                        RunRow.lease_until <= now))
                    .values(lease_owner=owner, lease_until=now + dt.timedelta(seconds=seconds)))
                if result.rowcount:
                    got.append(rid)
            return got

        return self.write(work)

    def renew_leases(self, owner: str, seconds: float = LEASE_SECONDS, run_id: str | None = None) -> bool:
        """The heartbeat: extend every unfinished claim of ``owner`` by ``seconds`` from now. Returns whether
        ``owner`` still holds ``run_id`` (the job's own run; True when None): False once another launcher
        took it (this one's lease lapsed), and the job must stop."""

        def work(s: Session) -> bool:
            s.execute(update(RunRow).where(RunRow.lease_owner == owner, RunRow.status != "done")
                      .values(lease_until=utcnow() + dt.timedelta(seconds=seconds)))
            return run_id is None or s.scalar(select(RunRow.lease_owner).where(RunRow.id == run_id)) == owner

        return self.write(work)

    def release(self, owner: str, run_ids: Sequence[str] | None = None) -> None:
        """Drop ``owner``'s claims (on ``run_ids``, or all)."""

        def work(s: Session) -> None:
            q = update(RunRow).where(RunRow.lease_owner == owner)
            for chunk in _chunks(list(run_ids), 500) if run_ids is not None else [None]:
                s.execute((q if chunk is None else q.where(RunRow.id.in_(chunk)))
                          .values(lease_owner=None, lease_until=None))

        self.write(work)

    def run_config(self, run_id: str) -> dict[str, Any]:
        with self.session() as s:
            text = s.scalar(select(RunRow.config).where(RunRow.id == run_id))
        if text is None:
            raise DatabaseError(f"{self.url}: no run {run_id!r}")
        return json.loads(text)

    def run_error(self, run_id: str) -> str | None:
        with self.session() as s:
            return s.scalar(select(RunRow.error).where(RunRow.id == run_id))

    def start_run(self, run_id: str, *, host: str, pid: int, device: str, job_id: str | None,
                  code_version: str, run_dir: str | None, log_path: str | None,
                  runtime: dict | None = None) -> int:
        """Mark a run running as a new attempt; return the attempt number."""

        def work(s: Session) -> int:
            run = s.get(RunRow, run_id)
            if run is None:
                raise DatabaseError(f"{self.url}: no run {run_id!r}")
            if run.status == "done":
                raise DatabaseError(f"run {run_id} is already done; refusing to run it again")
            run.attempt += 1
            run.status, run.host, run.pid, run.device, run.job_id = "running", host, pid, device, job_id
            run.code_version, run.run_dir, run.log_path = code_version, run_dir, log_path
            run.runtime = None if runtime is None else json.dumps(runtime, sort_keys=True)
            run.started_at, run.finished_at, run.error, run.frames_done = utcnow(), None, None, 0
            run.resumed_at, run.claim = None, None
            return run.attempt

        return self.write(work)

    def set_submitted(self, job_ids: Mapping[str, str], run_dirs: Mapping[str, str] | None = None,
                      log_paths: Mapping[str, str] | None = None) -> None:
        """Runs handed to the scheduler: each one's job id (``{run_id: job_id}``), directory and job log
        (``{run_id: path}``: a job that dies before its run's first record is known by it); a failed or
        preempted one is pending again, without the error its last attempt ended with (its journal keeps it),
        until its job starts it."""

        def work(s: Session) -> None:
            for rid, jid in job_ids.items():
                values: dict[str, Any] = {"job_id": jid}
                if run_dirs and rid in run_dirs:
                    values["run_dir"] = str(run_dirs[rid])
                if log_paths and rid in log_paths:
                    values["log_path"] = str(log_paths[rid])
                s.execute(update(RunRow).where(RunRow.id == rid).values(**values))
                s.execute(update(RunRow).where(RunRow.id == rid, RunRow.status.in_(("failed", "preempted")))
                          .values(status="pending", error=None))

        self.write(work)

    def mark(self, run_ids: Iterable[str], status: str, error: str | None = None) -> None:
        """Set the status of runs that are not done (e.g. preempted after their process died)."""
        ids = list(run_ids)

        def work(s: Session) -> None:
            for chunk in _chunks(ids, 500):
                s.execute(update(RunRow).where(RunRow.id.in_(chunk), RunRow.status != "done")
                          .values(status=status, error=error))

        self.write(work)

    # -- reading --------------------------------------------------------------------------------------
    def checkpoints(self, run_id: str, attempt: int | None = None) -> pd.DataFrame:
        """Checkpoints of a run (its current attempt unless ``attempt`` is given), oldest first.
        Columns: run_id, attempt, frame, step, path, created_at, kind (resume or policy), bytes, deleted_at."""
        columns = ["run_id", "attempt", "frame", "step", "path", "created_at", "kind", "bytes", "deleted_at"]
        with self.session() as s:
            if attempt is None:
                attempt = s.scalar(select(RunRow.attempt).where(RunRow.id == run_id))
            rows = s.execute(select(*(getattr(CheckpointRow, c) for c in columns))
                             .where(CheckpointRow.run_id == run_id, CheckpointRow.attempt == attempt)
                             .order_by(CheckpointRow.frame)).all()
        return pd.DataFrame(rows, columns=columns)

    def undeleted_checkpoints(self, run_ids: Sequence[str]) -> dict[str, set[str]]:
        """``{run_id: kinds}``: the checkpoint kinds of each run with a row whose file is not recorded deleted."""
        out: dict[str, set[str]] = {}
        with self.session() as s:
            for chunk in _chunks(list(run_ids), 500):
                for rid, kind in s.execute(select(CheckpointRow.run_id, CheckpointRow.kind).distinct()
                                           .where(CheckpointRow.run_id.in_(chunk), CheckpointRow.deleted_at.is_(None))):
                    out.setdefault(rid, set()).add(kind)
        return out

    # One reader per kind of data: these are the read layer's (study.store.reading), for callers holding a Store.
    def probes_frame(self, study: str | None = None) -> pd.DataFrame:
        """See :func:`study.store.reading.probes`."""
        return reading.probes(self, study)

    def study_grid(self, study: str) -> tuple[str, str]:
        """``(grid path, grid text)`` of ``study`` as it was registered."""
        with self.session() as s:
            row = s.execute(select(StudyRow.grid_path, StudyRow.grid_text).where(StudyRow.name == study)).first()
        if row is None:
            raise DatabaseError(f"{self.url}: no study {study!r}; studies: {', '.join(self.studies()) or '(none)'}")
        return row[0] or "", row[1] or ""

    def studies(self) -> list[str]:
        with self.session() as s:
            return list(s.scalars(select(StudyRow.name).order_by(StudyRow.name)))

    def status_counts(self, study: str | None = None) -> pd.DataFrame:
        """See :func:`study.store.reading.status_counts`."""
        return reading.status_counts(self, study)

    def run_frames(self, study: str | None = None) -> pd.DataFrame:
        """See :func:`study.store.reading.run_frames`."""
        return reading.run_frames(self, study)

    def run_ids(self, study: str | None = None, status: str | None = None) -> list[str]:
        """See :func:`study.store.reading.run_ids`."""
        return reading.run_ids(self, study, status)

    def latest_evaluations(self, run_ids: Sequence[str]) -> pd.DataFrame:
        """See :func:`study.store.reading.latest_evaluations`."""
        return reading.latest_evaluations(self, run_ids)

    def open_runs(self, study: str | None = None, limit: int | None = None, done: bool = False) -> pd.DataFrame:
        """See :func:`study.store.reading.open_runs`."""
        return reading.open_runs(self, study, limit, done)

    def short_ids(self) -> int:
        """See :func:`study.store.reading.short_ids`."""
        return reading.short_ids(self)

    def runs_frame(self, study: str | None = None) -> pd.DataFrame:
        """See :func:`study.store.reading.runs`."""
        return reading.runs(self, study)

    def run_studies(self, run_ids: Sequence[str]) -> pd.DataFrame:
        """See :func:`study.store.reading.run_studies`."""
        return reading.run_studies(self, run_ids)

    def episodes_frame(self, study: str | None = None) -> pd.DataFrame:
        """See :func:`study.store.reading.episodes`."""
        return reading.episodes(self, study)

    def row_counts(self) -> dict[str, int]:
        """Rows per table."""
        with self.session() as s:
            return {model.__tablename__: s.scalar(select(func.count()).select_from(model)) for model in TABLES}

    def study_row_counts(self) -> pd.DataFrame:
        """Rows per study of each per-run table (every attempt; a run shared by studies counts in each).
        Columns: study, runs, and one per result table."""
        with self.session() as s:
            frame = pd.DataFrame(s.execute(select(StudyRow.name, func.count(StudyRunRow.run_id))
                                           .join(StudyRunRow, StudyRunRow.study_id == StudyRow.id, isouter=True)
                                           .group_by(StudyRow.name)).all(), columns=["study", "runs"])
            for model in RESULT_TABLES:
                counts = dict(s.execute(select(StudyRow.name, func.count(model.id))
                                        .join(StudyRunRow, StudyRunRow.study_id == StudyRow.id)
                                        .join(model, model.run_id == StudyRunRow.run_id)
                                        .group_by(StudyRow.name)).all())
                frame[model.__tablename__] = [int(counts.get(n, 0)) for n in frame.study]
        return frame.sort_values("study").reset_index(drop=True)

    @functools.cached_property
    def database_id(self) -> str:
        """This database's id (random, fixed when it was created): runs write it into their journals, and
        ``study sync`` leaves alone a journal written for another database."""
        with self.session() as s:
            row = s.get(DatabaseInfoRow, "database_id")
        if row is None:
            raise DatabaseError(f"{self.url}: no database_id in database_info: run study db upgrade --db {self.url}")
        return row.value

    def schema_version(self) -> int | None:
        with self.engine.connect() as conn:
            return migrations.current_version(conn)


def _refuse_old_identity(s: Session, url: str, study: str, others: set[str], configs: set[str]) -> None:
    """Raise if runs of ``study`` that this registration does not name (``others``) have one of its
    ``configs``: the study was registered when a run id hashed the study name too (before schema 4)."""
    same = 0
    for chunk in _chunks(sorted(others), 500):
        same += sum(text in configs for text in s.scalars(select(RunRow.config).where(RunRow.id.in_(chunk))))
    if same:
        raise DatabaseError(f"{url}: study {study!r} holds {same} runs registered under the older run identity "
                            "(before schema 4 a run id hashed the study name); finish or export it with the "
                            "augstudy version that registered it, or register this grid under a new study name")


RESULT_TABLES = (EvalEpisodeRow, TrainMetricRow, AugScheduleRow, ProbeResultRow, CheckpointRow)
TABLES = (StudyRow, CellRow, RunRow, StudyRunRow, *RESULT_TABLES, JournalProgressRow)


def _chunks(items: list[T], size: int) -> Iterator[list[T]]:
    for i in range(0, len(items), size):
        yield items[i:i + size]
