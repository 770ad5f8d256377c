"""Where the results database is and how it is opened: the URL rule, the engine (SQLite's pragmas), and
:class:`Database`, an open database's sessions and retried writes, which every part of :class:`study.store.Store`
builds on.

One session scope commits or rolls back; writes retry with backoff while SQLite is locked.
Jobs open the store with ``migrate=False`` and refuse a database of another schema version:
migrations run from the launcher or ``study db upgrade`` (serialised by a lock), never from jobs.
"""

from __future__ import annotations

import contextlib
import functools
import os
import random
import re
import sqlite3
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from sqlalchemy import create_engine, event
from sqlalchemy.engine import URL, Engine, make_url
from sqlalchemy.exc import ArgumentError, DataError, IntegrityError, NoSuchModuleError, OperationalError
from sqlalchemy.exc import DatabaseError as SQLAlchemyDatabaseError
from sqlalchemy.orm import Session, sessionmaker

from study.errors import DatabaseError, NoDatabaseError, ValueRefusedError
from study.store import migrations
from study.store.models import DatabaseInfoRow

T = TypeVar("T")
ENV_VAR = "AUGSTUDY_DB"
BUSY_TIMEOUT_MS = 30_000
URL_HINT = ("give a path to an SQLite file (study.db) or an SQLAlchemy URL (sqlite:///study.db, "
            "sqlite:////abs/study.db, postgresql+psycopg://user@host/db)")
# What to install for each database backend's default driver (pip extras of augstudy where there is one).
DRIVERS = {"postgresql": "pip install 'augstudy[postgres]' (psycopg)", "mysql": "pip install mysqlclient",
           "mariadb": "pip install mariadb"}


def default_url() -> str:
    """``$AUGSTUDY_DB`` if set, else the SQLite file ``study.db`` in the current directory (:func:`database_url`)."""
    return database_url(None)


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
    return _sqlite_path_url(text) if "://" not in text else _url_text(text)


def _sqlite_path_url(text: str) -> str:
    """The URL of the SQLite file at path ``text`` (made absolute)."""
    if re.match(r"[A-Za-z][\w+.-]*:(?!\\)", text) and not Path(text).exists():
        raise DatabaseError(f"{text!r} is neither a database URL (no ://) nor an existing file; {URL_HINT}")
    path = Path(text).expanduser().resolve()
    if path.is_dir():
        raise DatabaseError(f"{text!r} is a folder, not a database file; {URL_HINT}")
    return f"sqlite:///{path}"


def _url_text(text: str) -> str:
    """SQLAlchemy URL ``text`` checked, an SQLite file's path in it made absolute."""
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
    return _absolute_sqlite(text, parsed)


def _absolute_sqlite(text: str, parsed: URL) -> str:
    if parsed.database in (None, "", ":memory:") or parsed.database.startswith("file:"):
        return text
    database = Path(parsed.database).expanduser()
    if database.is_absolute() and str(database) == parsed.database:
        return text
    if database.resolve().is_dir():
        raise DatabaseError(f"{text!r} is a folder, not a database file; {URL_HINT}")
    return parsed.set(database=str(database.resolve())).render_as_string(hide_password=False)


def chunks(items: list[T], size: int) -> Iterator[list[T]]:
    """``items`` in lists of ``size`` (the bound parameters of one ``IN``)."""
    for i in range(0, len(items), size):
        yield items[i:i + size]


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


def _engine_or_error(url: str, parsed: URL) -> Engine:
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


def _locked(error: OperationalError) -> bool:
    return "locked" in str(error.orig).lower() or "busy" in str(error.orig).lower()


class Database:
    """An open results database: its URL, engine, sessions and retried writes (the ground every part of
    :class:`study.store.Store` stands on)."""

    def __init__(self, url: str | None = None, *, migrate: bool = False):
        self.url = database_url(url or None)
        parsed = make_url(self.url)
        if (not migrate and parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:")
                and not Path(parsed.database).exists()):
            raise NoDatabaseError(f"no results database at {self.url}: run `study launch GRID` (or "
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
                if not _locked(e):
                    raise DatabaseError(f"{self.url}: {e.orig}") from None
                if i == attempts - 1:
                    raise DatabaseError(f"{self.url} stayed locked through {attempts} tries") from None
                time.sleep(delay * (1 + random.random()))
                delay *= 2
        raise AssertionError("unreachable")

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
