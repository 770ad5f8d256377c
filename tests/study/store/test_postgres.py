"""The store on a real PostgreSQL server (Debian's postgresql package), started here in a temp folder.

Skipped, saying why, when the server binaries or the psycopg driver are absent. As root, the server
runs as the ``postgres`` user that the Debian package creates (PostgreSQL refuses to run as root).
"""

from __future__ import annotations

import glob
import math
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

from study import results
from study.errors import SchemaVersionError
from study.job.recorder import JournaledRecorder
from study.store import Store, reading
from study.store.models import SCHEMA_VERSION
from tests.study.test_results import build_small_db

psycopg = pytest.importorskip("psycopg", reason="the psycopg driver is not installed (pip install 'psycopg[binary]')")


def _binary(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found[-1] if found else shutil.which(name)


@pytest.fixture(scope="module")
def pg_url():
    initdb, pg_ctl = _binary("initdb"), _binary("pg_ctl")
    if not (initdb and pg_ctl):
        pytest.skip("PostgreSQL server binaries not found (apt-get install -y postgresql)")
    user = None
    if os.geteuid() == 0:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user to run the server as")
    root = Path(tempfile.mkdtemp(prefix="augstudy-pg-"))
    if user:
        os.chown(root, user.pw_uid, user.pw_gid)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    as_user = {"user": user.pw_name} if user else {}
    data = root / "data"
    subprocess.run([initdb, "-D", str(data), "-U", "augstudy", "--auth=trust", "-E", "UTF8", "--no-sync"],
                   check=True, capture_output=True, **as_user)
    subprocess.run([pg_ctl, "-D", str(data), "-l", str(root / "server.log"), "-w", "-t", "60", "-o",
                    f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off", "start"],
                   check=True, capture_output=True, **as_user)
    try:
        with psycopg.connect(f"host=127.0.0.1 port={port} user=augstudy dbname=postgres", autocommit=True) as c:
            c.execute("CREATE DATABASE augstudy")
        yield f"postgresql+psycopg://augstudy@127.0.0.1:{port}/augstudy"
    finally:
        subprocess.run([pg_ctl, "-D", str(data), "-m", "fast", "-w", "stop"], capture_output=True, **as_user)
        shutil.rmtree(root, ignore_errors=True)


def test_grid_results_views_and_journals_on_postgres(pg_url, tmp_path):
    build_small_db(pg_url)  # migrates, registers the grid and writes results through Store
    store = Store(pg_url)
    assert store.schema_version() == SCHEMA_VERSION
    runs = results.runs(store, study="small")
    assert len(runs) == 12 and (runs.status == "done").sum() == 11
    curves = results.curves(store)
    assert curves.mean_return.isna().sum() == 1  # NaN survives PostgreSQL too
    scores = results.final_scores(store, protocol="runs")
    assert scores["augmentation=none"].shape == (3, 2)
    with store.engine.connect() as conn:
        view = conn.execute(text("SELECT COUNT(*), COUNT(mean_return) FROM v_curves")).one()
    assert tuple(view) == (len(curves), len(curves) - 1)

    rid = runs.run_id[runs.status == "done"].iloc[0]
    rec = JournaledRecorder(rid, tmp_path / "runs" / rid, pg_url, direct=False)
    rec.attempt = 1
    rec.metrics(2000, {"loss": math.inf, "q": math.nan})
    rec.probe(2000, {"name": "pad_crop", "pad": 8}, 8.0, [5.0])
    rec.close()
    first, second = store.sync(tmp_path / "runs"), store.sync(tmp_path / "runs")
    assert (first.inserted, second.inserted, second.skipped) == (2, 0, 1)
    with store.engine.connect() as conn:
        metrics = dict(conn.execute(text("SELECT name, value FROM train_metrics")).all())
    assert metrics == {"loss": math.inf, "q": None}
    assert results.probes(store)["return"].tolist() == [5.0]


def test_newer_schema_refused_on_postgres(pg_url):
    Store(pg_url, migrate=True).close()
    engine = create_engine(pg_url)
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO schema_version (version, description, applied_at) "
                          "VALUES (:v, 'future', now())"), {"v": SCHEMA_VERSION + 1})
    try:
        with pytest.raises(SchemaVersionError, match="newer than this code"):
            Store(pg_url)
    finally:
        with engine.begin() as conn:
            conn.execute(text("DELETE FROM schema_version WHERE version = :v"), {"v": SCHEMA_VERSION + 1})
        engine.dispose()


def _new_database(pg_url: str, name: str) -> str:
    """Create an empty database ``name`` on the test server; return its SQLAlchemy URL."""
    server = pg_url.rsplit("/", 1)[0]
    with psycopg.connect(server.replace("postgresql+psycopg", "postgresql") + "/postgres", autocommit=True) as c:
        c.execute(f"CREATE DATABASE {name}")  # a test's own constant, not input
    return f"{server}/{name}"


def test_concurrent_first_opens_migrate_once_on_postgres(pg_url):
    from tests.study.store.test_migrations import assert_concurrent_opens_migrate_once

    assert_concurrent_opens_migrate_once(_new_database(pg_url, "race"))


def test_ladder_builds_the_models_on_postgres(pg_url):
    from study.store.models import Base
    from tests.study.store.test_migrations import _schema

    models_url = _new_database(pg_url, "models")
    engine = create_engine(models_url)
    Base.metadata.create_all(engine)
    engine.dispose()
    Store(pg_url, migrate=True).close()
    assert _schema(pg_url) == _schema(models_url)


def test_previous_schema_upgrades_to_skipped_runs_on_postgres(pg_url):
    from tests.study.store.test_migrations import assert_skipped_status_upgrade

    assert_skipped_status_upgrade(_new_database(pg_url, "previous"))


def test_three_launchers_run_each_run_once_on_postgres(pg_url, tmp_path):
    """Three launchers of one grid (as in test_leases.py), started together, on PostgreSQL: a claim is one
    conditional UPDATE there too, so each run executes once."""
    from tests.study.launch.test_leases import GRID, each_run_once, launch

    url = _new_database(pg_url, "leases")
    (tmp_path / "leases.yaml").write_text(GRID)
    each_run_once(tmp_path, [launch(tmp_path, url) for _ in range(3)], url)


def _register(url: str, text: str, barrier, races: int) -> None:
    from study import grid as grids
    from study.store import registration

    registration.REGISTER_RACES = races
    store = Store(url)
    barrier.wait()
    store.register(grids.parse_grid(text, "race.yaml"))
    store.close()


def test_launchers_registering_one_study_at_once_on_postgres(pg_url):
    """Eight processes register one grid at the same moment. Each finds the study missing and inserts it; on
    PostgreSQL all but one then violate its unique name. A registration that lost the race runs again and
    finds the winner's rows. (With ``REGISTER_RACES = 0`` the losers fail, as they did before: in 4 tries here
    3 reproduced it; the race is timing's, so only the fixed behaviour is asserted.)"""
    import multiprocessing as mp

    from study.store.registration import REGISTER_RACES
    from tests.study.launch.test_leases import GRID

    url = _new_database(pg_url, "register_race")
    Store(url, migrate=True).close()
    ctx = mp.get_context("fork")
    barrier = ctx.Barrier(8)
    procs = [ctx.Process(target=_register, args=(url, GRID, barrier, REGISTER_RACES)) for _ in range(8)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0] * 8
    assert Store(url).row_counts()["runs"] == 3


def _bound_cases() -> list[tuple[str, str, dict, bool]]:
    """(name, kind, the record's changes, whether it lands): every record kind with values at each bound of its
    schema and its columns (lands) and just past it (set aside). The run's budget is 1,000 frames."""
    from study.journal.fields import INT_MAX

    big, past = INT_MAX, INT_MAX + 1
    offset, too_early = "2026-01-31T12:00:00+05:00", "0001-01-01T00:00:00+14:00"
    return [
        ("eval at the budget", "eval", {"key": "1000"}, True), ("eval past the budget", "eval", {"key": "1001"}, False),
        ("eval frame past int4", "eval", {"key": str(past)}, False),
        ("eval returns huge", "eval", {"returns": [1e308]}, True), ("eval nan", "eval", {"returns": [math.nan]}, True),
        ("eval int past float", "eval", {"returns": [10**400]}, False),
        ("eval length int4", "eval", {"lengths": [big]}, True), ("eval length past", "eval", {"lengths": [past]}, False),
        ("metric name 100", "metrics", {"value": {"m" * 100: 1.0}}, True),
        ("metric name 101", "metrics", {"value": {"m" * 101: 1.0}}, False),
        ("metric int past float", "metrics", {"value": {"m": 10**400}}, False),
        ("metrics past the budget", "metrics", {"key": "2000"}, False),
        ("schedule op 100", "schedule", {"op": "o" * 100}, True), ("schedule op 101", "schedule", {"op": "o" * 101}, False),
        ("schedule step int4", "schedule", {"key": str(big)}, True),
        ("schedule step past", "schedule", {"key": str(past)}, False),
        ("checkpoint step int4", "checkpoint", {"step": big}, True),
        ("checkpoint step past", "checkpoint", {"step": past}, False),
        ("checkpoint path 4096", "checkpoint", {"path": "p" * 4096}, True),
        ("checkpoint path 4097", "checkpoint", {"path": "p" * 4097}, False),
        ("checkpoint time offset", "checkpoint", {"created_at": offset}, True),
        ("checkpoint time before UTC", "checkpoint", {"created_at": too_early}, False),
        ("probe op 100", "probe", {"op": "o" * 100}, True), ("probe op 101", "probe", {"op": "o" * 101}, False),
        ("probe spec 600", "probe", {"spec": {"name": "o", "x": "y" * 600}}, False),
        ("probe past the budget", "probe", {"frame": 1001}, False),
        ("finish at the budget", "finish", {"frames": 1000}, True),
        ("finish past the budget", "finish", {"frames": 1001}, False),
        ("finish time offset", "finish", {"finished_at": offset}, True),
        ("fail error 100000", "fail", {"error": "e" * 100_000}, True),
        ("fail error 100001", "fail", {"error": "e" * 100_001}, False),
        ("start host 200", "start", {"host": "h" * 200}, True), ("start host 201", "start", {"host": "h" * 201}, False),
        ("start pid int4", "start", {"pid": big}, True), ("start pid past", "start", {"pid": past}, False),
        ("start device 101", "start", {"device": "d" * 101}, False),
        ("start job 101", "start", {"job_id": "j" * 101}, False),
        ("start code 101", "start", {"code_version": "c" * 101}, False),
        ("start time offset", "start", {"started_at": offset}, True),
        ("start claim 64", "start", {"claim": "c" * 64}, True), ("start claim 65", "start", {"claim": "c" * 65}, False),
        ("resume at the budget", "resume", {"frame": 1000}, True),
        ("resume past the budget", "resume", {"frame": 1001}, False),
        ("resume step int4", "resume", {"step": big}, True),
    ]


def _bound_journal(run_id: str, kind: str, change: dict) -> list[dict]:
    """A start and the record of ``kind`` with ``change``."""
    from study.journal import records

    where = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", run_dir=None, log_path=None)
    start = records.start(run_id, 1, **{**where, **{k: v for k, v in change.items() if k in where},
                                        "started_at": change.get("started_at", records.NOW)})
    if kind == "start":
        return [{**start, **({"claim": change["claim"]} if "claim" in change else {})}]
    frame = change.get("frame", 1000)
    rec = {
        "eval": lambda: records.evaluation(run_id, 1, 0, [1.0], [10]),
        "metrics": lambda: records.metrics(run_id, 1, 0, {"x": 1.0}),
        "schedule": lambda: records.schedule(run_id, 1, 0, change.get("op", "none")),
        "checkpoint": lambda: records.checkpoint(run_id, 1, 0, change.get("step", 0), change.get("path", "c"),
                                                 created_at=change.get("created_at", records.NOW)),
        "probe": lambda: records.probe(run_id, 1, frame, change.get("spec", {"name": change.get("op", "none")}),
                                       1.0, [1.0]),
        "finish": lambda: records.finish(run_id, 1, frames=change.get("frames", 1000), wall_seconds=1.0,
                                         finished_at=change.get("finished_at", records.NOW)),
        "fail": lambda: records.fail(run_id, 1, error=change.get("error", "x")),
        "resume": lambda: records.resume(run_id, 1, frame=frame, step=change.get("step", 0), **where),
    }[kind]()
    if kind == "eval":  # as the file says, past what a float holds too
        rec["value"].update({k: change[k] for k in ("returns", "lengths") if k in change})
    if "key" in change:
        rec["key"] = change["key"]
    if "value" in change:
        rec["value"] = change["value"]
    return [start, rec]


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_every_record_kind_at_and_past_each_bound_lands_or_is_set_aside(backend, request, tmp_path):
    """One schema for the record and the column: whatever a journal holds, on either backend, each journal
    lands whole or is set aside with its place and reason; never an exception, never a half."""
    import json

    url = f"sqlite:///{tmp_path / 'bounds.db'}" if backend == "sqlite" else request.getfixturevalue("pg_url")
    store = Store(url, migrate=True)
    cases = _bound_cases()
    study = f"bounds-{backend}-{os.getpid()}"
    ids = [f"{i:04x}{os.getpid() % 65536:04x}{'b0' if backend == 'sqlite' else 'b1'}{0:06x}" for i in range(len(cases))]
    store.register_rows({"name": study, "grid_path": "", "grid_text": "", "grid_hash": ""},
                        [{"key": "c", "label": "c", "params": {}}],
                        [{"run_id": rid, "cell_key": "c", "task": "t", "seed": i, "config": {"case": i},
                          "train_frames": 1000} for i, rid in enumerate(ids)])
    root = tmp_path / "runs"
    for rid, (_name, kind, change, _lands) in zip(ids, cases, strict=True):
        (root / rid).mkdir(parents=True)
        (root / rid / "journal.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _bound_journal(rid, kind, change)))
    counts = store.sync(root)
    aside = {line.split(f"{root}/", 1)[1][:16] for line in counts.set_aside}
    wrong = [(name, "set aside" if rid in aside else "landed")
             for rid, (name, _kind, _change, lands) in zip(ids, cases, strict=True) if (rid not in aside) != lands]
    assert not wrong, (wrong, counts.set_aside)
    assert all("journal.jsonl (byte " in line or "refused a value" in line for line in counts.set_aside)
    started = reading.runs(store, study).set_index("run_id").started_at
    offset_case = next(i for i, c in enumerate(cases) if c[0] == "start time offset")
    assert str(started[ids[offset_case]]) == "2026-01-31 07:00:00"  # one form: naive UTC


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_a_journal_path_longer_than_its_column_is_set_aside_in_one_line(backend, request, tmp_path):
    import json

    from study.journal import records
    from study.store.ingest import JOURNAL_PATH_MAX

    url = f"sqlite:///{tmp_path / 'paths.db'}" if backend == "sqlite" else request.getfixturevalue("pg_url")
    store = Store(url, migrate=True)
    rid = f"{os.getpid() % 65536:04x}{'c0' if backend == 'sqlite' else 'c1'}{0:010x}"
    store.register_rows({"name": f"paths-{backend}-{os.getpid()}", "grid_path": "", "grid_text": "", "grid_hash": ""},
                        [{"key": "c", "label": "c", "params": {}}],
                        [{"run_id": rid, "cell_key": "c", "task": "t", "seed": 0, "config": {"path": 1},
                          "train_frames": 1000}])
    deep = tmp_path / "runs" / "/".join(["d" * 200] * (JOURNAL_PATH_MAX // 200 + 1)) / rid
    deep.mkdir(parents=True)
    start = records.start(rid, 1, host="h", pid=1, device="cpu", job_id=None, code_version="v", run_dir=None,
                          log_path=None)
    (deep / "journal.jsonl").write_text(json.dumps(start) + "\n")
    counts = store.sync(tmp_path / "runs")
    assert len(counts.set_aside) == 1 and "characters, over the 1,000 the database keeps" in counts.set_aside[0]
    assert store.run_states([rid])[rid]["status"] == "pending"


def test_a_claim_token_fits_its_column_whatever_the_host_is_called():
    from study.launch.liveness import _owner_gone, claim_token

    token = claim_token("h" * 255, 4_194_304, "f" * 32)  # the longest host name, the largest Linux pid
    assert len(token) <= 64
    assert _owner_gone(token, "h" * 255)  # a dead launcher's token is still known as this host's
