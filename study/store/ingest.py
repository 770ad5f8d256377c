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
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sqlalchemy import delete, insert, select, update
from sqlalchemy.orm import Session

from study import journal
from study.clock import utcnow
from study.errors import DatabaseError, JournalConflictError, JournalError, ValueRefusedError
from study.journal import fields
from study.journal import records as schemas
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
    """Journals not read: unchanged since the last sync (:attr:`unchanged`), or left alone (:attr:`unknown`,
    :attr:`foreign`)."""
    unchanged: int = 0
    """Journals skipped because they are unchanged since the last sync (all of them landed already)."""
    unknown: list[str] = dataclasses.field(default_factory=list)
    """Runs whose journals were left alone because the database does not hold them (another database's)."""
    foreign: list[str] = dataclasses.field(default_factory=list)
    """Journals left alone because a run of another database wrote them (its id in their start records)."""
    stale: list[str] = dataclasses.field(default_factory=list)
    """Records refused, each with where and why: written under a claim another job's start or resume of the
    attempt had taken over (a job that lost its claim and wrote on): the attempt's results are the new job's."""
    set_aside: list[str] = dataclasses.field(default_factory=list)
    """Journals not ingested, each with where and why (malformed, disagreeing, not a regular file): the
    other journals land all the same; the journal stays where it is for a person to look at."""

    def add(self, other: IngestCounts) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))  # ints add, lists extend


def ingest(store, records: Sequence[Located], attempts: int = 8) -> IngestCounts:
    """Apply ``records`` in one transaction."""
    return store.write(lambda s: apply_records(s, records), attempts=attempts)


def sync(store, run_root: str | Path) -> IngestCounts:
    """Ingest every journal under ``run_root``; each journal's new part in one transaction."""
    total = IngestCounts()
    with store.session() as s:
        done = {path: (size, head) for path, size, head in s.execute(
            select(JournalProgressRow.path, JournalProgressRow.bytes_done, JournalProgressRow.head))}
    root = Path(run_root).resolve()
    for link in journal.links(run_root):  # not followed: a run's results live inside the run root
        total.set_aside.append(f"{link}: a link to {link.resolve()}, not a folder inside the run root {root}: its "
                               "journals are not read; move the folder into the run root in its place")
    for path in journal.find(run_root):
        if not _regular_inside(path, root):  # a FIFO would hang the read, a link could lead anywhere
            total.set_aside.append(f"{path}: not a regular file inside the run root {root}")
            continue
        if len(str(path.resolve())) > JOURNAL_PATH_MAX:
            total.set_aside.append(f"{path}: a path of {len(str(path.resolve())):,} characters, over the "
                                   f"{JOURNAL_PATH_MAX:,} the database keeps: give the runs a shorter --run-root")
            continue
        size, head = done.get(str(path.resolve()), (None, None))
        if size == path.stat().st_size and head in (None, journal.head(path)):
            total.add(IngestCounts(journals=1, skipped=1, unchanged=1))  # unchanged: only its first line read
            continue
        try:
            total.add(sync_one(store, path))
        except ValueRefusedError as e:  # a value of this journal's, not the database's trouble
            total.add(IngestCounts(journals=1, set_aside=[f"{path}: {e}"]))
        except (JournalError, DatabaseError) as e:
            if not str(e).startswith(str(path)):
                raise  # the database's trouble (locked, unreachable), not this journal's
            total.add(IngestCounts(journals=1, set_aside=[str(e)]))
    return total


def _regular_inside(path: Path, root: Path) -> bool:
    try:
        return stat.S_ISREG(path.lstat().st_mode) and root in path.resolve().parents
    except OSError:
        return False


JOURNAL_PATH_MAX = JournalProgressRow.path.type.length
"""The longest journal path the database keeps (journal_progress.path)."""
JOURNAL_RACES = 3
"""Times a journal's landing runs again after another one (a second launcher's sync, a run closing) inserted
its progress row first: the next try reads that row and lands only what is still missing."""


def mark_synced(store, path: Path, run_id: str, records: int) -> None:
    """Record that all of journal ``path`` is in the database (a run that wrote every record directly)."""
    key, size, head = str(path.resolve()), path.stat().st_size, journal.head(path)

    def work(s: Session) -> None:
        row = s.get(JournalProgressRow, key)
        if row is None:
            s.add(JournalProgressRow(path=key, run_id=run_id, bytes_done=size, records=records, updated_at=utcnow(),
                                     head=head))
        else:
            row.run_id, row.bytes_done, row.records, row.updated_at, row.head = run_id, size, records, utcnow(), head

    store.write(work, races=JOURNAL_RACES)


def sync_one(store, path: Path) -> IngestCounts:
    key = str(path.resolve())
    size, head = path.stat().st_size, journal.head(path)
    ours = store.database_id

    def work(s: Session) -> IngestCounts:
        progress = s.get(JournalProgressRow, key)
        same = progress is not None and progress.head in (None, head)  # None: a row older than schema 7
        if same and progress.bytes_done == size:
            return IngestCounts(journals=1, skipped=1, unchanged=1)
        # A journal only grows and keeps its first record; one that shrank, begins otherwise or no longer has a
        # line starting where the last read stopped was replaced, so it is read (and verified) from the start.
        grown = same and progress.bytes_done < size and journal.continues_at(path, progress.bytes_done)
        offset = progress.bytes_done if grown else 0
        records, end = journal.read(path, offset)
        _refuse_records_of_other_runs(path, records)
        foreign = journal.databases_of(rec for _, rec in records) - {ours}
        if foreign:  # another database's run wrote it (same run ids: one grid, two databases): not ours to land
            return IngestCounts(journals=1, skipped=1, foreign=[
                f"{path}: written for the results database {sorted(foreign)[0]}, not this one ({ours})"])
        unknown = sorted({r["run_id"] for _, r in records} - set(s.scalars(
            select(RunRow.id).where(RunRow.id.in_({r["run_id"] for _, r in records})))))
        if unknown:  # not this database's run: nothing is lost, the journal stays for the right database
            return IngestCounts(journals=1, skipped=1, unknown=unknown)
        counts = apply_records(s, records)
        counts.journals = 1
        if not records and progress is None:
            return counts  # an empty journal: nothing to remember
        run_id = records[0][1]["run_id"] if records else progress.run_id
        if progress is None:
            s.add(JournalProgressRow(path=key, run_id=run_id, bytes_done=end, records=len(records),
                                     updated_at=utcnow(), head=head))
        else:
            progress.bytes_done, progress.updated_at, progress.head = end, utcnow(), head
            progress.records = (progress.records if offset else 0) + len(records)
        return counts

    return store.write(work, races=JOURNAL_RACES)


def _refuse_records_of_other_runs(path: Path, records: Sequence[Located]) -> None:
    """A record belongs where it was written: a journal in run A's folder (named by its run id) holds A's records
    only; one of another run (copied or edited in) would make that run's results, and its folder, this one's."""
    folder = path.parent.name
    for where, rec in records:
        if rec["run_id"] != folder:
            raise JournalError(f"{where}: a record of run {rec['run_id']} in the folder of run {folder}: a journal "
                               "holds its own run's records only (copied or edited?); set aside, nothing of it landed")


PRELOAD_ABOVE = 20
"""Batches of more records than this load each run's existing rows at once instead of one query per record."""


def _superseded(records: Sequence[Located]) -> set[int]:
    """Indices of records that a later ``resume`` of the same attempt replaces (results past its checkpoint)."""
    out: set[int] = set()
    resumes: dict[tuple[str, int], tuple[int, int]] = {}  # (run, attempt) -> (frame, step) of the latest resume
    for i in range(len(records) - 1, -1, -1):
        rec = records[i][1]
        scope = (rec["run_id"], rec["attempt"])
        if rec["kind"] == "resume":
            frame, step = resumes.get(scope, (rec["value"]["frame"], rec["value"]["step"]))
            resumes[scope] = (min(frame, rec["value"]["frame"]), min(step, rec["value"]["step"]))
        elif scope in resumes and _after(rec["kind"], rec["key"], *resumes[scope]):
            out.add(i)
    return out


def _after(kind: str, key: Any, frame: int, step: int) -> bool:
    if kind in ("eval", "metrics", "checkpoint"):
        return int(key) > frame
    return kind == "schedule" and int(key) >= step


def apply_records(s: Session, records: Sequence[Located]) -> IngestCounts:
    """Apply ``records`` in session ``s`` (the caller's transaction); each is checked against its schema first."""
    counts = IngestCounts()
    batch = _Batch(s, preload=len(records) > PRELOAD_ABOVE)
    for where, rec in records:
        schemas.check(where, rec)
    superseded = _superseded(records)
    claims: dict[tuple[str, int], str | None] = {}  # (run, attempt) -> the claim in force at this record
    for i, (where, rec) in enumerate(records):
        if i in superseded:  # written by a process that died after its checkpoint; rewritten after the resume
            counts.present += 1
            continue
        ctx = _Ctx(batch, where, rec)
        stale = _stale_claim(ctx, claims)
        if stale:
            counts.stale.append(stale)
            continue
        changed = _APPLY[rec["kind"]](s, ctx)
        if changed:
            counts.inserted += 1
        else:
            counts.present += 1
    batch.flush()
    return counts


def _stale_claim(c: _Ctx, claims: dict[tuple[str, int], str | None]) -> str | None:
    """Why record ``c`` is refused, or None: it was written under a claim that is no longer the attempt's (a
    later start or resume of the attempt, in this batch or in the database, came under another claim).
    Records without a claim (older journals, exports, imports) and attempts never claimed are not checked."""
    scope, claim = (c.run_id, c.attempt), c.rec.get("claim")
    if c.rec["kind"] in ("start", "resume"):
        claims[scope] = claim
        return None
    in_force = claims.get(scope, c.run.claim if c.run.attempt == c.attempt else None)
    if claim is None or in_force is None or claim == in_force:
        return None
    return (f"{c.where}: {c.rec['kind']} record of run {c.run_id} attempt {c.attempt} written under claim "
            f"{claim}, but the attempt went on under claim {in_force} (its latest start or resume): a job that "
            "had lost its claim wrote it; not landed")


# Per result kind: its table, the journal key's columns, and the columns of one row's sub-key and values.
_TABLES = {
    "eval": (EvalEpisodeRow, ("frame",), "episode", ("return", "length")),
    "metrics": (TrainMetricRow, ("frame",), "name", ("value",)),
    "schedule": (AugScheduleRow, ("step",), None, ("op",)),
    "checkpoint": (CheckpointRow, ("frame",), None, ("step", "path", "kind")),
    "probe": (ProbeResultRow, ("frame", "op_spec", "strength"), "episode", ("return",)),
}


class _Batch:
    """Existing result rows, loaded per run (big batches) or per key (single records), and pending inserts."""

    def __init__(self, s: Session, preload: bool):
        self.s, self.preload = s, preload
        self.runs: dict[str, RunRow | None] = {}
        self.rows: dict[tuple, dict] = {}  # (kind, run_id, attempt, *key) -> {sub-key: values tuple}
        self.loaded: set[tuple] = set()
        self.inserts: dict[str, list[dict[str, Any]]] = {}

    def run(self, run_id: str) -> RunRow | None:
        if run_id not in self.runs:
            self.runs[run_id] = self.s.get(RunRow, run_id)
        return self.runs[run_id]

    def existing(self, kind: str, run_id: str, attempt: int, key: tuple) -> dict:
        model, key_cols, sub_col, value_cols = _TABLES[kind]
        table = model.__table__
        scope = (kind, run_id) if self.preload else (kind, run_id, attempt, *key)
        if scope not in self.loaded:
            self.loaded.add(scope)
            q = select(table).where(table.c.run_id == run_id)
            if not self.preload:
                q = q.where(table.c.attempt == attempt, *(table.c[c] == v for c, v in zip(key_cols, key, strict=True)))
            for row in self.s.execute(q).mappings():
                entry = self.rows.setdefault((kind, run_id, row["attempt"], *(row[c] for c in key_cols)), {})
                entry[row[sub_col] if sub_col else None] = tuple(row[c] for c in value_cols)
        return self.rows.setdefault((kind, run_id, attempt, *key), {})

    def insert(self, kind: str, entry: dict, sub: Any, values: dict[str, Any]) -> None:
        entry[sub] = tuple(values[c] for c in _TABLES[kind][3])
        self.inserts.setdefault(kind, []).append(values)

    def forget(self, run_id: str) -> None:
        """Drop cached rows of ``run_id`` (after rows were deleted), so they are read again."""
        self.flush()
        self.rows = {k: v for k, v in self.rows.items() if k[1] != run_id}
        self.loaded = {k for k in self.loaded if k[1] != run_id}

    def flush(self) -> None:
        for kind, rows in self.inserts.items():
            for i in range(0, len(rows), 1000):
                self.s.execute(insert(_TABLES[kind][0].__table__), rows[i:i + 1000])
        self.inserts.clear()


class _Ctx:
    def __init__(self, batch: _Batch, where: str, rec: dict[str, Any]):
        self.batch, self.where, self.rec = batch, where, rec
        self.run_id, self.attempt, self.key, self.value = rec["run_id"], rec["attempt"], rec["key"], rec["value"]
        self.run = batch.run(self.run_id)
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


def _json_or_none(value: Any) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True)


def _time(value: str | None) -> dt.datetime | None:
    return fields.utc_naive(value) if value else None


def _start(s: Session, c: _Ctx) -> bool:
    v, run = c.value, c.run
    if "config" in v:
        c.check("config", json.loads(run.config), v["config"])
    if run.attempt > c.attempt:
        return False  # a later attempt exists: this start was applied before it
    if run.attempt == c.attempt:  # host and pid may since have changed with a resume; the start time not
        c.check("started_at", run.started_at, _time(v["started_at"]))
        return False
    run.attempt, run.status = c.attempt, "running"
    run.host, run.pid, run.device, run.job_id = v["host"], v["pid"], v["device"], v.get("job_id")
    run.code_version, run.run_dir, run.log_path = v["code_version"], v.get("run_dir"), v.get("log_path")
    run.runtime = _json_or_none(v.get("runtime"))
    run.started_at, run.finished_at, run.error, run.frames_done = _time(v["started_at"]), None, None, 0
    run.wall_seconds, run.resumed_at, run.claim = None, None, c.rec.get("claim")
    return True


def _resume(s: Session, c: _Ctx) -> bool:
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
        raise DatabaseError(f"{c.where}: resume of attempt {c.attempt} of run {c.run_id} before its start")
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
    run.status, run.host, run.pid, run.device, run.job_id = "running", v["host"], v["pid"], v["device"], v.get("job_id")
    run.code_version, run.run_dir, run.log_path = v["code_version"], v.get("run_dir"), v.get("log_path")
    run.runtime = _json_or_none(v.get("runtime"))
    run.finished_at, run.error, run.frames_done, run.resumed_at = None, None, v["frame"], resumed
    run.claim = c.rec.get("claim")
    return True


def _current(c: _Ctx) -> bool:
    """Whether the record belongs to the run's current attempt (False: an earlier, superseded one)."""
    _landing(c)
    return c.run.attempt == c.attempt


def _landing(c: _Ctx, frame: int | None = None) -> None:
    """A result belongs to an attempt that has started, lies within the run's budget of frames, and a finished
    attempt takes none past its end."""
    _within_budget(c, frame)
    if c.run.attempt < c.attempt:
        raise DatabaseError(f"{c.where}: {c.rec['kind']} of attempt {c.attempt} of run {c.run_id} comes before "
                            f"its start (the database is at attempt {c.run.attempt}): is the journal truncated "
                            "or edited?")
    if (frame is not None and c.run.attempt == c.attempt and c.run.status == "done"
            and frame > c.run.frames_done):
        raise c.conflict("frames", f"done at frame {c.run.frames_done}", f"{c.rec['kind']} at frame {frame}")


def _within_budget(c: _Ctx, frame: int | None) -> None:
    if frame is not None and frame > c.run.train_frames:
        raise DatabaseError(f"{c.where}: {c.rec['kind']} of run {c.run_id} at frame {frame:,}, past the run's budget "
                            f"of {c.run.train_frames:,} frames: not this run's result")


def _finish(s: Session, c: _Ctx) -> bool:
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


def _nan(value: float) -> float | None:
    """NaN as the database holds it (NULL), for Core inserts that bypass the ORM's NaNFloat."""
    return None if math.isnan(value) else value


def _db_float(value: float | None) -> float:
    return math.nan if value is None else value


def _eval(s: Session, c: _Ctx) -> bool:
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


def _metrics(s: Session, c: _Ctx) -> bool:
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


def _advance(c: _Ctx, frame: int) -> bool:
    """A result of the current attempt at ``frame`` moves the run's frames done there (its latest record, not
    only its last evaluation: a training episode's metrics say how far it has got between evaluations)."""
    if c.run.attempt == c.attempt and c.run.frames_done < frame:
        c.run.frames_done = frame
        return True
    return False


def _schedule(s: Session, c: _Ctx) -> bool:
    _landing(c)
    existing = c.rows(int(c.key))
    if None in existing:
        c.check("op", existing[None][0], c.value["op"])
        return False
    c.insert(existing, None, step=int(c.key), op=c.value["op"])
    return True


def _checkpoint(s: Session, c: _Ctx) -> bool:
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


def _release(s: Session, c: _Ctx) -> bool:
    """The run's checkpoint files of one kind were deleted: its rows of this attempt and earlier ones say when."""
    _landing(c)
    c.batch.flush()  # the checkpoint rows of this batch first
    result = s.execute(update(CheckpointRow).where(
        CheckpointRow.run_id == c.run_id, CheckpointRow.attempt <= c.attempt, CheckpointRow.kind == c.key,
        CheckpointRow.deleted_at.is_(None)).values(deleted_at=_time(c.value["released_at"]) or utcnow()))
    return result.rowcount > 0


def _probe(s: Session, c: _Ctx) -> bool:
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


_APPLY = {"start": _start, "resume": _resume, "finish": _finish, "fail": _fail, "eval": _eval, "metrics": _metrics,
          "schedule": _schedule, "checkpoint": _checkpoint, "probe": _probe, "release": _release}
assert set(_APPLY) == set(journal.KINDS) == set(schemas.SCHEMAS)
