"""Run journals: every result reaches the journal, `study sync` lands each exactly once, conflicts are errors."""

from __future__ import annotations

import json
import math
import re
import sqlite3
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from study import journal
from study.cli import cli, register_commands
from study.errors import DatabaseError, JournalConflictError, JournalError
from study.grid import parse_grid
from study.job.recorder import JournaledRecorder
from study.job.runner import RunJob
from study.store import Store, reading

GRID = """
study: journal-test
tasks: [cartpole_balance]
seeds: [0]
train_frames: 1000
eval: {every_frames: 1000, episodes: 1}
agent: {seed_frames: 992}  # under the budget, and no episode ends before it: no update
env: {action_repeat: 8}
axes:
  augmentation: [none]
"""


def _cli(*args: str):
    register_commands()
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def _grid_store(tmp_path, text=GRID):
    grid = parse_grid(text, "test.yaml")
    url = f"sqlite:///{tmp_path / 'study.db'}"
    store = Store(url, migrate=True)
    store.register(grid)
    return grid, store, url


def _start(rec: JournaledRecorder) -> int:
    return rec.start(host="h", pid=1, device="cpu", job_id=None, code_version="test", log_path=None)


def test_run_without_database_lands_everything_once_on_sync(tmp_path):
    """The acceptance test: a real (tiny) run whose database is unreachable for its whole life."""
    grid, store, url = _grid_store(tmp_path)
    spec = grid.runs[0]
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the database's folder should be")
    unavailable = f"sqlite:///{blocker / 'study.db'}"
    run_dir = tmp_path / "runs" / spec.run_id
    summary = RunJob(run_id=spec.run_id, db_url=unavailable, run_dir=str(run_dir), device="cpu",
                     config=spec.config.to_dict())()
    assert summary["frames"] == 1000
    records, _ = journal.read(journal.journal_path(run_dir))
    kinds = [r["kind"] for _, r in records]
    assert kinds[0] == "start" and kinds[-1] == "finish" and kinds.count("eval") == 2 and "metrics" in kinds
    assert store.row_counts()["eval_episodes"] == 0  # nothing reached the database during the run

    out = _cli("sync", "--db", url, "--run-root", str(tmp_path / "runs"))
    assert f"{len(records)} records landed" in out
    counts = store.row_counts()
    assert counts["eval_episodes"] == 2  # two evaluations (frame 0 and 1000) of one episode
    metric_names = sum(len(r["value"]) for _, r in records if r["kind"] == "metrics")
    assert counts["train_metrics"] == metric_names
    runs = reading.runs(store, "journal-test")
    assert runs.status.tolist() == ["done"] and runs.attempt.tolist() == [1] and runs.frames_done.tolist() == [1000]
    episodes = reading.episodes(store, "journal-test")
    journal_returns = [r["value"]["returns"][0] for _, r in records if r["kind"] == "eval"]
    assert episodes["return"].tolist() == journal_returns

    assert "1 skipped: 1 unchanged since the last sync), 0 records landed" in _cli("sync", "--db", url, "--run-root", str(tmp_path / "runs"))
    assert store.row_counts() == counts
    # Without the progress bookkeeping every record is re-verified, and still nothing changes.
    with sqlite3.connect(tmp_path / "study.db") as conn:
        conn.execute("DELETE FROM journal_progress")
    out = _cli("sync", "--db", url, "--run-root", str(tmp_path / "runs"))
    assert f"0 records landed, {len(records)} already" in out
    assert store.row_counts() == {**counts, "journal_progress": 1}
    # status and report sync first
    assert "journal-test" in _cli("status", "--db", url, "--run-root", str(tmp_path / "runs"))


def test_direct_writes_then_sync_finds_everything_present(tmp_path):
    grid, store, url = _grid_store(tmp_path)
    rid = grid.runs[0].run_id
    rec = JournaledRecorder(rid, tmp_path / "runs" / rid, url)
    assert _start(rec) == 1
    rec.evaluation(0, [1.5, math.nan], [10, 10])
    rec.metrics(0, {"loss": math.inf, "q": -2.0})
    rec.schedule(0, "none")
    rec.checkpoint(0, 0, "/ckpt/0.pt")
    rec.probe(1000, {"name": "pad_crop", "pad": 4}, 4.0, [3.0, 4.0])
    assert store.row_counts()["eval_episodes"] == 2  # written directly, before any sync
    rec.finish(frames=1000, wall_seconds=1.0)
    rec.close()
    assert store.sync(tmp_path / "runs").skipped == 1  # the run marked its journal as landed
    with sqlite3.connect(tmp_path / "study.db") as conn:
        assert conn.execute("SELECT run_id, records FROM journal_progress").fetchall() == [(rid, 7)]
    with sqlite3.connect(tmp_path / "study.db") as conn:
        conn.execute("DELETE FROM journal_progress")
    counts = store.sync(tmp_path / "runs")
    assert (counts.inserted, counts.present) == (0, 7)
    episodes = reading.episodes(store, "journal-test")
    assert episodes["return"].iloc[0] == 1.5 and math.isnan(episodes["return"].iloc[1])
    assert reading.probes(store)["return"].tolist() == [3.0, 4.0]
    assert store.checkpoints(rid).path.tolist() == ["/ckpt/0.pt"]
    # A second attempt of a done run is refused before anything is journaled.
    again = JournaledRecorder(rid, tmp_path / "runs" / rid, url)
    with pytest.raises(DatabaseError, match="already done"):
        _start(again)
    again.close()


def test_locked_database_falls_back_to_the_journal(tmp_path, monkeypatch):
    import study.store.engine as engine_module

    grid, store, url = _grid_store(tmp_path)
    rid = grid.runs[0].run_id
    monkeypatch.setattr(engine_module, "BUSY_TIMEOUT_MS", 100)
    rec = JournaledRecorder(rid, tmp_path / "runs" / rid, url)
    _start(rec)
    rec.evaluation(0, [1.0], [5])
    locker = sqlite3.connect(tmp_path / "study.db", isolation_level=None)
    locker.execute("BEGIN EXCLUSIVE")
    rec.evaluation(1000, [2.0], [5])  # locked: journal only, no error
    assert rec.store is None and rec.fell_back
    locker.execute("ROLLBACK")
    locker.close()
    rec.finish(frames=1000, wall_seconds=1.0)
    rec.close()  # a direct run that fell back lands its journal when it ends
    assert reading.episodes(store)["return"].tolist() == [1.0, 2.0]
    assert reading.runs(store).status.tolist() == ["done"]


def test_journal_only_attempts_count_on(tmp_path):
    grid, store, url = _grid_store(tmp_path)
    rid = grid.runs[0].run_id
    run_dir = tmp_path / "runs" / rid
    for expected in (1, 2):
        rec = JournaledRecorder(rid, run_dir, url, direct=False)
        assert _start(rec) == expected
        rec.evaluation(0, [float(expected)], [5])
        rec.fail("RuntimeError: boom")
        rec.close()
    assert store.row_counts()["eval_episodes"] == 0
    store.sync(tmp_path / "runs")
    runs = reading.runs(store)
    assert runs.attempt.tolist() == [2] and runs.status.tolist() == ["failed"]
    assert reading.episodes(store)["return"].tolist() == [2.0]  # current attempt only
    assert store.row_counts()["eval_episodes"] == 2  # the earlier attempt's rows are kept


def test_torn_last_line_is_ignored_then_cut(tmp_path):
    grid, store, url = _grid_store(tmp_path)
    rid = grid.runs[0].run_id
    run_dir = tmp_path / "runs" / rid
    rec = JournaledRecorder(rid, run_dir, url, direct=False)
    _start(rec)
    rec.evaluation(0, [1.0], [5])
    rec.close()
    path = journal.journal_path(run_dir)
    with open(path, "ab") as f:
        f.write(b'{"run_id": "' + rid.encode() + b'", "attempt": 1, "kind": "ev')  # died mid-write
    records, end = journal.read(path)
    assert len(records) == 2 and end < path.stat().st_size
    assert store.sync(tmp_path / "runs").inserted == 2
    rec = JournaledRecorder(rid, run_dir, url, direct=False)  # the next writer cuts the torn tail
    assert path.read_bytes().endswith(b"\n")
    assert _start(rec) == 2
    rec.close()
    assert store.sync(tmp_path / "runs").inserted == 1


def test_conflicting_duplicate_is_an_error_naming_the_record(tmp_path):
    grid, store, url = _grid_store(tmp_path)
    rid = grid.runs[0].run_id
    run_dir = tmp_path / "runs" / rid
    rec = JournaledRecorder(rid, run_dir, url)
    _start(rec)
    rec.evaluation(0, [1.0], [5])
    rec.close()
    path = journal.journal_path(run_dir)
    lines = path.read_text().splitlines()
    forged = json.loads(lines[1])
    forged["value"]["returns"] = [99.0]
    path.write_text("\n".join(lines + [json.dumps(forged)]) + "\n")
    counts = store.sync(tmp_path / "runs")  # the journal is set aside, the others would land
    (aside,) = counts.set_aside
    assert re.search(r"eval, key '0'.*episode 0 return.*1\.0.*99\.0", aside) and aside.startswith(str(path)), aside
    assert reading.episodes(store)["return"].tolist() == [1.0]  # not overwritten
    with pytest.raises(JournalConflictError, match=r"eval, key '0'.*episode 0 return.*1\.0.*99\.0"):
        store.sync_journal(path)  # one journal, asked for by name: the error itself


def test_malformed_line_names_file_and_offset(tmp_path):
    path = tmp_path / "journal.jsonl"
    path.write_text('{"run_id": "a", "attempt": 1, "kind": "start", "key": "", "value": {}}\nnot json\n')
    with pytest.raises(JournalError, match=r"journal.jsonl \(byte \d+\): malformed"):
        journal.read(path)


def test_journal_of_an_unknown_run_is_left_alone(tmp_path):
    _, store, url = _grid_store(tmp_path)
    folder = tmp_path / "runs" / "0123456789abcdef"  # its own folder: a journal elsewhere is set aside
    rec = JournaledRecorder("0123456789abcdef", folder, url, direct=False)
    _start(rec)
    rec.close()
    counts = store.sync(tmp_path / "runs")
    assert counts.unknown == ["0123456789abcdef"] and counts.inserted == 0
    assert store.row_counts()["journal_progress"] == 0  # looked at again next time
    with pytest.raises(DatabaseError, match="0123456789abcdef is not in the database"):
        store.ingest(journal.read(journal.journal_path(folder))[0])


def _dump(db_path) -> dict:
    with sqlite3.connect(db_path) as conn:
        # rows without their autoincrement id, which follows insertion order
        return {t: repr(sorted(row[1:] for row in conn.execute(f"SELECT * FROM {t}")))
                for t in ("eval_episodes", "train_metrics", "aug_schedule")} | {
            "runs": conn.execute("SELECT id, status, attempt, frames_done, wall_seconds FROM runs").fetchall()}


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(returns=st.lists(st.lists(finite_or_not, min_size=1, max_size=3), min_size=1, max_size=4),
       metric=finite_or_not, direct=st.lists(st.booleans(), min_size=8, max_size=8))
def test_any_mix_of_direct_writes_and_syncs_gives_one_copy(returns, metric, direct):
    """Whatever part of a journal reached the database directly, syncing (twice) gives exactly one copy."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        grid, store, url = _grid_store(tmp)
        rid = grid.runs[0].run_id
        rec = JournaledRecorder(rid, tmp / "runs" / rid, url, direct=False)
        _start(rec)
        for i, rets in enumerate(returns):  # within the run's budget of 1,000 frames
            rec.evaluation(i * 250, rets, [3] * len(rets))
            rec.metrics(i * 250, {"loss": metric, "n": float(i)})
        rec.schedule(0, "none")
        rec.finish(frames=len(returns) * 250, wall_seconds=2.5)
        rec.close()
        records, _ = journal.read(journal.journal_path(tmp / "runs" / rid))
        store.ingest(records[:1])
        store.ingest([r for r, d in zip(records[1:], direct * 4, strict=False) if d])  # some went in directly
        store.sync(tmp / "runs")
        once = _dump(tmp / "study.db")
        with sqlite3.connect(tmp / "study.db") as conn:
            conn.execute("DELETE FROM journal_progress")
        store.sync(tmp / "runs")
        assert _dump(tmp / "study.db") == once
        fresh = tmp / "fresh"
        fresh.mkdir()
        _, other, _ = _grid_store(fresh)
        other.sync(tmp / "runs")
        assert _dump(fresh / "study.db") == once  # same as syncing the journal into an empty database
        assert sum(len(r) for r in returns) == len(reading.episodes(other))
        store.close()
        other.close()


def test_a_sync_racing_another_for_one_journal_lands_it_once(tmp_path, monkeypatch):
    """Two launchers' syncs (or a sync and a run's close) reading one journal at once both find no progress
    row for it; the one that inserts second must read again, not fail the launch on the unique path."""
    grid, store, url = _grid_store(tmp_path)
    rid = grid.runs[0].run_id
    rec = JournaledRecorder(rid, tmp_path / "runs" / rid, None)  # journal only
    _start(rec)
    rec.evaluation(0, [1.5], [10])
    rec.close()
    path = journal.journal_path(tmp_path / "runs" / rid)
    read, raced = journal.read, []

    def read_while_another_lands_it(p, offset=0):
        if not raced:  # the other sync commits between this one's look and its insert
            raced.append(None)
            raced[0] = Store(url).sync_journal(path)
        return read(p, offset)

    monkeypatch.setattr(journal, "read", read_while_another_lands_it)
    counts = store.sync(tmp_path / "runs")
    assert raced[0].inserted == 2 and (counts.inserted, counts.skipped) == (0, 1)
    with sqlite3.connect(tmp_path / "study.db") as conn:
        assert conn.execute("SELECT run_id, records FROM journal_progress").fetchall() == [(rid, 2)]
    assert store.row_counts()["eval_episodes"] == 1


def test_a_durable_record_is_readable_by_another_reader_before_the_run_writes_again(tmp_path):
    """``status`` and ``sync`` read a live run's journal while the run keeps it open: each durable record is in
    the file as soon as ``append`` returns, not when the journal closes."""
    live = journal.Journal(tmp_path / "live.jsonl")
    rec = journal.record("r1", 1, "eval", 0, {"returns": [1.0], "lengths": [10]})
    live.append(rec)
    read, end = journal.read(live.path)
    assert [r for _, r in read] == [rec] and end == live.path.stat().st_size
    live.close()


def test_a_start_record_of_another_config_than_the_runs_is_refused_naming_it(tmp_path):
    """A journal whose start record carries a config other than the one the run was registered with holds
    another run's results (a copied or edited run folder): ingest refuses it, and lands none of its records."""
    from study.journal import records

    grid, store, _ = _grid_store(tmp_path)
    run = grid.runs[0]
    other = {**run.config.to_dict(), "train_frames": 2000}
    start = records.start(run.run_id, 1, host="h", pid=1, device="cpu", job_id=None, code_version="t",
                          run_dir=None, log_path=None, config=other)
    with pytest.raises(JournalConflictError, match="config"):
        store.ingest([("forged", start), ("forged", records.evaluation(run.run_id, 1, 0, [1.0], [5]))])
    assert reading.episodes(store).empty and store.run_states([run.run_id])[run.run_id]["status"] == "pending"
    store.ingest([("real", {**start, "value": {**start["value"], "config": run.config.to_dict()}})])
    assert store.run_states([run.run_id])[run.run_id]["status"] == "running"  # its own config is taken


def test_a_result_past_the_runs_budget_is_refused(tmp_path):
    from study.journal import records

    grid, store, _ = _grid_store(tmp_path)
    run = grid.runs[0]
    store.ingest([("j", records.start(run.run_id, 1, host="h", pid=1, device="cpu", job_id=None, code_version="t",
                                      run_dir=None, log_path=None))])
    budget = run.config.train_frames
    store.ingest([("j", records.evaluation(run.run_id, 1, budget, [1.0], [5]))])  # at the budget: the final one
    with pytest.raises(DatabaseError, match=f"at frame {budget + 1000:,}, past the run's budget of {budget:,}"):
        store.ingest([("j", records.evaluation(run.run_id, 1, budget + 1000, [2.0], [5]))])
    assert reading.episodes(store)["return"].tolist() == [1.0]


def test_reading_from_an_offset_gives_only_the_records_after_it_and_where_the_file_ends(tmp_path):
    """``sync`` reads each journal on from where it stopped: the records after that offset, and the offset of the
    end, each record once however often the journal grows."""
    live = journal.Journal(tmp_path / "grow.jsonl")
    first = journal.record("r1", 1, "eval", 0, {"returns": [1.0], "lengths": [10]})
    second = journal.record("r1", 1, "eval", 1000, {"returns": [2.0], "lengths": [10]})
    live.append(first)
    _, offset = journal.read(live.path)
    live.append(second)
    after, end = journal.read(live.path, offset)
    assert [r for _, r in after] == [second] and end == live.path.stat().st_size
    assert after[0][0] == f"{live.path} (byte {offset})"
    assert journal.read(live.path, end) == ([], end)
    live.close()


def test_a_damaged_journal_salvages_the_highest_attempt_among_its_readable_lines(tmp_path):
    path = tmp_path / "damaged.jsonl"
    good = [json.dumps(journal.record("r1", a, "start", "", {})) for a in (2, 5)]
    other = json.dumps(journal.record("r2", 9, "start", "", {}))
    path.write_text("\n".join(["not json {", good[0], "\x00\x01", other, good[1], '{"attempt": 7}']) + "\n")
    assert journal.salvaged_attempt(path, "r1") == 5
    assert journal.salvaged_attempt(path, "r3") == 0


def test_ingest_checks_every_record_against_its_schema_before_applying_any(tmp_path):
    """A record that is not a valid one (here an evaluation whose returns are text) is refused by ingest itself,
    naming where it came from, and nothing of its batch lands."""
    from study.journal import records

    grid, store, _ = _grid_store(tmp_path)
    run = grid.runs[0]
    start = records.start(run.run_id, 1, host="h", pid=1, device="cpu", job_id=None, code_version="t",
                          run_dir=None, log_path=None)
    bad = records.evaluation(run.run_id, 1, 0, [1.0], [5])
    bad["value"]["returns"] = "lots"
    with pytest.raises(JournalError, match=r"^forged.jsonl \(byte 99\): "):
        store.ingest([("j", start), ("forged.jsonl (byte 99)", bad)])
    assert store.run_states([run.run_id])[run.run_id]["status"] == "pending" and reading.episodes(store).empty
