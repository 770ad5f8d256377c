"""The recorder a run writes its results through: journal always, database directly when it can.

Every record goes to the run's journal first (fsync'd), so nothing is lost whatever happens to the
database. With ``direct=True`` (runs on the database's own machine) each record is then ingested at
once; the first time the database is locked for too long, unreachable or read-only, the recorder
warns and carries on journal-only, and ``study sync`` (which ``status`` and ``report`` run first)
lands the rest. With ``direct=False`` (cluster nodes whose shared filesystem cannot lock SQLite
safely) the database is never touched from the run.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from study import journal
from study.errors import ClaimLostError, DatabaseError, JournalConflictError, RecordError
from study.journal import records
from study.store import Store
from study.store.ingest import mark_synced

DIRECT_WRITE_ATTEMPTS = 3
"""Tries of one direct write while the database is locked (each waits up to the busy timeout)."""


class JournaledRecorder:
    """:class:`agent.train.Recorder` of one run attempt; call :meth:`start` first, then finish or fail, close."""

    def __init__(self, run_id: str, run_dir: str | Path, db_url: str | None = None, *, direct: bool = True,
                 durable: bool = True, database: str | None = None, claim: str | None = None, guard=None):
        self.run_id, self.run_dir, self.db_url = run_id, str(run_dir), db_url
        self.claim = claim
        """The token of the launcher's claim this job runs under, written into every record: ingest refuses a
        record of a job that had lost its claim (another launcher's job took the attempt on). None: no claim."""
        self.guard = guard
        """The job's :class:`study.job.runner.Heartbeat`: checked before every record (a job whose claim was taken
        writes nothing more); None: no claim to check."""
        self.lost = False
        self.database = database
        """The id of the database this run belongs to (``Store.database_id``), written into its start and
        resume records: ``study sync`` lands a journal only in its own database. None: the store's, if open."""
        self.journal = journal.Journal(journal.journal_path(run_dir), durable=durable)
        self.attempt = 0
        self.store: Store | None = None
        self.fell_back = False
        self._journal_checked = False  # the journal holds no other database's records (checked once)
        self._unlanded = False  # a record reached the journal but not the database
        if db_url and direct:
            try:
                self.store = Store(db_url)
            except Exception as e:  # noqa: BLE001 - any failure to open means journal-only
                self._fall_back(e)
            else:
                self.database = self.database or self.store.database_id

    # -- the run's life -------------------------------------------------------------------------------
    def run_config(self) -> dict[str, Any]:
        if self.store is None:
            raise DatabaseError(f"run {self.run_id}: the database {self.db_url} is not available to read the "
                                "run's config; pass it to the job (RunJob.config)")
        return self.store.run_config(self.run_id)

    def start(self, *, host: str, pid: int, device: str, job_id: str | None, code_version: str,
              log_path: str | None, config: Mapping[str, Any] | None = None,
              runtime: Mapping[str, Any] | None = None) -> int:
        """Begin a new attempt (one more than any in the journal or the database); return its number."""
        salvaged = self._set_aside_unlandable_journal()
        self._refuse_foreign_journal()
        self._refuse_finished()
        attempt = max(journal.last_attempt(self.journal.path, self.run_id), salvaged)
        if self.store is not None:
            try:
                self.store.sync_journal(self.journal.path)  # earlier journal-only attempts first
                state = self.store.run_states([self.run_id]).get(self.run_id)
            except JournalConflictError:
                raise
            except Exception as e:  # noqa: BLE001
                self._fall_back(e)
            else:
                if state is None:
                    raise DatabaseError(f"{self.db_url}: no run {self.run_id!r}")
                if state["status"] == "done":
                    raise DatabaseError(f"run {self.run_id} is already done; refusing to run it again")
                attempt = max(attempt, state["attempt"])
        self.attempt = attempt + 1
        self._record(records.start(self.run_id, self.attempt, host=host, pid=pid, device=device, job_id=job_id,
                                   code_version=code_version, run_dir=self.run_dir, log_path=log_path,
                                   database=self.database, config=config, runtime=runtime),
                     conflicts_raise=True)
        return self.attempt

    def resume(self, attempt: int, *, frame: int, step: int, host: str, pid: int, device: str,
               job_id: str | None, code_version: str, log_path: str | None,
               runtime: Mapping[str, Any] | None = None) -> int:
        """Continue ``attempt`` from its checkpoint at ``frame`` (agent step ``step``); return the attempt.

        The attempt's results past the checkpoint are superseded (see ``study.store.kinds._resume``):
        the resumed run writes them again from the same state.
        """
        self._refuse_foreign_journal()
        self._refuse_finished()
        self.attempt = attempt
        self._record(records.resume(self.run_id, attempt, frame=frame, step=step, host=host, pid=pid,
                                    device=device, job_id=job_id, code_version=code_version, run_dir=self.run_dir,
                                    log_path=log_path, database=self.database, runtime=runtime),
                     conflicts_raise=True)
        return attempt

    def fail_unstarted(self, error: str, status: str = "failed", *, config: Mapping[str, Any] | None = None,
                       **where: Any) -> int | None:
        """A job that could not start its run (a device this node lacks, no rendering backend, an import that
        fails) records why, so that the run is failed with ``error``, not left pending: as a failure of the
        run's last attempt if one began (its checkpoint still resumes it), else as a new attempt that starts
        and fails at once (``where``: its start record's placement). Nothing for a run whose journal or
        database says it is done. Returns the attempt failed, or None."""
        attempt = self.last_attempt()
        if attempt == 0:
            attempt = self.start(**where, config=config)
        elif self._done():
            return None
        self.attempt = attempt
        self.fail(error, status)
        return attempt

    def last_attempt(self) -> int:
        """The highest attempt of this run in the journal or the database."""
        self._refuse_foreign_journal()  # another database's attempts (and checkpoint) are not this run's
        attempt = journal.last_attempt(self.journal.path, self.run_id)
        if self.store is not None:
            state = self.store.run_states([self.run_id]).get(self.run_id)
            attempt = max(attempt, state["attempt"] if state else 0)
        return attempt

    def finish(self, *, frames: int, wall_seconds: float) -> None:
        self._record(records.finish(self.run_id, self.attempt, frames=frames, wall_seconds=wall_seconds))

    def fail(self, error: str, status: str = "failed") -> None:
        self._record(records.fail(self.run_id, self.attempt, error=error, status=status))

    def close(self) -> None:
        """Close the journal; a direct run that fell back tries once to land its whole journal."""
        if self.lost:  # the journal goes on as another job's now: this one neither lands nor marks it
            pass
        elif self.fell_back and self.db_url:
            try:
                store = self.store or Store(self.db_url)
                store.sync_journal(self.journal.path)
                store.close()
            except Exception:  # noqa: BLE001,S110 - the journal holds everything; study sync lands it later
                pass
        elif self.store is not None and not self._unlanded:
            try:  # every record went in directly: `study sync` need not read this journal again
                written, _ = journal.read(self.journal.path)
                mark_synced(self.store, self.journal.path, self.run_id, len(written))
            except Exception:  # noqa: BLE001,S110 - only an optimisation; sync re-verifies instead
                pass
        if self.store is not None:
            self.store.close()
        self.store = None
        self.journal.close()

    # -- agent.train.Recorder -------------------------------------------------------------------------
    def evaluation(self, frame: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        self._record(records.evaluation(self.run_id, self.attempt, frame, returns, lengths))

    def metrics(self, frame: int, values: Mapping[str, float]) -> None:
        self._record(records.metrics(self.run_id, self.attempt, frame, values))

    def schedule(self, step: int, op: str) -> None:
        self._record(records.schedule(self.run_id, self.attempt, step, op))

    def checkpoint(self, frame: int, step: int, path: str, kind: str = "resume") -> None:
        """A checkpoint of ``kind`` written to ``path``, recorded with its size on disk (a resume checkpoint's
        with the replay chunks it reads)."""
        from agent.checkpoint import Checkpoint

        folder = Checkpoint(Path(path).parent)
        size = folder.resume_bytes() if kind == "resume" else Path(path).stat().st_size
        self._record(records.checkpoint(self.run_id, self.attempt, frame, step, path, kind=kind, size=size))

    def release(self, kind: str) -> None:
        """This run's files of checkpoint ``kind`` were deleted (study.job.retention)."""
        self._record(records.release(self.run_id, self.attempt, kind))

    def probe(self, frame: int, op_spec: Mapping[str, Any], strength: float, returns: Sequence[float]) -> None:
        self._record(records.probe(self.run_id, self.attempt, frame, op_spec, strength, returns))

    # -- internals ------------------------------------------------------------------------------------
    def _set_aside_unlandable_journal(self) -> int:
        """A journal that cannot land (a bad line, another run's records: ``study sync`` sets it aside) never takes
        a new attempt's records, which would never land either, nor makes it journal-only: it is moved aside in
        its folder (:func:`study.journal.set_aside`), said on stderr, and the attempt begins a new journal.
        Returns the highest attempt the set-aside journal still shows (0: none, or nothing set aside)."""
        path = self.journal.path
        if not path.exists() or path.stat().st_size == 0:
            return 0
        try:
            journal.read(path)
            if self.store is not None:
                self.store.sync_journal(path)
            return 0
        except JournalConflictError:
            raise  # it disagrees with the database: a person decides which is right
        except RecordError as e:  # the journal's fault: a bad line or record, a value the database cannot hold
            reason = str(e)
        except Exception:  # noqa: BLE001 - the database's trouble (locked, unreachable): start() falls back
            return 0
        salvaged = journal.salvaged_attempt(path, self.run_id)
        self.journal.close()
        aside = journal.set_aside(path)
        self.journal = journal.Journal(path, durable=self.journal.durable)
        print(f"augstudy: run {self.run_id}: its journal cannot land ({reason[:300]}); set aside as {aside}, the "
              "new attempt writes a new journal", file=sys.stderr)
        return salvaged

    def _refuse_foreign_journal(self) -> None:
        """A run folder belongs to one database: never append to a journal another database's run wrote.
        Read once per recorder (the journal's other records are this recorder's own from then on)."""
        if self._journal_checked or not self.database or not self.journal.path.exists():
            return
        others = journal.databases(self.journal.path) - {self.database}
        self._journal_checked = not others
        if others:
            raise DatabaseError(f"{self.journal.path}: written by a run of another results database (id "
                                f"{sorted(others)[0]}, this one is {self.database}); a run folder belongs to one "
                                "database: give this database its own --run-root")

    def _done(self) -> bool:
        """Whether the journal or the database says this run is done."""
        if journal.finished(self.journal.path, self.run_id):
            return True
        state = self.store.run_states([self.run_id]).get(self.run_id) if self.store is not None else None
        return bool(state) and state["status"] == "done"

    def _refuse_finished(self) -> None:
        """A journal whose last attempt finished is a done run's, even where the database does not know it yet
        (a journal-only run not landed): never start or resume it again, which would reopen its result."""
        if journal.finished(self.journal.path, self.run_id):
            raise DatabaseError(f"run {self.run_id} is already done (its journal {self.journal.path} holds its "
                                "finish record); refusing to run it again: `study sync` lands it")

    def _record(self, rec: dict[str, Any], conflicts_raise: bool = False) -> None:
        """Append ``rec`` (built by :mod:`study.journal.records`) to the journal, then land it directly if we can;
        nothing once the job's claim is lost (ClaimLostError)."""
        if self.guard is not None:
            try:
                self.guard.check()
            except ClaimLostError:
                self.lost = True
                raise
        if self.claim:
            rec = {**rec, "claim": self.claim}
        self.journal.append(rec)
        if self.store is None:
            return
        self._unlanded = True
        try:
            self.store.ingest([(f"run {self.run_id} (direct write)", rec)], attempts=DIRECT_WRITE_ATTEMPTS)
            self._unlanded = False
        except JournalConflictError:
            if conflicts_raise:
                raise
            self._fall_back(sys.exc_info()[1])
        except Exception as e:  # noqa: BLE001 - locked, unreachable, read-only: the journal has it
            self._fall_back(e)

    def _fall_back(self, error: BaseException) -> None:
        print(f"augstudy: run {self.run_id}: results database {self.db_url} not writable ({error}); "
              f"writing to the journal {self.journal.path} only: run `study sync` to land it", file=sys.stderr)
        if self.store is not None:
            self.store.close()
        self.store, self.fell_back = None, True


__all__ = ["JournaledRecorder"]
