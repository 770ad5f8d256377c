import math
import sqlite3

import pytest

from study.errors import SchemaVersionError
from study.grid import parse_grid
from study.store import Store
from study.store.models import SCHEMA_VERSION, Base
from tests.study.test_grid import MICRO


@pytest.fixture
def store(tmp_path):
    s = Store(f"sqlite:///{tmp_path / 'r.db'}", migrate=True)
    yield s
    s.close()


def test_register_is_idempotent(store):
    grid = parse_grid(MICRO, "micro.yaml")
    assert store.register(grid) == {"runs": 4, "new": 4}
    before = store.runs_frame("micro")
    assert store.register(grid) == {"runs": 4, "new": 0}
    assert store.runs_frame("micro").equals(before)
    assert store.row_counts()["runs"] == 4


def test_a_run_life_and_attempts(store):
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    kw = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", run_dir=None, log_path=None)
    first = store.start_run(rid, **kw)
    store.record_evaluation(rid, first, 0, [10.0, math.nan], [500, 500])
    store.fail_run(rid, first, "boom", status="preempted")
    second = store.start_run(rid, **kw)
    assert second == first + 1
    store.record_evaluation(rid, second, 0, [11.0, 12.0], [500, 500])
    store.finish_run(rid, second, frames=2000, wall_seconds=1.0)
    eps = store.episodes_frame("micro")
    assert eps["return"].tolist() == [11.0, 12.0]  # the current attempt only
    assert store.row_counts()["eval_episodes"] == 4  # the earlier attempt's rows are kept
    with pytest.raises(Exception, match="already done"):
        store.start_run(rid, **kw)


def test_nan_is_kept(store):
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    a = store.start_run(rid, host="h", pid=1, device="cpu", job_id=None, code_version="v", run_dir=None,
                        log_path=None)
    store.record_evaluation(rid, a, 0, [math.nan], [3])
    assert math.isnan(store.episodes_frame()["return"].iloc[0])


def test_status_check_constraint(store, tmp_path):
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    con = sqlite3.connect(tmp_path / "r.db")
    with pytest.raises(sqlite3.IntegrityError, match="ck_runs_status"):
        con.execute("UPDATE runs SET status = 'finished'")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_migrations_equal_the_models(store):
    from sqlalchemy import inspect

    insp = inspect(store.engine)
    for table in Base.metadata.sorted_tables:
        assert {c["name"] for c in insp.get_columns(table.name)} == {c.name for c in table.columns}, table.name


def test_version_mismatch_is_refused(tmp_path):
    url = f"sqlite:///{tmp_path / 'v.db'}"
    Store(url, migrate=True).close()
    con = sqlite3.connect(tmp_path / "v.db")
    con.execute("INSERT INTO schema_version VALUES (?, 'future', '2030-01-01')", (SCHEMA_VERSION + 1,))
    con.commit()
    with pytest.raises(SchemaVersionError, match="newer"):
        Store(url)


def test_empty_database_needs_upgrade(tmp_path):
    sqlite3.connect(tmp_path / "empty.db").close()
    with pytest.raises(SchemaVersionError, match="study db upgrade"):
        Store(f"sqlite:///{tmp_path / 'empty.db'}")


def test_a_missing_database_is_not_created(tmp_path):
    from study.errors import DatabaseError

    with pytest.raises(DatabaseError, match="no results database"):
        Store(f"sqlite:///{tmp_path / 'missing.db'}")
    assert not (tmp_path / "missing.db").exists()
