"""Schema migrations: the ladder builds what the models describe, old databases upgrade, newer ones are refused."""

from __future__ import annotations

import math
import multiprocessing
import shutil
import sqlite3
from pathlib import Path

import pytest
from sqlalchemy import create_engine, inspect, text

from study.errors import SchemaVersionError
from study.journal import records
from study.store import Store, reading
from study.store.migrations import VIEWS
from study.store.models import SCHEMA_VERSION, Base

FIXTURE_V1 = Path(__file__).resolve().parents[2] / "fixtures" / "schema_v1.db"


def _schema(url: str) -> dict:
    insp = inspect(create_engine(url))
    out = {}
    for table in insp.get_table_names():
        out[table] = {
            "columns": {c["name"]: (str(c["type"]), c["nullable"]) for c in insp.get_columns(table)},
            "unique": sorted((u["name"], tuple(u["column_names"])) for u in insp.get_unique_constraints(table)),
            "indexes": sorted((i["name"], tuple(i["column_names"])) for i in insp.get_indexes(table)),
            "fks": sorted((f["name"], tuple(f["constrained_columns"]), f["referred_table"])
                          for f in insp.get_foreign_keys(table)),
            "checks": sorted(c["name"] for c in insp.get_check_constraints(table)),
        }
    return out


def _open_migrating(url: str, barrier, results) -> None:
    barrier.wait()  # every process opens the new database at the same moment
    try:
        store = Store(url, migrate=True)
        results.put(("ok", store.applied))
        store.close()
    except Exception as e:  # noqa: BLE001 - the parent reports it
        results.put(("error", repr(e)))


def assert_concurrent_opens_migrate_once(url: str, processes: int = 3) -> None:
    """Open ``url`` with ``migrate=True`` from several processes at once: none fails, and each migration
    is applied once, by whichever holds the lock."""
    ctx = multiprocessing.get_context("spawn")
    barrier, results = ctx.Barrier(processes), ctx.Queue()
    workers = [ctx.Process(target=_open_migrating, args=(url, barrier, results)) for _ in range(processes)]
    for w in workers:
        w.start()
    outcomes = [results.get(timeout=120) for _ in workers]
    for w in workers:
        w.join(timeout=60)
    assert all(kind == "ok" for kind, _ in outcomes), outcomes
    assert sorted(v for _, applied in outcomes for v in applied) == list(range(1, SCHEMA_VERSION + 1))


def test_concurrent_first_opens_migrate_once(tmp_path):
    # launchers started together on a new database (three rounds: the race does not always bite)
    for i in range(3):
        assert_concurrent_opens_migrate_once(f"sqlite:///{tmp_path / f'race{i}.db'}")


def test_ladder_builds_the_models(tmp_path):
    Store(f"sqlite:///{tmp_path / 'ladder.db'}", migrate=True).close()
    models_url = f"sqlite:///{tmp_path / 'models.db'}"
    Base.metadata.create_all(create_engine(models_url))
    ladder, models = _schema(f"sqlite:///{tmp_path / 'ladder.db'}"), _schema(models_url)
    assert ladder.keys() == models.keys()
    for table in models:
        for part in ("columns", "unique", "indexes", "fks", "checks"):
            assert ladder[table][part] == models[table][part], (table, part)


def test_v1_fixture_upgrades_and_keeps_its_rows(tmp_path):
    db = tmp_path / "v1.db"
    shutil.copy(FIXTURE_V1, db)
    before = sqlite3.connect(db)
    tables = ("studies", "cells", "runs", "eval_episodes", "train_metrics", "aug_schedule")
    columns = {t: ", ".join(f'"{r[1]}"' for r in before.execute(f"PRAGMA table_info({t})")) for t in tables}
    rows_before = {t: before.execute(f"SELECT {columns[t]} FROM {t} ORDER BY 1").fetchall() for t in tables}
    before.close()
    url = f"sqlite:///{db}"
    with pytest.raises(SchemaVersionError, match="study db upgrade"):
        Store(url)  # jobs never migrate: they say what to run
    store = Store(url, migrate=True)
    assert store.schema_version() == SCHEMA_VERSION
    after = sqlite3.connect(db)
    for table, rows in rows_before.items():
        assert after.execute(f"SELECT {columns[table]} FROM {table} ORDER BY 1").fetchall() == rows, table
    assert after.execute("SELECT COUNT(*) FROM runs WHERE runtime IS NOT NULL").fetchone() == (0,)  # v3: unknown
    # v4: each run belongs to the study that registered it, under its cell
    assert after.execute("SELECT COUNT(*) FROM study_runs m JOIN runs r ON r.id = m.run_id "
                         "AND r.study_id = m.study_id AND r.cell_id = m.cell_id").fetchone() == (4,)
    assert after.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    views = {r[0] for r in after.execute("SELECT name FROM sqlite_master WHERE type = 'view'")}
    assert views == set(VIEWS)
    assert "runtime" in [d[0] for d in after.execute("SELECT * FROM v_runs").description]
    curve = after.execute("SELECT frame, mean_return, episodes FROM v_curves ORDER BY frame").fetchall()
    assert curve == [(0, 11.0, 2), (2000, None, 2)]  # NaN episode -> NULL mean, not the mean of the rest
    after.close()
    episodes = reading.episodes(store, "micro")
    assert len(episodes) == 4 and math.isnan(episodes["return"].iloc[-1])
    runs = reading.runs(store, "micro")
    assert sorted(runs.status) == ["done", "failed", "pending", "pending"]
    store.write(lambda s: None)
    store.ingest([("test", records.checkpoint(runs.run_id[runs.status == "done"].iloc[0], 1, 2000, 1000,
                                              "/x/ckpt.pt"))])
    assert store.row_counts()["checkpoints"] == 1


def test_newer_database_is_refused(tmp_path):
    url = f"sqlite:///{tmp_path / 'new.db'}"
    Store(url, migrate=True).close()
    with create_engine(url).begin() as conn:
        conn.execute(text("INSERT INTO schema_version (version, description, applied_at) "
                          "VALUES (:v, 'from the future', CURRENT_TIMESTAMP)"), {"v": SCHEMA_VERSION + 1})
    for migrate in (False, True):
        with pytest.raises(SchemaVersionError, match=f"schema version {SCHEMA_VERSION + 1}, newer"):
            Store(url, migrate=migrate)


def test_foreign_database_is_refused(tmp_path):
    db = tmp_path / "other.db"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE something (x INTEGER)")
    conn.close()
    with pytest.raises(SchemaVersionError, match="not an augstudy database"):
        Store(f"sqlite:///{db}", migrate=True)


def test_db_upgrade_and_info_commands(tmp_path):
    from click.testing import CliRunner

    from study.cli import cli, register_commands

    register_commands()
    db = tmp_path / "v1.db"
    shutil.copy(FIXTURE_V1, db)
    url = f"sqlite:///{db}"
    old = CliRunner().invoke(cli, ["db", "info", "--db", url])
    assert "schema version: 1" in old.output and isinstance(old.exception, SchemaVersionError)
    out = CliRunner().invoke(cli, ["db", "upgrade", "--db", url], catch_exceptions=False).output
    applied = ", ".join(str(v) for v in range(2, SCHEMA_VERSION + 1))
    assert f"schema version {SCHEMA_VERSION} (applied {applied})" in out
    assert "(already current)" in CliRunner().invoke(cli, ["db", "upgrade", "--db", url]).output
    info = CliRunner().invoke(cli, ["db", "info", "--db", url], catch_exceptions=False).output
    assert f"schema version: {SCHEMA_VERSION}" in info and "eval_episodes      4" in info
    assert info.splitlines()[-1].split()[:3] == ["micro", "4", "4"]


RUN_CHILDREN = ("eval_episodes", "train_metrics", "aug_schedule", "probe_results", "checkpoints", "study_runs")
"""The tables whose foreign keys name runs (schema 7)."""


def previous_schema_db(url: str, runs: int = 3, evaluations: int = 2, episodes: int = 2) -> None:
    """A database as schema 7's ladder made it (the released migrations up to 7, each in its own transaction as
    upgrade applies them), holding one study of ``runs`` runs (the last pending, the others
    done) with a row in every table that names runs: ``evaluations`` x ``episodes`` evaluation episodes each."""
    from study.store.migrations import MIGRATIONS

    engine = create_engine(url)
    for m in MIGRATIONS[:7]:
        with engine.begin() as conn:
            m.upgrade(conn)
            conn.execute(text("INSERT INTO schema_version VALUES (:v, :d, CURRENT_TIMESTAMP)"),
                         {"v": m.version, "d": m.description})
    ids = [f"{i:016x}" for i in range(runs)]
    status = ["done"] * (runs - 1) + ["pending"]
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO studies VALUES (1, 'old', 'old.yaml', 'study: old', 'h', CURRENT_TIMESTAMP)"))
        conn.execute(text("INSERT INTO cells VALUES (1, 1, 'c', 'augmentation=none', '{}')"))
        conn.execute(text("INSERT INTO runs (id, study_id, cell_id, task, seed, config, train_frames, status, "
                          "attempt, created_at, frames_done, claim) VALUES (:id, 1, 1, 'walker_walk', :seed, '{}', "
                          "2000, :status, 1, CURRENT_TIMESTAMP, 2000, 'tok')"),
                     [{"id": rid, "seed": n, "status": s} for n, (rid, s) in enumerate(zip(ids, status, strict=True))])
        conn.execute(text("INSERT INTO study_runs VALUES (1, :id, 1)"), [{"id": rid} for rid in ids])
        conn.execute(text('INSERT INTO eval_episodes (run_id, attempt, frame, episode, "return", length) '
                          "VALUES (:id, 1, :f, :e, :r, 500)"),
                     [{"id": rid, "f": f * 1000, "e": e, "r": n + f + e / 4} for n, rid in enumerate(ids)
                      for f in range(evaluations) for e in range(episodes)])
        conn.execute(text("INSERT INTO train_metrics (run_id, attempt, frame, name, value) "
                          "VALUES (:id, 1, 1000, 'loss', 0.5)"), [{"id": rid} for rid in ids])
        conn.execute(text("INSERT INTO aug_schedule (run_id, attempt, step, op) VALUES (:id, 1, 0, 'none')"),
                     [{"id": rid} for rid in ids])
        conn.execute(text("INSERT INTO probe_results (run_id, attempt, frame, op, op_spec, strength, episode, "
                          '"return", created_at) VALUES (:id, 1, 2000, \'none\', \'{}\', 0, 0, 1.5, '
                          "CURRENT_TIMESTAMP)"), [{"id": rid} for rid in ids])
        conn.execute(text("INSERT INTO checkpoints (run_id, attempt, frame, step, path, created_at, kind) "
                          "VALUES (:id, 1, 2000, 1000, '/x/p.pt', CURRENT_TIMESTAMP, 'policy')"),
                     [{"id": rid} for rid in ids])
    engine.dispose()


def _contents(url: str, schema: dict) -> dict:
    """Every row of every table of ``schema`` (:func:`_schema`), its columns only, but schema_version's."""
    engine = create_engine(url)
    out = {}
    with engine.connect() as conn:
        for table, part in schema.items():
            if table != "schema_version":
                columns = ", ".join(f'"{c}"' for c in part["columns"])
                out[table] = sorted(map(tuple, conn.execute(text(f"SELECT {columns} FROM {table}")).all()), key=repr)
    engine.dispose()
    return out


def assert_skipped_status_upgrade(url: str) -> None:
    """The previous schema's database upgrades to one whose runs may be skipped, keeping every row, index, named
    constraint and foreign key (those that name runs still cascade), on SQLite or PostgreSQL."""
    previous_schema_db(url)
    before_schema = _schema(url)
    before = _contents(url, before_schema)
    store = Store(url, migrate=True)
    assert store.applied == list(range(8, SCHEMA_VERSION + 1))
    after_schema, after = _schema(url), _contents(url, before_schema)
    assert before_schema.keys() == after_schema.keys()
    for table in before_schema:
        for part in ("unique", "indexes", "fks", "checks"):
            assert after_schema[table][part] == before_schema[table][part], (table, part)
    assert "skip_reason" in set(after_schema["runs"]["columns"]) - set(before_schema["runs"]["columns"])
    assert after == before  # every row of every table, runs included, as it was
    assert reading.runs(store, "old").skip_reason.isna().all()
    pending = f"{2:016x}"  # the pending run
    store.write(lambda s: s.execute(text("UPDATE runs SET status = 'skipped', skip_reason = 'why' WHERE id = :id"),
                                    {"id": pending}))
    assert reading.runs(store, "old").set_index("run_id").loc[pending, "status"] == "skipped"
    with pytest.raises(Exception, match="(?i)check"):
        store.write(lambda s: s.execute(text("UPDATE runs SET status = 'lost' WHERE id = :id"), {"id": pending}))
    with store.engine.connect() as conn:
        assert conn.execute(text("SELECT skip_reason FROM v_runs WHERE run_id = :id"), {"id": pending}).scalar() == "why"
    store.write(lambda s: s.execute(text("DELETE FROM runs WHERE id = :id"), {"id": f"{0:016x}"}))
    counts = store.row_counts()
    assert [counts[t] for t in RUN_CHILDREN] == [8, 2, 2, 2, 2, 2]  # the run's rows went with it: keys still act
    store.close()


def test_previous_schema_upgrades_to_skipped_runs_keeping_everything(tmp_path):
    url = f"sqlite:///{tmp_path / 'v7.db'}"
    assert_skipped_status_upgrade(url)
    conn = sqlite3.connect(tmp_path / "v7.db")
    assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert conn.execute("SELECT COUNT(*) FROM sqlite_master WHERE name = 'runs_rebuilt'").fetchone() == (0,)
    conn.close()
