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
from test_results import build_small_db  # tests/study is on sys.path (pytest's rootdir-relative import)

from study import results
from study.errors import SchemaVersionError
from study.recorder import JournaledRecorder
from study.store import Store
from study.store.models import SCHEMA_VERSION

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
    scores = results.final_scores(store)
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
    from test_migrations import assert_concurrent_opens_migrate_once

    assert_concurrent_opens_migrate_once(_new_database(pg_url, "race"))


def test_ladder_builds_the_models_on_postgres(pg_url):
    from test_migrations import _schema

    from study.store.models import Base

    models_url = _new_database(pg_url, "models")
    engine = create_engine(models_url)
    Base.metadata.create_all(engine)
    engine.dispose()
    Store(pg_url, migrate=True).close()
    assert _schema(pg_url) == _schema(models_url)


def test_three_launchers_run_each_run_once_on_postgres(pg_url, tmp_path):
    """Issue 14's three launchers of one grid, started together, on PostgreSQL: a claim is one conditional
    UPDATE there too, so each run executes once."""
    from test_leases import GRID, each_run_once, launch

    url = _new_database(pg_url, "leases")
    (tmp_path / "leases.yaml").write_text(GRID)
    each_run_once(tmp_path, [launch(tmp_path, url) for _ in range(3)], url)


def _register(url: str, text: str, barrier, races: int) -> None:
    from study import grid as grids
    from study.store import store as store_module

    store_module.REGISTER_RACES = races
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

    from test_leases import GRID

    from study.store.store import REGISTER_RACES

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
