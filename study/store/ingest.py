"""Ingesting run journals into the database, idempotently: the records of one journal's new part land in one
transaction (:mod:`study.store.landing`); a journal that cannot land is set aside, the others land all the same.
The same landing serves a run writing directly (one record at a time) and ``study sync``.
"""

from __future__ import annotations

import stat
from collections.abc import Sequence
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from study import journal
from study.clock import utcnow
from study.errors import JournalError, RecordError, ValueRefusedError
from study.store.landing import IngestCounts, Located, apply_records
from study.store.models import JournalProgressRow, RunRow

__all__ = ["IngestCounts", "JOURNAL_PATH_MAX", "ingest", "mark_synced", "sync", "sync_one"]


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
        except ValueRefusedError as e:  # a value of this journal's that the database cannot hold
            total.add(IngestCounts(journals=1, set_aside=[f"{path}: {e}"]))
        except RecordError as e:  # this journal's fault (it names where); the database's trouble is raised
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

