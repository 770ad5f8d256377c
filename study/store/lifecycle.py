"""A run's life in the database: handed to the scheduler, marked (e.g. preempted), and the attempts its journal
records (:mod:`study.store.ingest`, :mod:`study.store.kinds`); what a launcher and a job read of a run's state."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session

from study.clock import utcnow
from study.errors import DatabaseError
from study.store import ingest
from study.store.engine import Database, chunks
from study.store.models import CheckpointRow, RunRow


def _skippable(now) -> tuple:
    """Which runs a skip may mark: pending, never submitted, unclaimed (or their claim lapsed), never skipped
    before (a run a launch took back from a skip is wanted, and stays so)."""
    return (RunRow.status == "pending", RunRow.job_id.is_(None), RunRow.skip_reason.is_(None),
            or_(RunRow.lease_until.is_(None), RunRow.lease_until <= now))


def skip_many_in(s: Session, reasons: Mapping[str, str]) -> None:
    """:meth:`RunLifecycle.skip` of many runs in the caller's transaction (``study db load``): one conditional
    UPDATE per reason and 500 runs (a study's skips share a reason per cell), not one per run."""
    now, by_reason = utcnow(), {}
    for rid, why in reasons.items():
        by_reason.setdefault(why, []).append(rid)
    for why, rids in by_reason.items():
        for chunk in chunks(rids, 500):
            s.execute(update(RunRow).where(RunRow.id.in_(chunk), *_skippable(now))
                      .values(status="skipped", skip_reason=why))


class RunLifecycle(Database):
    """The part of :class:`study.store.Store` that moves runs through their life and lands their journals."""

    def ingest(self, records, attempts: int = 8) -> ingest.IngestCounts:
        """Apply journal records ``[(where, record)]`` idempotently (see :mod:`study.store.ingest`)."""
        return ingest.ingest(self, records, attempts=attempts)

    def sync(self, run_root: str | Path) -> ingest.IngestCounts:
        """Ingest every run journal under ``run_root``; returns :class:`study.store.ingest.IngestCounts`."""
        return ingest.sync(self, run_root)

    def sync_journal(self, path: str | Path) -> ingest.IngestCounts | None:
        """Ingest one run journal (its part not ingested yet)."""
        return ingest.sync_one(self, Path(path)) if Path(path).exists() else None

    def run_states(self, run_ids: Sequence[str]) -> dict[str, dict[str, Any]]:
        """``{run_id: {status, host, pid, attempt, job_id, run_dir, log_path, leased, claimed}}`` for the given
        runs; ``leased``: the token of the launcher whose claim on the run holds now, else None; ``claimed``:
        whether a launcher claimed the run and has not released it (its lease may have lapsed)."""
        out: dict[str, dict[str, Any]] = {}
        now = utcnow()
        with self.session() as s:
            for chunk in chunks(list(run_ids), 500):
                rows = s.execute(select(RunRow.id, RunRow.status, RunRow.host, RunRow.pid, RunRow.attempt,
                                        RunRow.job_id, RunRow.run_dir, RunRow.log_path, RunRow.lease_owner,
                                        RunRow.lease_until)
                                 .where(RunRow.id.in_(chunk)))
                for rid, status, host, pid, attempt, job_id, run_dir, log_path, owner, until in rows:
                    out[rid] = {"status": status, "host": host, "pid": pid, "attempt": attempt, "job_id": job_id,
                                "run_dir": run_dir, "log_path": log_path,
                                "leased": owner if until is not None and until > now else None,
                                "claimed": owner is not None}
        return out

    def run_config(self, run_id: str) -> dict[str, Any]:
        with self.session() as s:
            text = s.scalar(select(RunRow.config).where(RunRow.id == run_id))
        if text is None:
            raise DatabaseError(f"{self.url}: no run {run_id!r}")
        return json.loads(text)

    def run_configs(self, run_ids: Sequence[str]) -> dict[str, dict[str, Any]]:
        """:meth:`run_config` of many runs, one query per 500 (a launch's journal-only jobs carry theirs); a run
        the database does not hold is an error naming it."""
        out: dict[str, dict[str, Any]] = {}
        with self.session() as s:
            for chunk in chunks(list(run_ids), 500):
                out.update((rid, json.loads(text)) for rid, text in
                           s.execute(select(RunRow.id, RunRow.config).where(RunRow.id.in_(chunk))))
        missing = [rid for rid in run_ids if rid not in out]
        if missing:
            raise DatabaseError(f"{self.url}: no run {missing[0]!r}" + (f" (nor {len(missing) - 1} more)"
                                                                         if len(missing) > 1 else ""))
        return {rid: out[rid] for rid in run_ids}

    def run_error(self, run_id: str) -> str | None:
        with self.session() as s:
            return s.scalar(select(RunRow.error).where(RunRow.id == run_id))

    def set_submitted(self, job_ids: Mapping[str, str], run_dirs: Mapping[str, str] | None = None,
                      log_paths: Mapping[str, str] | None = None) -> None:
        """Runs handed to the scheduler: each one's job id (``{run_id: job_id}``), directory and job log
        (``{run_id: path}``: a job that dies before its run's first record is known by it); a failed or
        preempted one is pending again, without the error its last attempt ended with (its journal keeps it),
        until its job starts it."""

        def work(s: Session) -> None:
            for rid, jid in job_ids.items():
                values: dict[str, Any] = {"job_id": jid}
                if run_dirs and rid in run_dirs:
                    values["run_dir"] = str(run_dirs[rid])
                if log_paths and rid in log_paths:
                    values["log_path"] = str(log_paths[rid])
                s.execute(update(RunRow).where(RunRow.id == rid).values(**values))
                s.execute(update(RunRow).where(RunRow.id == rid, RunRow.status.in_(("failed", "preempted")))
                          .values(status="pending", error=None))

        self.write(work)

    def mark(self, run_ids: Iterable[str], status: str, error: str | None = None) -> None:
        """Set the status of runs that are not done (e.g. preempted after their process died)."""
        ids = list(run_ids)

        def work(s: Session) -> None:
            for chunk in chunks(ids, 500):
                s.execute(update(RunRow).where(RunRow.id.in_(chunk), RunRow.status != "done")
                          .values(status=status, error=error))

        self.write(work)

    def skip(self, reasons: Mapping[str, str]) -> list[str]:
        """Mark ``skipped`` the runs of ``reasons`` (``{run_id: why}``) that were never handed to anything: pending,
        never submitted, unclaimed, never skipped before (a run a launch took back from a skip is wanted, and stays
        so). Each is one conditional UPDATE, so a launcher claiming the run at the same moment keeps it. Returns the
        runs marked."""

        def work(s: Session) -> list[str]:
            now, got = utcnow(), []
            for rid, why in reasons.items():
                result = s.execute(update(RunRow).where(RunRow.id == rid, *_skippable(now))
                                   .values(status="skipped", skip_reason=why))
                if result.rowcount:
                    got.append(rid)
            return got

        return self.write(work)

    def unskip(self, run_ids: Sequence[str], wanted_by: str) -> list[str]:
        """The skipped runs of ``run_ids`` pending again, because ``wanted_by`` (a study's launch) runs them: their
        ``skip_reason`` keeps why they were skipped and says when and for whom they were taken back. Returns them."""

        def work(s: Session) -> list[str]:
            got = []
            for chunk in chunks(list(run_ids), 500):
                for rid, why in s.execute(select(RunRow.id, RunRow.skip_reason)
                                          .where(RunRow.id.in_(chunk), RunRow.status == "skipped")).all():
                    s.execute(update(RunRow).where(RunRow.id == rid, RunRow.status == "skipped").values(
                        status="pending", skip_reason=f"{why}; launched after all for {wanted_by} at "
                                                      f"{utcnow():%Y-%m-%d %H:%M:%S} UTC"))
                    got.append(rid)
            return got

        return self.write(work)

    def checkpoints(self, run_id: str, attempt: int | None = None) -> pd.DataFrame:
        """Checkpoints of a run (its current attempt unless ``attempt`` is given), oldest first.
        Columns: run_id, attempt, frame, step, path, created_at, kind (resume or policy), bytes, deleted_at."""
        columns = ["run_id", "attempt", "frame", "step", "path", "created_at", "kind", "bytes", "deleted_at"]
        with self.session() as s:
            if attempt is None:
                attempt = s.scalar(select(RunRow.attempt).where(RunRow.id == run_id))
            rows = s.execute(select(*(getattr(CheckpointRow, c) for c in columns))
                             .where(CheckpointRow.run_id == run_id, CheckpointRow.attempt == attempt)
                             .order_by(CheckpointRow.frame)).all()
        return pd.DataFrame(rows, columns=columns)

    def undeleted_checkpoints(self, run_ids: Sequence[str]) -> dict[str, set[str]]:
        """``{run_id: kinds}``: the checkpoint kinds of each run with a row whose file is not recorded deleted."""
        out: dict[str, set[str]] = {}
        with self.session() as s:
            for chunk in chunks(list(run_ids), 500):
                for rid, kind in s.execute(select(CheckpointRow.run_id, CheckpointRow.kind).distinct()
                                           .where(CheckpointRow.run_id.in_(chunk), CheckpointRow.deleted_at.is_(None))):
                    out.setdefault(rid, set()).add(kind)
        return out
