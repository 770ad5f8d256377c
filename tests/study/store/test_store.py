import math
import sqlite3

import pytest

from study.errors import DatabaseError, SchemaVersionError
from study.grid import parse_grid
from study.journal import records
from study.store import Store, reading
from study.store.models import SCHEMA_VERSION, Base
from tests.study.attempts import begin
from tests.study.grid.test_grid import MICRO


@pytest.fixture
def store(tmp_path):
    s = Store(f"sqlite:///{tmp_path / 'r.db'}", migrate=True)
    yield s
    s.close()


def test_register_is_idempotent(store):
    grid = parse_grid(MICRO, "micro.yaml")
    assert store.register(grid) == {"runs": 4, "new": 4, "shared": 0}
    before = reading.runs(store, "micro")
    assert store.register(grid) == {"runs": 4, "new": 0, "shared": 0}
    assert reading.runs(store, "micro").equals(before)
    assert store.row_counts()["runs"] == 4


def test_a_run_two_studies_describe_alike_is_one_run(store):
    micro = parse_grid(MICRO, "micro.yaml")
    # another study: the same pad_crop runs under another cell label, plus runs of its own
    other_text = MICRO.replace("study: micro", "study: other").replace(
        "    - none\n    - {name: pad_crop, pad: 4}", "    - {name: pad_crop, pad: 4}\n    - {name: pad_crop, pad: 2}")
    other = parse_grid(other_text, "other.yaml")
    assert store.register(micro) == {"runs": 4, "new": 4, "shared": 0}
    assert store.register(other) == {"runs": 4, "new": 2, "shared": 2}
    assert store.register(other) == {"runs": 4, "new": 0, "shared": 0}  # idempotent
    assert store.row_counts()["runs"] == 6
    shared = sorted({r.run_id for r in micro.runs} & {r.run_id for r in other.runs})
    assert len(shared) == 2
    rid = shared[0]
    attempt = begin(store, rid)
    store.ingest([("test", records.finish(rid, attempt, frames=2000, wall_seconds=1.0))])
    for name, label in (("micro", "augmentation=pad_crop"), ("other", "augmentation=pad_crop")):
        runs = reading.runs(store, name)
        assert len(runs) == 4 and set(shared) <= set(runs.run_id)
        row = runs.set_index("run_id").loc[rid]
        assert row.status == "done" and row.cell == label and row.study == name  # each study's own cell
    everything = reading.runs(store)
    assert len(everything) == 8 and everything.groupby("study").size().to_dict() == {"micro": 4, "other": 4}
    counts = store.study_row_counts().set_index("study")["runs"].to_dict()
    assert counts == {"micro": 4, "other": 4}


def test_a_run_id_with_another_config_is_refused(store):
    from study.errors import DatabaseError

    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    run = grid.runs[0]
    forged = {"run_id": run.run_id, "cell_key": "c", "task": run.config.task, "seed": run.config.seed,
              "config": {**run.config.to_dict(), "seed": 99}, "train_frames": run.config.train_frames}
    with pytest.raises(DatabaseError, match=f"run {run.run_id}.*another configuration"):
        store.register_rows({"name": "forged", "grid_path": "", "grid_text": "", "grid_hash": ""},
                            [{"key": "c", "label": "c", "params": {}}], [forged])
    assert "forged" not in store.studies()  # nothing written


def test_a_study_registered_under_the_old_run_identity_is_refused(store):
    """Before schema 4 a run id hashed the study name too: registering such a study again under the new ids
    would hold every run twice, so it is refused with what to do."""
    from study.errors import DatabaseError

    grid = parse_grid(MICRO, "micro.yaml")
    old = [{"run_id": f"{i:016x}", "cell_key": r.cell_key, "task": r.config.task, "seed": r.config.seed,
            "config": r.config.to_dict(), "train_frames": r.config.train_frames} for i, r in enumerate(grid.runs)]
    store.register_rows({"name": "micro", "grid_path": "", "grid_text": "", "grid_hash": ""},
                        [{"key": c.key, "label": c.label, "params": c.params} for c in grid.cells], old)
    with pytest.raises(DatabaseError, match="older run identity"):
        store.register(grid)
    assert store.row_counts()["runs"] == 4


def test_a_run_life_and_attempts(store, tmp_path):
    from study.job.recorder import JournaledRecorder

    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    kw = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)
    first = begin(store, rid, **kw)
    store.ingest([("test", records.evaluation(rid, first, 0, [10.0, math.nan], [500, 500])),
                  ("test", records.fail(rid, first, error="boom", status="preempted"))])
    second = begin(store, rid, **kw)
    assert second == first + 1
    store.ingest([("test", records.evaluation(rid, second, 0, [11.0, 12.0], [500, 500])),
                  ("test", records.finish(rid, second, frames=2000, wall_seconds=1.0))])
    eps = reading.episodes(store, "micro")
    assert eps["return"].tolist() == [11.0, 12.0]  # the current attempt only
    assert store.row_counts()["eval_episodes"] == 4  # the earlier attempt's rows are kept
    again = JournaledRecorder(rid, tmp_path / "runs" / rid, store.url)  # a job beginning one more attempt
    with pytest.raises(Exception, match="already done"):
        again.start(**kw)
    again.close()


def test_nan_is_kept(store):
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    a = begin(store, rid)
    store.ingest([("test", records.evaluation(rid, a, 0, [math.nan], [3]))])
    assert math.isnan(reading.episodes(store)["return"].iloc[0])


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


def test_run_configs_reads_many_runs_in_order_and_names_one_it_lacks(store):
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    ids = [r.run_id for r in grid.runs][::-1]
    assert store.run_configs(ids) == {rid: store.run_config(rid) for rid in ids}
    assert list(store.run_configs(ids)) == ids
    with pytest.raises(DatabaseError, match=r"no run 'nope' \(nor 1 more\)"):
        store.run_configs([ids[0], "nope", "nope2"])
