"""Landing a batch of journal records (study/store/landing.py), in-process on a real SQLite file: what a resume in the
same batch replaces, and that every record of a batch is counted once."""

from __future__ import annotations

import pytest

from study.grid import parse_grid
from study.journal import records
from study.store import Store, reading
from tests.study.grid.test_grid import MICRO

WHERE = {"host": "h", "pid": 1, "device": "cpu", "job_id": None, "code_version": "t", "run_dir": None, "log_path": None}


@pytest.fixture
def store_and_run(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'landing.db'}", migrate=True)
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    yield store, grid.runs[0].run_id
    store.close()


def _returns(store: Store) -> dict[int, list[float]]:
    frame = reading.episodes(store, "micro")
    return {int(f): group["return"].tolist() for f, group in frame.groupby("frame")}


def test_results_past_the_checkpoint_a_later_resume_restarts_from_are_replaced_and_counted_present(store_and_run):
    """A journal as a sync reads it: a job checkpoints at frame 1000, evaluates at 1500 and 2000, dies; a job resumes
    the attempt from frame 2000's checkpoint, dies again; another resumes from frame 1000's (the one of the two that
    survived). Only what the last job wrote past frame 1000 counts: the dead jobs' evaluations at 1500 and 2000 would
    be results no finished attempt stands behind. The evaluation at the checkpoint's own frame stays. Each of the
    batch's 12 records is counted once, the 4 replaced ones as already present."""
    store, rid = store_and_run
    batch = [records.start(rid, 1, **WHERE),
             records.evaluation(rid, 1, 1000, [10.0], [5]),
             records.checkpoint(rid, 1, 1000, 500, "/c/1000.pt"),
             records.evaluation(rid, 1, 1500, [90.0], [5]),  # past 1000: replaced (by the second resume's 1000)
             records.metrics(rid, 1, 2000, {"loss": 9.0}),  # replaced
             records.evaluation(rid, 1, 2000, [99.0], [5]),  # replaced
             records.resume(rid, 1, frame=2000, step=1000, **WHERE),
             records.evaluation(rid, 1, 2000, [98.0], [5]),  # past 1000 as well: replaced
             records.resume(rid, 1, frame=1000, step=500, **WHERE),
             records.evaluation(rid, 1, 1500, [15.0], [5]),
             records.evaluation(rid, 1, 2000, [20.0], [5]),
             records.finish(rid, 1, frames=2000, wall_seconds=1.0)]
    counts = store.ingest([("journal", r) for r in batch])
    assert _returns(store) == {1000: [10.0], 1500: [15.0], 2000: [20.0]}
    assert reading.train_metrics(store, "micro", None).empty
    assert (counts.inserted, counts.present, counts.stale) == (8, 4, [])


def test_a_journal_that_ends_in_a_resume_lands_nothing_past_its_checkpoint(store_and_run):
    """A live run that has just resumed: its journal's last line is the resume; the dead job's evaluation past the
    checkpoint does not land."""
    store, rid = store_and_run
    batch = [records.start(rid, 1, **WHERE), records.checkpoint(rid, 1, 1000, 500, "/c/1000.pt"),
             records.evaluation(rid, 1, 2000, [99.0], [5]), records.resume(rid, 1, frame=1000, step=500, **WHERE)]
    counts = store.ingest([("journal", r) for r in batch])
    assert _returns(store) == {}
    assert (counts.inserted, counts.present) == (3, 1)


def test_a_resume_replaces_only_its_own_attempts_results(store_and_run):
    """Attempt 1 failed after evaluating at 2000; attempt 2 resumes from 1000 in the same batch: attempt 1's
    evaluation is attempt 1's, not replaced (a later attempt's resume does not reach back into an earlier one)."""
    store, rid = store_and_run
    batch = [records.start(rid, 1, **WHERE), records.evaluation(rid, 1, 2000, [99.0], [5]),
             records.fail(rid, 1, error="lost", status="preempted"),
             records.start(rid, 2, **WHERE), records.resume(rid, 2, frame=1000, step=500, **WHERE)]
    counts = store.ingest([("journal", r) for r in batch])
    assert (counts.inserted, counts.present) == (5, 0)


def _metric_frames(store: Store) -> list[int]:
    return sorted(int(f) for f in reading.train_metrics(store, "micro", None).frame)


def test_a_resume_in_a_later_batch_deletes_the_results_past_its_checkpoint_and_keeps_those_at_it(store_and_run):
    """A sync landed the dead job's results; the resumed job's first record arrives in a later batch. Results past
    the checkpoint's frame go (the resumed job writes them again); those at the checkpoint's frame stay."""
    store, rid = store_and_run
    store.ingest([("journal", r) for r in (
        records.start(rid, 1, **WHERE), records.evaluation(rid, 1, 1000, [10.0], [5]),
        records.metrics(rid, 1, 1000, {"loss": 1.0}), records.checkpoint(rid, 1, 1000, 500, "/c/1000.pt"),
        records.evaluation(rid, 1, 2000, [99.0], [5]), records.metrics(rid, 1, 2000, {"loss": 9.0}))])
    store.ingest([("journal", records.resume(rid, 1, frame=1000, step=500, **WHERE, resumed_at="2026-01-31T12:00:00"))])
    assert _returns(store) == {1000: [10.0]} and _metric_frames(store) == [1000]
    assert store.checkpoints(rid).path.tolist() == ["/c/1000.pt"]


def test_a_resume_read_again_deletes_nothing_the_resumed_job_wrote_since(store_and_run):
    """A sync that read the journal before the resumed job went on lands its resume again after the job wrote
    an evaluation past the checkpoint: the resume, applied once already, deletes nothing."""
    store, rid = store_and_run
    head = [records.start(rid, 1, **WHERE), records.checkpoint(rid, 1, 1000, 500, "/c/1000.pt"),
            records.resume(rid, 1, frame=1000, step=500, **WHERE, resumed_at="2026-01-31T12:00:00")]
    store.ingest([("journal", r) for r in head])
    store.ingest([("direct", records.evaluation(rid, 1, 2000, [20.0], [5]))])  # the live job, straight in
    counts = store.ingest([("journal", r) for r in head])
    assert _returns(store) == {2000: [20.0]}
    assert (counts.inserted, counts.present) == (0, 3)


def test_an_evaluation_with_fewer_episodes_than_landed_is_a_conflict_and_changes_nothing(store_and_run):
    from study.errors import JournalConflictError

    store, rid = store_and_run
    store.ingest([("journal", records.start(rid, 1, **WHERE)),
                  ("journal", records.evaluation(rid, 1, 1000, [10.0, 11.0], [5, 5]))])
    with pytest.raises(JournalConflictError, match="disagrees with the database on episodes"):
        store.ingest([("edited", records.evaluation(rid, 1, 1000, [10.0], [5]))])
    assert _returns(store) == {1000: [10.0, 11.0]}


def test_a_failure_without_an_error_message_marks_the_attempt_failed_once(store_and_run):
    store, rid = store_and_run
    store.ingest([("journal", records.start(rid, 1, **WHERE))])
    fail = records.fail(rid, 1, error=None, status="preempted")
    assert store.ingest([("journal", fail)]).inserted == 1
    assert store.run_states([rid])[rid]["status"] == "preempted"
    assert (store.ingest([("journal", fail)]).inserted, store.ingest([("journal", fail)]).present) == (0, 1)
