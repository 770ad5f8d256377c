"""What each kind of journal record does to a run's rows (see :mod:`study.store.landing`): a start begins an
attempt (:func:`_begin_attempt`, the one place one begins), a resume continues it from its checkpoint, a finish or
a fail ends it; the results (evaluations, metrics, schedule, checkpoints, probes) land under their attempt.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from typing import Any

from sqlalchemy import delete, update
from sqlalchemy.orm import Session

from study import journal
from study.clock import utcnow
from study.errors import JournalConflictError, RecordError
from study.journal import fields
from study.journal import records as schemas
from study.store.models import AugScheduleRow, CheckpointRow, EvalEpisodeRow, RunRow, TrainMetricRow


def _json_or_none(value: Any) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True)


def _time(value: str | None) -> dt.datetime | None:
    return fields.utc_naive(value) if value else None


def _start(s: Session, c: Context) -> bool:
    v, run = c.value, c.run
    if "config" in v:
        c.check("config", json.loads(run.config), v["config"])
    if run.attempt > c.attempt:
        return False  # a later attempt exists: this start was applied before it
    if run.attempt == c.attempt:  # host and pid may since have changed with a resume; the start time not
        c.check("started_at", run.started_at, _time(v["started_at"]))
        return False
    _begin_attempt(run, c.attempt, v, c.rec.get("claim"))
    return True


def _begin_attempt(run: RunRow, attempt: int, start: dict[str, Any], claim: str | None) -> None:
    """Attempt ``attempt`` of ``run`` begins as its start record's value ``start`` says: the one place an attempt
    begins (a job's start record, landed); nothing of an earlier attempt's end or progress is left on the run."""
    run.attempt = attempt
    _run_at(run, start, claim)
    run.started_at, run.frames_done, run.wall_seconds, run.resumed_at = _time(start["started_at"]), 0, None, None


def _run_at(run: RunRow, placement: dict[str, Any], claim: str | None) -> None:
    """``run`` is running where a start or resume record's ``placement`` says (its host, process, device, job,
    code, folder, log and runtime), under ``claim``, with no end or error yet."""
    run.status, run.host, run.pid, run.device = "running", placement["host"], placement["pid"], placement["device"]
    run.job_id, run.code_version = placement.get("job_id"), placement["code_version"]
    run.run_dir, run.log_path = placement.get("run_dir"), placement.get("log_path")
    run.runtime = _json_or_none(placement.get("runtime"))
    run.finished_at, run.error, run.claim = None, None, claim


def _resume(s: Session, c: Context) -> bool:
    """The attempt continues from its checkpoint at ``frame`` (agent step ``step``).

    Results of this attempt past the checkpoint came from the process that died; the resumed process
    writes them again from the checkpoint's state, so they are deleted here and re-ingested after.
    A resume is applied once: ``runs.resumed_at`` holds the time of the last one applied to the attempt,
    and one no later than it (read again by a sync while the resumed run writes on) deletes nothing,
    for the rows past its checkpoint may be the live run's, written after the sync read the journal.
    """
    v, run = c.value, c.run
    _within_budget(c, v["frame"])
    if run.attempt > c.attempt:
        return False  # a later attempt exists
    if run.attempt < c.attempt:
        raise RecordError(f"{c.where}: resume of attempt {c.attempt} of run {c.run_id} before its start")
    resumed = _time(v.get("resumed_at"))
    if resumed is not None and run.resumed_at is not None and resumed <= run.resumed_at:
        return False  # applied before (or superseded by a later resume of the attempt)
    if run.status == "done":
        raise c.conflict("status", "done", "resumed")
    c.batch.forget(c.run_id)
    for model, column, bound in ((EvalEpisodeRow, EvalEpisodeRow.frame, v["frame"] + 1),
                                 (TrainMetricRow, TrainMetricRow.frame, v["frame"] + 1),
                                 (CheckpointRow, CheckpointRow.frame, v["frame"] + 1),
                                 (AugScheduleRow, AugScheduleRow.step, v["step"])):
        s.execute(delete(model).where(model.run_id == c.run_id, model.attempt == c.attempt, column >= bound))
    _run_at(run, v, c.rec.get("claim"))
    run.frames_done, run.resumed_at = v["frame"], resumed
    return True


def _current(c: Context) -> bool:
    """Whether the record belongs to the run's current attempt (False: an earlier, superseded one)."""
    _landing(c)
    return c.run.attempt == c.attempt


def _landing(c: Context, frame: int | None = None) -> None:
    """A result belongs to an attempt that has started, lies within the run's budget of frames, and a finished
    attempt takes none past its end."""
    _within_budget(c, frame)
    if c.run.attempt < c.attempt:
        raise RecordError(f"{c.where}: {c.rec['kind']} of attempt {c.attempt} of run {c.run_id} comes before "
                            f"its start (the database is at attempt {c.run.attempt}): is the journal truncated "
                            "or edited?")
    if (frame is not None and c.run.attempt == c.attempt and c.run.status == "done"
            and frame > c.run.frames_done):
        raise c.conflict("frames", f"done at frame {c.run.frames_done}", f"{c.rec['kind']} at frame {frame}")


def _within_budget(c: Context, frame: int | None) -> None:
    if frame is not None and frame > c.run.train_frames:
        raise RecordError(f"{c.where}: {c.rec['kind']} of run {c.run_id} at frame {frame:,}, past the run's budget "
                            f"of {c.run.train_frames:,} frames: not this run's result")


def _finish(s: Session, c: Context) -> bool:
    _within_budget(c, c.value["frames"])
    if not _current(c):
        return False
    run, v = c.run, c.value
    if run.status == "done":
        c.check("frames_done", run.frames_done, v["frames"])
        c.check("wall_seconds", run.wall_seconds, v["wall_seconds"])
        return False
    run.status, run.frames_done, run.wall_seconds = "done", v["frames"], v["wall_seconds"]
    run.finished_at, run.error = _time(v["finished_at"]), None
    return True


def _fail(s: Session, c: Context) -> bool:
    if not _current(c):
        return False
    run, v = c.run, c.value
    if run.status == "done":
        raise c.conflict("status", "done", v["status"])
    if run.status == v["status"] and run.error == v["error"]:
        return False
    run.status, run.error, run.finished_at = v["status"], v["error"], _time(v["finished_at"])
    return True


def _nan(value: float) -> float | None:
    """NaN as the database holds it (NULL), for Core inserts that bypass the ORM's NaNFloat."""
    return None if math.isnan(value) else value


def _db_float(value: float | None) -> float:
    return math.nan if value is None else value


def _eval(s: Session, c: Context) -> bool:
    frame = int(c.key)
    _landing(c, frame)
    returns, lengths = c.value["returns"], c.value["lengths"]
    existing = c.rows(frame)
    if set(existing) - set(range(len(returns))):
        raise c.conflict("episodes", sorted(existing), list(range(len(returns))))
    changed = False
    for i, (ret, length) in enumerate(zip(returns, lengths, strict=True)):
        if i in existing:
            c.check(f"episode {i} return", _db_float(existing[i][0]), float(ret))
            c.check(f"episode {i} length", existing[i][1], int(length))
        else:
            c.insert(existing, i, frame=frame, episode=i, **{"return": _nan(float(ret))}, length=int(length))
            changed = True
    return _advance(c, frame) or changed


def _metrics(s: Session, c: Context) -> bool:
    frame = int(c.key)
    _landing(c, frame)
    existing = c.rows(frame)
    changed = False
    for name, value in c.value.items():
        if name in existing:
            c.check(f"metric {name}", _db_float(existing[name][0]), float(value))
        else:
            c.insert(existing, name, frame=frame, name=name, value=_nan(float(value)))
            changed = True
    return _advance(c, frame) or changed


def _advance(c: Context, frame: int) -> bool:
    """A result of the current attempt at ``frame`` moves the run's frames done there (its latest record, not
    only its last evaluation: a training episode's metrics say how far it has got between evaluations)."""
    if c.run.attempt == c.attempt and c.run.frames_done < frame:
        c.run.frames_done = frame
        return True
    return False


def _schedule(s: Session, c: Context) -> bool:
    _landing(c)
    existing = c.rows(int(c.key))
    if None in existing:
        c.check("op", existing[None][0], c.value["op"])
        return False
    c.insert(existing, None, step=int(c.key), op=c.value["op"])
    return True


def _checkpoint(s: Session, c: Context) -> bool:
    v = c.value
    _landing(c, int(c.key))
    existing = c.rows(int(c.key))
    kind = v.get("purpose", "resume")  # journals before schema 6 name none: resume checkpoints
    if None in existing:
        c.check("step", existing[None][0], v["step"])
        c.check("path", existing[None][1], v["path"])
        c.check("kind", existing[None][2], kind)
        return False
    c.insert(existing, None, frame=int(c.key), step=v["step"], path=v["path"], kind=kind, bytes=v.get("bytes"),
             created_at=_time(v["created_at"]))
    return True


def _release(s: Session, c: Context) -> bool:
    """The run's checkpoint files of one kind were deleted: its rows of this attempt and earlier ones say when."""
    _landing(c)
    c.batch.flush()  # the checkpoint rows of this batch first
    result = s.execute(update(CheckpointRow).where(
        CheckpointRow.run_id == c.run_id, CheckpointRow.attempt <= c.attempt, CheckpointRow.kind == c.key,
        CheckpointRow.deleted_at.is_(None)).values(deleted_at=_time(c.value["released_at"]) or utcnow()))
    return result.rowcount > 0


def _probe(s: Session, c: Context) -> bool:
    v = c.value
    _landing(c)
    _within_budget(c, v["frame"])
    spec, strength = json.dumps(v["op_spec"], sort_keys=True), float(v["strength"])
    existing = c.rows(v["frame"], spec, strength)
    changed = False
    for i, ret in enumerate(v["returns"]):
        if i in existing:
            c.check(f"probe episode {i} return", _db_float(existing[i][0]), float(ret))
        else:
            c.insert(existing, i, frame=v["frame"], op=v["op_spec"]["name"], op_spec=spec, strength=strength,
                     episode=i, **{"return": _nan(float(ret))}, created_at=_time(v["created_at"]))
            changed = True
    return changed


APPLY = {"start": _start, "resume": _resume, "finish": _finish, "fail": _fail, "eval": _eval, "metrics": _metrics,
          "schedule": _schedule, "checkpoint": _checkpoint, "probe": _probe, "release": _release}
assert set(APPLY) == set(journal.KINDS) == set(schemas.SCHEMAS)


class Context:
    """One record being landed: where it came from, the record, its run's row, and the batch it lands in."""

    def __init__(self, batch: Any, where: str, rec: dict[str, Any]):  # batch: study.store.landing._Batch
        self.batch, self.where, self.rec = batch, where, rec
        self.run_id, self.attempt, self.key, self.value = rec["run_id"], rec["attempt"], rec["key"], rec["value"]
        self.run = batch.run(self.run_id)
        if self.run is None:
            raise RecordError(f"{where}: run {self.run_id} is not in the database: register its grid first "
                              "(study launch GRID, or study db load for exported studies)")

    def conflict(self, what: str, in_db: Any, in_journal: Any) -> JournalConflictError:
        return JournalConflictError(
            f"{self.where}: record (run {self.run_id}, attempt {self.attempt}, {self.rec['kind']}, key "
            f"{self.key!r}) disagrees with the database on {what}: database {in_db!r}, journal {in_journal!r}; "
            "nothing was overwritten")

    def check(self, what: str, in_db: Any, in_journal: Any) -> None:
        if not _same(in_db, in_journal):
            raise self.conflict(what, in_db, in_journal)

    def rows(self, *key) -> dict:
        return self.batch.existing(self.rec["kind"], self.run_id, self.attempt, key)

    def insert(self, entry: dict, sub: Any, **values: Any) -> None:
        self.batch.insert(self.rec["kind"], entry, sub, {"run_id": self.run_id, "attempt": self.attempt, **values})


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is b
        a, b = float(a), float(b)
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b
