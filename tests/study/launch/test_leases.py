"""Never run a run twice: launchers of one grid on one database, started together or one
while another runs, execute each run exactly once: a run is claimed in the database (a lease, taken in one
transaction before its job starts, renewed by a heartbeat) and the job checks its claim before it trains."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from study.clock import utcnow
from study.errors import DatabaseError
from study.store import Store, reading
from tests.conftest import ROOT
from tests.study.attempts import begin

GRID = """
study: leases
tasks: [cartpole_balance]
seeds: 3
train_frames: 200
eval: {every_frames: 200, episodes: 1}
env: {image_size: 32, action_repeat: 10}
agent: {seed_frames: 100}
augmentation: none
launcher: {executor: debug, device: cpu}
"""


def _url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'db.sqlite'}"


def launch(tmp_path: Path, url: str | None = None) -> subprocess.Popen:
    """``study launch`` of GRID (in ``tmp_path``) against ``url`` (default: an SQLite file there), as a process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.Popen([sys.executable, "-m", "study", "launch", str(tmp_path / "leases.yaml"), "--db",
                             url or _url(tmp_path), "--run-root", str(tmp_path / "runs"),
                             "--no-progress"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def each_run_once(tmp_path: Path, launchers: list[subprocess.Popen], url: str | None = None) -> None:
    """The launchers all succeed, and each run of GRID executed once: one attempt, one start, one set of rows."""
    outputs = [p.communicate(timeout=400)[0] for p in launchers]
    assert all(p.returncode == 0 for p in launchers), "\n---\n".join(outputs)
    store = Store(url or _url(tmp_path))
    runs = reading.runs(store, "leases")
    assert len(runs) == 3 and set(runs.status) == {"done"}, runs[["run_id", "status", "attempt", "error"]]
    assert runs.attempt.tolist() == [1, 1, 1], "\n---\n".join(outputs)
    assert store.row_counts()["eval_episodes"] == 3 * 2  # frames 0 and 200, once each
    for rid in runs.run_id:  # one start record per journal: no second process in the run's folder
        journal = (tmp_path / "runs" / "leases" / rid / "journal.jsonl").read_text()
        assert journal.count('"kind":"start"') == 1 and '"kind":"resume"' not in journal, journal
    said = "".join(outputs)
    assert "Traceback" not in said, said


@pytest.mark.parametrize("staggered", [False, True], ids=["together", "staggered"])
def test_three_launchers_run_each_run_once(tmp_path, staggered):
    (tmp_path / "leases.yaml").write_text(GRID)
    first = launch(tmp_path)
    if staggered:  # the others start while the first one trains
        db = tmp_path / "db.sqlite"
        deadline = time.time() + 120
        while time.time() < deadline:
            with contextlib.suppress(DatabaseError):  # not there yet, or being migrated
                if "running" in set(reading.runs(Store(f"sqlite:///{db}"), "leases").status):
                    break
            time.sleep(0.2)
    each_run_once(tmp_path, [first, launch(tmp_path), launch(tmp_path)])


def test_a_claimed_run_whose_heartbeat_stopped_is_recovered_even_if_its_pid_lives(tmp_path):
    import datetime as dt
    import socket

    from sqlalchemy import update

    from study.grid import parse_grid
    from study.launch.launcher import plan
    from study.store.models import RunRow

    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    grid = parse_grid(GRID, "leases.yaml")
    store.register(grid)
    a, b, c = (r.run_id for r in grid.runs)
    for rid in (a, b, c):  # all "running" here under a live pid (this one: as if the dead run's was reused)
        begin(store, rid, host=socket.gethostname(), pid=os.getpid(), code_version="v")
    assert store.claim([a, b], "launcher-1") == [a, b] and store.claim([a, b, c], "launcher-2") == [c]
    lapsed = utcnow() - dt.timedelta(seconds=1)
    store.write(lambda s: s.execute(update(RunRow).where(RunRow.id == b).values(lease_until=lapsed)))
    todo, running, done = plan(store, [a, b, c])
    assert (todo, sorted(running), done) == ([b], sorted([a, c]), 0)  # b: claimed, no heartbeat: dead
    assert store.run_states([b])[b]["status"] == "preempted"
    assert store.claim([b], "launcher-3") == [b]  # and free to be claimed again


def _lease_left(store: Store, run_id: str) -> float:
    """Seconds left on ``run_id``'s lease, by the database's clock (naive UTC), read through the status reader."""
    import pandas as pd

    until = reading.open_runs(store).set_index("run_id").lease_until[run_id]
    return (until - pd.Timestamp.now(tz="UTC").tz_localize(None)).total_seconds()


def test_a_lease_is_held_renewed_lost_when_lapsed_and_released_as_the_rule_says(tmp_path):
    """The claim rule in one database, in-process: a run another launcher's lease holds is not claimed; the holder
    may claim it again; a lapsed lease is anyone's; the heartbeat extends the holder's leases and says when its
    run was taken; release frees the runs named, or all; a done run is never claimed."""
    from study.grid import parse_grid
    from study.journal import records

    store = Store(_url(tmp_path), migrate=True)
    grid = parse_grid(GRID, "leases.yaml")
    store.register(grid)
    ids = sorted(r.run_id for r in grid.runs)
    assert len(ids) >= 2
    assert store.claim(ids, "A", seconds=60) == ids
    assert store.claim(ids, "B", seconds=60) == []  # held
    assert 50 < _lease_left(store, ids[0]) <= 60
    assert store.claim(ids[:1], "A", seconds=120) == ids[:1] and _lease_left(store, ids[0]) > 110  # its own again
    assert store.renew_leases("A", seconds=300, run_id=ids[1]) is True
    assert all(290 < _lease_left(store, rid) <= 300 for rid in ids)  # every lease of A, from now
    store.claim(ids[:1], "A", seconds=-1)  # A's lease on the first run lapses (no heartbeat for its length)
    assert store.claim(ids, "B", seconds=60) == ids[:1]  # lapsed: taken; the others still A's
    assert store.renew_leases("A", seconds=60, run_id=ids[0]) is False  # A's job must stop
    assert store.renew_leases("A", seconds=60, run_id=ids[1]) is True and store.renew_leases("A", seconds=60)
    store.release("A", ids[1:2])
    assert store.claim(ids, "C", seconds=60) == ids[1:2]
    store.release("B")
    assert store.claim(ids, "D", seconds=60) == ids[:1]
    done = ids[2] if len(ids) > 2 else None
    if done:
        store.release("A")
        store.ingest([("t", records.start(done, 1, host="h", pid=1, device="cpu", job_id=None, code_version="t",
                                          run_dir=None, log_path=None)),
                      ("t", records.finish(done, 1, frames=200, wall_seconds=1.0))])
        assert store.claim([done], "E", seconds=60) == []
