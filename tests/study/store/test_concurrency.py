"""Many writers on one SQLite file: no lost row, no error, no corruption, even when one is SIGKILLed."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sqlite3
import time

from study.grid import parse_grid
from study.journal import records
from study.store import Store
from study.store.models import EvalEpisodeRow
from tests.study.attempts import begin

WRITERS = 32
ROWS_PER_WRITER = 500
ROWS_PER_TRANSACTION = 10  # one evaluation of 10 episodes per transaction, like a real run
GRID = f"""
study: concurrency
tasks: [cartpole_balance]
seeds: {WRITERS}
train_frames: 1000
agent: {{seed_frames: 500}}
axes:
  augmentation: [none]
"""
# fork: children inherit the imported modules (32 fresh interpreters would take longer than the writes)
CTX = mp.get_context("fork")


def _writer(url: str, run_id: str, barrier) -> None:
    store = Store(url)
    barrier.wait()
    for t in range(ROWS_PER_WRITER // ROWS_PER_TRANSACTION):
        returns = [float(t * ROWS_PER_TRANSACTION + i) for i in range(ROWS_PER_TRANSACTION)]
        frame = t * 10  # 50 evaluations within the run's budget of 1,000 frames
        store.ingest([("test", records.evaluation(run_id, 1, frame, returns, [1] * ROWS_PER_TRANSACTION))])
    store.close()


def _killed_writer(url: str, run_id: str, ready) -> None:
    store = Store(url)

    def work(s):
        s.add_all(EvalEpisodeRow(run_id=run_id, attempt=7, frame=f, episode=0, episode_return=1.0, length=1)
                  for f in range(5000))
        s.flush()  # the rows are in the database file's WAL, uncommitted, and the write lock is held
        ready.set()
        time.sleep(60)

    store.write(work)


def _setup(tmp_path):
    url = f"sqlite:///{tmp_path / 'many.db'}"
    store = Store(url, migrate=True)
    grid = parse_grid(GRID, "concurrency.yaml")
    store.register(grid)
    for r in grid.runs:  # results belong to a started attempt
        begin(store, r.run_id, host="h", code_version="v")
    return url, store, [r.run_id for r in grid.runs]


def test_32_writers_at_once(tmp_path):
    url, store, run_ids = _setup(tmp_path)
    barrier = CTX.Barrier(WRITERS)
    procs = [CTX.Process(target=_writer, args=(url, rid, barrier)) for rid in run_ids]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0] * WRITERS
    assert store.row_counts()["eval_episodes"] == WRITERS * ROWS_PER_WRITER
    with sqlite3.connect(tmp_path / "many.db") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        per_run = conn.execute("SELECT COUNT(DISTINCT \"return\") FROM eval_episodes GROUP BY run_id").fetchall()
    assert per_run == [(ROWS_PER_WRITER,)] * WRITERS


def test_writer_killed_mid_transaction_leaves_the_database_intact(tmp_path):
    url, store, run_ids = _setup(tmp_path)
    store.ingest([("test", records.evaluation(run_ids[0], 1, 0, [1.0, 2.0], [1, 1]))])
    ready = CTX.Event()
    victim = CTX.Process(target=_killed_writer, args=(url, run_ids[1], ready))
    victim.start()
    assert ready.wait(60)
    os.kill(victim.pid, signal.SIGKILL)
    victim.join()
    assert victim.exitcode == -signal.SIGKILL
    with sqlite3.connect(tmp_path / "many.db") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    assert store.row_counts()["eval_episodes"] == 2  # the killed transaction left nothing behind
    store.ingest([("test", records.evaluation(run_ids[2], 1, 0, [3.0], [1]))])  # and its lock died with it
    assert store.row_counts()["eval_episodes"] == 3
