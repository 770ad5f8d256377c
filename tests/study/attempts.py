"""A test begins a run's attempt as a job does: with a start record (:func:`study.journal.records.start`), ingested."""

from __future__ import annotations

from typing import Any

from study.journal import records


def begin(store, run_id: str, **placement: Any) -> int:
    """The attempt after the database's last one of ``run_id`` begins where ``placement`` says (host, pid, device,
    job_id, code_version, run_dir, log_path: each a test's own unless given); returns its number."""
    attempt = store.run_states([run_id])[run_id]["attempt"] + 1
    where = {"host": "test", "pid": 1, "device": "cpu", "job_id": None, "code_version": "test", "run_dir": None,
             "log_path": None, **placement}
    store.ingest([("test", records.start(run_id, attempt, **where))])
    return attempt
