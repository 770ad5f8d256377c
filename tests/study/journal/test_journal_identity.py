"""A journal is known by its identity, not its path: a journal replaced at the same path (its run folder deleted
and run again) is read from its start, not from the old one's byte offset mid-line; and a journal that cannot
land is set aside in its folder when a new attempt starts, which writes a new journal and lands directly, never
downgraded to journal-only behind it."""

from __future__ import annotations

import json
import shutil

from study.grid import parse_grid
from study.job.recorder import JournaledRecorder
from study.journal import records
from study.store import Store, reading
from tests.study.tiny_grids import tiny_grid

GRID = tiny_grid("ident", launcher="{executor: debug, device: cpu}")
WHERE = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)


def _setup(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    grid = parse_grid(GRID, "ident.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    return store, rid, tmp_path / "runs" / "ident" / rid


def _write(folder, recs) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "journal.jsonl", "a") as f:
        f.writelines(json.dumps(r) + "\n" for r in recs)


def test_a_journal_replaced_at_its_path_is_read_from_its_start(tmp_path):
    store, rid, folder = _setup(tmp_path)
    _write(folder, [records.start(rid, 1, **WHERE, run_dir=str(folder)), records.evaluation(rid, 1, 0, [1.0], [10]),
                    records.fail(rid, 1, error="killed")])
    assert store.sync(tmp_path / "runs").inserted == 3
    shutil.rmtree(folder)  # the folder deleted, the run launched again: a new, longer journal at the same path
    _write(folder, [records.start(rid, 2, **WHERE, run_dir=str(folder) + "/" + "x" * 200),
                    records.evaluation(rid, 2, 0, [2.0], [10]), records.evaluation(rid, 2, 500, [3.0], [10]),
                    records.finish(rid, 2, frames=1000, wall_seconds=1.0)])
    counts = store.sync(tmp_path / "runs")
    assert counts.set_aside == [] and counts.inserted == 4, counts
    run = reading.runs(store, "ident").iloc[0]
    assert run.status == "done" and run.attempt == 2
    assert reading.episodes(store, "ident")["return"].tolist() == [2.0, 3.0]  # the current attempt's


def test_a_new_attempt_sets_aside_a_journal_that_cannot_land_and_lands_directly(tmp_path):
    store, rid, folder = _setup(tmp_path)
    _write(folder, [records.start(rid, 1, **WHERE, run_dir=str(folder))])
    with open(folder / "journal.jsonl", "a") as f:
        f.write("not a record\n")  # a damaged line: sync sets the journal aside
    assert len(store.sync(tmp_path / "runs").set_aside) == 1
    rec = JournaledRecorder(rid, folder, store.url)  # study retry --failed --from-scratch: a new attempt
    assert rec.start(**WHERE, config=None) == 2 and not rec.fell_back  # direct, past the attempt it shows
    rec.evaluation(0, [5.0], [10])
    rec.finish(frames=1000, wall_seconds=1.0)
    rec.close()
    aside = list(folder.glob("journal.set-aside-*.jsonl"))
    assert len(aside) == 1 and "not a record" in aside[0].read_text()  # kept for a person to look at
    run = reading.runs(store, "ident").iloc[0]
    assert run.status == "done" and run.attempt == 2
    assert store.sync(tmp_path / "runs").set_aside == []  # the new journal lands; the old one is not read
