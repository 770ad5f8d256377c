"""Run journals: an append-only JSON-lines file in each run directory holding every result of the run.

A run writes each result here first (one fsync'd line per record), then to the database when it can;
``study sync`` ingests journals into the database. Each record is keyed by
``(run_id, attempt, kind, key)`` so ingesting it again, or after a direct write, never duplicates it
(see :mod:`study.store.ingest`). A torn last line (the process died mid-write) is ignored by readers
and cut off by the next writer: it was never complete, so never ingested.

Floats are written by Python's json, which spells non-finite values ``NaN``, ``Infinity`` and
``-Infinity``; they are kept as such, never dropped.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from study.clock import utcnow
from study.errors import JournalError

JOURNAL_NAME = "journal.jsonl"
KINDS = ("start", "resume", "eval", "metrics", "schedule", "checkpoint", "probe", "finish", "fail", "release")
"""Record kinds, each with its key: start/finish/fail '' , eval/metrics/checkpoint the env frame,
schedule the agent step, probe '<frame>:<op spec JSON>:<strength>', release the kind of checkpoint deleted."""


def journal_path(run_dir: str | Path) -> Path:
    return Path(run_dir) / JOURNAL_NAME


def record(run_id: str, attempt: int, kind: str, key: str | int, value: dict[str, Any]) -> dict[str, Any]:
    if kind not in KINDS:
        raise ValueError(f"unknown journal record kind {kind!r}; kinds: {', '.join(KINDS)}")
    return {"run_id": run_id, "attempt": int(attempt), "kind": kind, "key": str(key), "value": value}


class Journal:
    """Appends records to one run's journal; the run is its only writer.

    ``durable`` (the default) fsyncs every record as it is written; without it (simulated runs, which
    can be simulated again) the journal is fsync'd once, when it is closed.
    """

    def __init__(self, path: str | Path, durable: bool = True):
        self.path, self.durable = Path(path), durable
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._cut_torn_tail()
        self._file = open(self.path, "ab")  # noqa: SIM115 - kept open for the run's life

    def _cut_torn_tail(self) -> None:
        """Cut an unterminated last line (the writer died mid-record), reading back from the end a record's
        length at a time: never the whole file."""
        size = self.path.stat().st_size if self.path.exists() else 0
        if size == 0:
            return
        with open(self.path, "rb+") as f:
            end = size
            while end > 0:
                start = max(0, end - MAX_LINE_BYTES)
                f.seek(start)
                chunk = f.read(end - start)
                if end == size and chunk.endswith(b"\n"):
                    return
                newline = chunk.rfind(b"\n")
                if newline >= 0:
                    end = start + newline + 1
                    break
                end = start
            f.truncate(end)
            os.fsync(f.fileno())

    def append(self, rec: dict[str, Any]) -> None:
        self._file.write((json.dumps(rec, sort_keys=True, separators=(",", ":")) + "\n").encode())
        if self.durable:
            self._file.flush()
            os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed and not self.durable:
            self._file.flush()
            os.fsync(self._file.fileno())
        self._file.close()


MAX_LINE_BYTES = 1 << 20
"""Longest journal line read (a record is a few hundred bytes; an evaluation of 100 episodes a few KB)."""


def read(path: str | Path, offset: int = 0) -> tuple[list[tuple[str, dict[str, Any]]], int]:
    """Complete records from byte ``offset`` on, as ``(where, record)``, and the offset after the last one.

    Every read is bounded: lines are read one at a time, none past MAX_LINE_BYTES, so a journal's unterminated
    tail (a torn last record is a few KB) or a file that is no journal (gigabytes without a newline) costs at
    most that much memory; a tail longer than a record may be is refused, naming where it starts."""
    path = Path(path)
    out, pos = [], offset
    with open(path, "rb") as f:
        f.seek(offset)
        while line := f.readline(MAX_LINE_BYTES + 1):
            where = f"{path} (byte {pos})"
            if len(line) > MAX_LINE_BYTES:
                raise JournalError(f"{where}: a line of over {MAX_LINE_BYTES:,} bytes, more than a record may take: "
                                   "not a journal (or not one any more); move it out of the run root")
            if not line.endswith(b"\n"):
                break  # a torn last line is not read
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or not {"run_id", "attempt", "kind", "key", "value"} <= rec.keys():
                    raise ValueError("not a journal record")
            except ValueError as e:
                raise JournalError(f"{where}: malformed journal line ({e}): {line[:200]!r}") from None
            out.append((where, rec))
            pos += len(line)
    return out, pos


def head(path: str | Path) -> str | None:
    """A journal's identity: the hash of its first complete line (its first record: the run, the attempt and the
    moment it started), None before it has one. A journal replaced at the same path has another."""
    with open(path, "rb") as f:
        first = f.readline(MAX_LINE_BYTES + 1)
    return hashlib.sha256(first).hexdigest() if first.endswith(b"\n") else None


def continues_at(path: str | Path, offset: int) -> bool:
    """Whether byte ``offset`` of the journal begins a line (where a reader that stopped there goes on)."""
    if offset == 0:
        return True
    with open(path, "rb") as f:
        f.seek(offset - 1)
        return f.read(1) == b"\n"


def salvaged_attempt(path: str | Path, run_id: str) -> int:
    """Highest attempt of ``run_id`` among the lines of a damaged journal that still read as records (0 if
    none): a new attempt after it is set aside is numbered past every attempt it may hold."""
    best = 0
    with open(path, "rb") as f:
        while line := f.readline(MAX_LINE_BYTES + 1):
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict) and rec.get("run_id") == run_id and isinstance(rec.get("attempt"), int):
                best = max(best, rec["attempt"])
    return best


def set_aside(path: str | Path) -> Path:
    """Move a journal that cannot land aside, in its own folder (for a person to look at; sync no longer reads
    it) as ``journal.set-aside-<UTC time>.jsonl``; returns where it went."""
    path = Path(path)
    stamp = utcnow().strftime("%Y%m%dT%H%M%S%f")
    aside = path.with_name(f"journal.set-aside-{stamp}.jsonl")
    os.replace(path, aside)
    return aside


def last_attempt(path: str | Path, run_id: str) -> int:
    """Highest attempt of ``run_id`` in the journal, 0 if none."""
    path = Path(path)
    if not path.exists():
        return 0
    records, _ = read(path)
    return max((r["attempt"] for _, r in records if r["run_id"] == run_id), default=0)


def finished(path: str | Path, run_id: str) -> bool:
    """Whether the journal says ``run_id`` is done: its last attempt has a finish record."""
    path = Path(path)
    if not path.exists():
        return False
    records = [r for _, r in read(path)[0] if r["run_id"] == run_id]
    last = max((r["attempt"] for r in records), default=0)
    return any(r["kind"] == "finish" and r["attempt"] == last for r in records)


def databases(path: str | Path) -> set[str]:
    """Ids of the databases the journal's runs were started for (``database`` of start and resume records)."""
    records, _ = read(path)
    return databases_of(rec for _, rec in records)


def databases_of(records) -> set[str]:
    return {r["value"]["database"] for r in records
            if r["kind"] in ("start", "resume") and isinstance(r["value"], dict) and r["value"].get("database")}


def links(run_root: str | Path) -> Iterator[Path]:
    """The study and run folders under ``run_root`` that are links (:func:`find` does not follow them): each
    is named by sync, never skipped without a word. One level of studies, one of runs, as the launcher makes."""
    root = Path(run_root)
    if not root.is_dir():
        return
    for study in sorted(root.iterdir()):
        if study.is_symlink():
            yield study
        elif study.is_dir():
            yield from (run for run in sorted(study.iterdir()) if run.is_symlink())


def find(run_root: str | Path) -> Iterator[Path]:
    """Every journal under ``run_root`` (one per run directory), in a stable order."""
    root = Path(run_root)
    if root.is_dir():
        yield from sorted(root.glob(f"**/{JOURNAL_NAME}"))
