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

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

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
        if not self.path.exists() or self.path.stat().st_size == 0:
            return
        with open(self.path, "rb+") as f:
            data = f.read()
            if not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)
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
    """Complete records from byte ``offset`` on, as ``(where, record)``, and the offset after the last one."""
    path = Path(path)
    with open(path, "rb") as f:
        f.seek(offset)
        data = f.read()
    end = data.rfind(b"\n") + 1  # a torn last line is not read
    out, pos = [], offset
    for line in data[:end].splitlines(keepends=True):
        where = f"{path} (byte {pos})"
        if len(line) > MAX_LINE_BYTES:
            raise JournalError(f"{where}: a line of {len(line):,} bytes, over the {MAX_LINE_BYTES:,} a record may "
                               "take: not a journal")
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or not {"run_id", "attempt", "kind", "key", "value"} <= rec.keys():
                raise ValueError("not a journal record")
        except ValueError as e:
            raise JournalError(f"{where}: malformed journal line ({e}): {line[:200]!r}") from None
        out.append((where, rec))
        pos += len(line)
    return out, offset + end


def last_attempt(path: str | Path, run_id: str) -> int:
    """Highest attempt of ``run_id`` in the journal, 0 if none."""
    path = Path(path)
    if not path.exists():
        return 0
    records, _ = read(path)
    return max((r["attempt"] for _, r in records if r["run_id"] == run_id), default=0)


def databases(path: str | Path) -> set[str]:
    """Ids of the databases the journal's runs were started for (``database`` of start and resume records)."""
    records, _ = read(path)
    return databases_of(rec for _, rec in records)


def databases_of(records) -> set[str]:
    return {r["value"]["database"] for r in records
            if r["kind"] in ("start", "resume") and isinstance(r["value"], dict) and r["value"].get("database")}


def find(run_root: str | Path) -> Iterator[Path]:
    """Every journal under ``run_root`` (one per run directory), in a stable order."""
    root = Path(run_root)
    if root.is_dir():
        yield from sorted(root.glob(f"**/{JOURNAL_NAME}"))
