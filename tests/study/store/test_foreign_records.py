"""A record belongs where it was written: a journal holds the records of the run whose folder it is in, and an
export the records of its own runs. Anything else is refused with its place (the file and the byte or line),
and nothing of it lands: not a result in another run, not another run's folder recorded as this one's."""

from __future__ import annotations

import json

import pytest

from study.errors import ConfigError
from study.grid import parse_grid
from study.journal import records
from study.store import Store, reading
from study.store.exchange import export_study, load_study

GRID = """
study: {name}
tasks: [cartpole_balance]
seeds: [{seed}]
train_frames: 1000
eval: {{every_frames: 500, episodes: 1}}
env: {{image_size: 32, action_repeat: 10}}
agent: {{seed_frames: 990}}  # under the budget, and no episode ends before it: no update
augmentation: none
launcher: {{executor: debug, device: cpu}}
"""
WHERE = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)


def _store(tmp_path) -> tuple[Store, str, str]:
    """A database of two studies, ``one`` (its run pending) and ``two`` (its run done); their run ids."""
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    ids = []
    for name, seed in (("one", 1), ("two", 2)):
        grid = parse_grid(GRID.format(name=name, seed=seed), f"{name}.yaml")
        store.register(grid)
        ids.append(grid.runs[0].run_id)
    two = ids[1]
    store.ingest([("test", records.start(two, 1, **WHERE, run_dir=None, database=store.database_id)),
                  ("test", records.evaluation(two, 1, 1000, [3.0], [100])),
                  ("test", records.finish(two, 1, frames=1000, wall_seconds=1.0))])
    return store, ids[0], two


def test_a_journal_holding_another_runs_records_is_set_aside(tmp_path):
    store, one, two = _store(tmp_path)
    folder = tmp_path / "runs" / "one" / one
    folder.mkdir(parents=True)
    copied = [records.start(two, 1, **WHERE, run_dir=str(folder), database=store.database_id),
              records.evaluation(two, 1, 0, [9.0], [100]), records.finish(two, 1, frames=1000, wall_seconds=2.0)]
    journal = folder / "journal.jsonl"
    journal.write_text("".join(json.dumps(r) + "\n" for r in copied))
    counts = store.sync(tmp_path / "runs")
    assert len(counts.set_aside) == 1 and counts.inserted == 0, counts
    assert counts.set_aside[0].startswith(f"{journal} (byte 0): a record of run {two} in the folder of run {one}")
    states = store.run_states([one, two])
    assert states[one]["status"] == "pending" and states[two]["run_dir"] is None  # A's folder is not B's now
    assert reading.episodes(store, "two").frame.tolist() == [1000]


def test_an_export_carrying_records_of_another_studys_run_is_refused(tmp_path):
    store, _one, two = _store(tmp_path)
    out = tmp_path / "one.jsonl"
    export_study(store, "one", out)
    stray = {"type": "record", **records.evaluation(two, 1, 500, [7.0], [100])}
    lines = out.read_text().splitlines()
    out.write_text("\n".join([*lines, json.dumps(stray)]) + "\n")
    with pytest.raises(ConfigError, match=rf"{out}:{len(lines) + 1}: a record of run {two}, which is not one of"):
        load_study(store, out)
    assert reading.episodes(store, "two").frame.tolist() == [1000]  # nothing added to the other study's run
