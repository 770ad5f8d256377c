"""Ingesting journal records into the database, idempotently.

Each record is keyed by ``(run_id, attempt, kind, key)``. Ingesting inserts what is missing and
checks that what exists holds equal values (NaN equals NaN); a record that disagrees with the
database raises :class:`JournalConflictError` naming both, and nothing of that batch is written.
The same function serves a run writing directly (one record at a time) and ``study sync``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from study import journal
from study.errors import DatabaseError, JournalConflictError
from study.store.models import (
    AugScheduleRow,
    CheckpointRow,
    EvalEpisodeRow,
    JournalProgressRow,
    ProbeResultRow,
    RunRow,
    TrainMetricRow,
)

Located = tuple[str, dict[str, Any]]  # (where the record came from, the record)


@dataclasses.dataclass
class IngestCounts:
    inserted: int = 0
    """Records that added or changed something."""
    present: int = 0
    """Records already in the database with equal values (or superseded by a later attempt)."""
    journals: int = 0
    skipped: int = 0
    """Journals unchanged since the last sync."""
    unknown: list[str] = dataclasses.field(default_factory=list)
    """Runs whose journals were left alone because the database does not hold them (another database's)."""

    def add(self, other: IngestCounts) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))  # ints add, lists extend


def ingest(store, records: Sequence[Located], attempts: int = 8) -> IngestCounts:
    """Apply ``records`` in one transaction."""
    return store.write(lambda s: _apply_all(s, records), attempts=attempts)


def sync(store, run_root: str | Path) -> IngestCounts:
    """Ingest every journal under ``run_root``; each journal's new part in one transaction."""
    total = IngestCounts()
    for path in journal.find(run_root):
        total.add(sync_one(store, path))
    return total


def sync_one(store, path: Path) -> IngestCounts:
    key = str(path.resolve())
    size = path.stat().st_size

    def work(s: Session) -> IngestCounts:
        progress = s.get(JournalProgressRow, key)
        if progress is not None and progress.bytes_done == size:
            return IngestCounts(journals=1, skipped=1)
        # A journal only grows; one that shrank was replaced, so it is read (and verified) from the start.
        offset = progress.bytes_done if progress is not None and progress.bytes_done < size else 0
        records, end = journal.read(path, offset)
        unknown = sorted({r["run_id"] for _, r in records} - set(s.scalars(
            select(RunRow.id).where(RunRow.id.in_({r["run_id"] for _, r in records})))))
        if unknown:  # not this database's run: nothing is lost, the journal stays for the right database
            return IngestCounts(journals=1, skipped=1, unknown=unknown)
        counts = _apply_all(s, records)
        counts.journals = 1
        run_id = records[0][1]["run_id"] if records else (progress.run_id if progress else "")
        if progress is None:
            s.add(JournalProgressRow(path=key, run_id=run_id, bytes_done=end, records=len(records),
                                     updated_at=_now()))
        else:
            progress.bytes_done, progress.updated_at = end, _now()
            progress.records = (progress.records if offset else 0) + len(records)
        return counts

    return store.write(work)


def _apply_all(s: Session, records: Iterable[Located]) -> IngestCounts:
    counts = IngestCounts()
    for where, rec in records:
        changed = _APPLY[rec["kind"]](s, _Ctx(s, where, rec))
        if changed:
            counts.inserted += 1
        else:
            counts.present += 1
        s.flush()
    return counts


class _Ctx:
    def __init__(self, s: Session, where: str, rec: dict[str, Any]):
        self.where, self.rec = where, rec
        self.run_id, self.attempt, self.key, self.value = rec["run_id"], rec["attempt"], rec["key"], rec["value"]
        self.run = s.get(RunRow, self.run_id)
        if self.run is None:
            raise DatabaseError(f"{where}: run {self.run_id} is not in the database: register its grid first "
                                "(study launch GRID, or study db load for exported studies)")

    def conflict(self, what: str, in_db: Any, in_journal: Any) -> JournalConflictError:
        return JournalConflictError(
            f"{self.where}: record (run {self.run_id}, attempt {self.attempt}, {self.rec['kind']}, key "
            f"{self.key!r}) disagrees with the database on {what}: database {in_db!r}, journal {in_journal!r}; "
            "nothing was overwritten")

    def check(self, what: str, in_db: Any, in_journal: Any) -> None:
        if not _same(in_db, in_journal):
            raise self.conflict(what, in_db, in_journal)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is b
        a, b = float(a), float(b)
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def _now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)


def _time(value: str | None) -> dt.datetime | None:
    return dt.datetime.fromisoformat(value) if value else None


def _start(s: Session, c: _Ctx) -> bool:
    v, run = c.value, c.run
    if "config" in v:
        c.check("config", json.loads(run.config), v["config"])
    if run.attempt > c.attempt:
        return False  # a later attempt exists: this start was applied before it
    if run.attempt == c.attempt:
        c.check("host", run.host, v["host"])
        c.check("pid", run.pid, v["pid"])
        c.check("started_at", run.started_at, _time(v["started_at"]))
        return False
    run.attempt, run.status = c.attempt, "running"
    run.host, run.pid, run.device, run.job_id = v["host"], v["pid"], v["device"], v.get("job_id")
    run.code_version, run.run_dir, run.log_path = v["code_version"], v.get("run_dir"), v.get("log_path")
    run.started_at, run.finished_at, run.error, run.frames_done = _time(v["started_at"]), None, None, 0
    run.wall_seconds = None
    return True


def _current(c: _Ctx) -> bool:
    """Whether the record belongs to the run's current attempt (False: an earlier, superseded one)."""
    if c.run.attempt < c.attempt:
        raise DatabaseError(f"{c.where}: {c.rec['kind']} of attempt {c.attempt} of run {c.run_id} comes before "
                            f"its start (the database is at attempt {c.run.attempt}): is the journal truncated?")
    return c.run.attempt == c.attempt


def _finish(s: Session, c: _Ctx) -> bool:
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


def _fail(s: Session, c: _Ctx) -> bool:
    if not _current(c):
        return False
    run, v = c.run, c.value
    if run.status == "done":
        raise c.conflict("status", "done", v["status"])
    if run.status == v["status"] and run.error == v["error"]:
        return False
    run.status, run.error, run.finished_at = v["status"], v["error"], _time(v["finished_at"])
    return True


def _eval(s: Session, c: _Ctx) -> bool:
    frame = int(c.key)
    returns, lengths = c.value["returns"], c.value["lengths"]
    existing = {r.episode: r for r in s.scalars(select(EvalEpisodeRow).where(
        EvalEpisodeRow.run_id == c.run_id, EvalEpisodeRow.attempt == c.attempt, EvalEpisodeRow.frame == frame))}
    if set(existing) - set(range(len(returns))):
        raise c.conflict("episodes", sorted(existing), list(range(len(returns))))
    changed = False
    for i, (ret, length) in enumerate(zip(returns, lengths, strict=True)):
        row = existing.get(i)
        if row is None:
            s.add(EvalEpisodeRow(run_id=c.run_id, attempt=c.attempt, frame=frame, episode=i,
                                 episode_return=float(ret), length=int(length)))
            changed = True
        else:
            c.check(f"episode {i} return", row.episode_return, float(ret))
            c.check(f"episode {i} length", row.length, int(length))
    if c.run.attempt == c.attempt and c.run.frames_done < frame:
        c.run.frames_done = frame
        changed = True
    return changed


def _metrics(s: Session, c: _Ctx) -> bool:
    frame = int(c.key)
    existing = {r.name: r for r in s.scalars(select(TrainMetricRow).where(
        TrainMetricRow.run_id == c.run_id, TrainMetricRow.attempt == c.attempt, TrainMetricRow.frame == frame))}
    changed = False
    for name, value in c.value.items():
        if name in existing:
            c.check(f"metric {name}", existing[name].value, float(value))
        else:
            s.add(TrainMetricRow(run_id=c.run_id, attempt=c.attempt, frame=frame, name=name, value=float(value)))
            changed = True
    return changed


def _schedule(s: Session, c: _Ctx) -> bool:
    row = s.scalar(select(AugScheduleRow).where(AugScheduleRow.run_id == c.run_id,
                                                AugScheduleRow.attempt == c.attempt,
                                                AugScheduleRow.step == int(c.key)))
    if row is not None:
        c.check("op", row.op, c.value["op"])
        return False
    s.add(AugScheduleRow(run_id=c.run_id, attempt=c.attempt, step=int(c.key), op=c.value["op"]))
    return True


def _checkpoint(s: Session, c: _Ctx) -> bool:
    row = s.scalar(select(CheckpointRow).where(CheckpointRow.run_id == c.run_id,
                                               CheckpointRow.attempt == c.attempt,
                                               CheckpointRow.frame == int(c.key)))
    v = c.value
    if row is not None:
        c.check("step", row.step, v["step"])
        c.check("path", row.path, v["path"])
        return False
    s.add(CheckpointRow(run_id=c.run_id, attempt=c.attempt, frame=int(c.key), step=v["step"], path=v["path"],
                        created_at=_time(v["created_at"])))
    return True


def probe_key(frame: int, op_spec: dict[str, Any], strength: float) -> str:
    return f"{frame}:{json.dumps(op_spec, sort_keys=True)}:{float(strength)!r}"


def _probe(s: Session, c: _Ctx) -> bool:
    v = c.value
    spec = json.dumps(v["op_spec"], sort_keys=True)
    existing = {r.episode: r for r in s.scalars(select(ProbeResultRow).where(
        ProbeResultRow.run_id == c.run_id, ProbeResultRow.attempt == c.attempt,
        ProbeResultRow.frame == v["frame"], ProbeResultRow.op_spec == spec,
        ProbeResultRow.strength == float(v["strength"])))}
    changed = False
    for i, ret in enumerate(v["returns"]):
        if i in existing:
            c.check(f"probe episode {i} return", existing[i].episode_return, float(ret))
        else:
            s.add(ProbeResultRow(run_id=c.run_id, attempt=c.attempt, frame=v["frame"], op=v["op_spec"]["name"],
                                 op_spec=spec, strength=float(v["strength"]), episode=i,
                                 episode_return=float(ret), created_at=_time(v["created_at"])))
            changed = True
    return changed


_APPLY = {"start": _start, "finish": _finish, "fail": _fail, "eval": _eval, "metrics": _metrics,
          "schedule": _schedule, "checkpoint": _checkpoint, "probe": _probe}
assert set(_APPLY) == set(journal.KINDS)
