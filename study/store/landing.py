"""Landing journal records in the database, idempotently, in the caller's transaction.

Each record is keyed by ``(run_id, attempt, kind, key)``. Landing inserts what is missing and checks that what
exists holds equal values (NaN equals NaN); a record that disagrees with the database raises
:class:`JournalConflictError` naming both, and nothing of that batch is written. A start record is the one way
an attempt begins (:mod:`study.store.kinds`); a resume record continues one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from study.journal import records as schemas
from study.store.kinds import APPLY, Context
from study.store.models import (
    AugScheduleRow,
    CheckpointRow,
    EvalEpisodeRow,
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
    skips: int = 0
    """Runs an export says skipped that are skipped here with its reason (by this load or an earlier one)."""
    skips_kept: int = 0
    """Runs an export says skipped that this database holds otherwise (done, running, claimed, or skipped for
    another reason): left as they are."""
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
        ctx = Context(batch, where, rec)
        stale = _stale_claim(ctx, claims)
        if stale:
            counts.stale.append(stale)
            continue
        changed = APPLY[rec["kind"]](s, ctx)
        if changed:
            counts.inserted += 1
        else:
            counts.present += 1
    batch.flush()
    return counts


def _stale_claim(c: Context, claims: dict[tuple[str, int], str | None]) -> str | None:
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
