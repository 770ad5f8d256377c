"""What a journal record may say: one schema per record kind, checked wherever a record enters the database.

A record is ``{run_id, attempt, kind, key, value}`` (see :mod:`study.journal`), with the ``claim`` it was
written under where a job held one. Records come from run
journals, exports and importers, all of them files a person can edit, so every one is checked here before
it is applied: the envelope (a run id of the names rule, an attempt in [1, ``MAX_ATTEMPT``], a known kind),
the key (an integer frame or step for the kinds keyed by one) and the value's fields and their types.
A string where a number belongs is refused, not converted: ``"9"`` is not a return.

Every record is also built here, one builder per kind (:func:`start` ... :func:`fail`), beside its schema:
the recorder, the exporter and the importer all write through them, so a kind's fields are spelled in one
place and each value is converted once (a numpy float to a float, a frame to an int). A time a builder is
not given is the time it is called; None is a time not known (imported runs, rows of older databases).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from study import journal, names
from study.clock import utcnow
from study.errors import ConfigError, JournalError
from study.journal import fields

MAX_ATTEMPT = 10_000
"""Highest attempt number a record may carry (a run retried more often than this is not a run)."""
MAX_METRICS = 200
"""Most metrics one metrics record may hold (an update reports about a dozen)."""
RUN_STATUSES_FAILED = ("failed", "preempted")
"""The statuses a ``fail`` record may set."""
CHECKPOINT_KINDS = ("resume", "policy")
"""What a checkpoint file is for: resuming the run (with its replay chunks), or the final policy a probe reads.
A checkpoint record names it in its ``purpose`` field (the ``checkpoints.kind`` column); one without (journals
before schema 6) is a resume checkpoint."""

SPEED_METRIC = "speed"
"""The training metric of a run's speed in frames/s (:func:`speed`), recorded with each training episode."""
CLOCK_METRIC = "recorded_at"
"""The training metric of the wall time (Unix seconds) of that record: what the ETA counts down from."""


# Column widths of the runs table (PostgreSQL refuses longer strings; SQLite would keep them silently).
_HOST, _DEVICE, _JOB, _CODE, _PATH = fields.text(200), fields.text(100), fields.optional(fields.text(100)), fields.text(100), fields.text(4096)
_CLAIM = fields.optional(fields.text(64))  # the token of the claim a job wrote the record under (runs.claim)
_PLACEMENT = {"host": _HOST, "pid": fields.integer, "device": _DEVICE, "code_version": _CODE}
_PLACEMENT_OPTIONAL = {"job_id": _JOB, "run_dir": fields.optional(_PATH), "log_path": fields.optional(_PATH),
                       "runtime": fields.optional(fields.runtime), "database": fields.optional(fields.text(64))}

# kind -> (required fields, optional fields, whether the key is an integer frame or step)
SCHEMAS: dict[str, tuple[dict[str, Callable], dict[str, Callable], bool]] = {
    "start": ({**_PLACEMENT, "started_at": fields.optional(fields.iso_time)}, {**_PLACEMENT_OPTIONAL, "config": fields.mapping}, False),
    "resume": ({**_PLACEMENT, "frame": fields.integer, "step": fields.integer},
               {**_PLACEMENT_OPTIONAL, "resumed_at": fields.optional(fields.iso_time)}, True),
    "eval": ({"returns": fields.numbers(fields.number), "lengths": fields.numbers(fields.integer)}, {}, True),
    "metrics": ({}, {}, True),  # a mapping of metric names to numbers, checked on its own
    "schedule": ({"op": fields.text(100)}, {}, True),
    "checkpoint": ({"step": fields.integer, "path": _PATH},
                   {"created_at": fields.optional(fields.iso_time), "purpose": fields.one_of(*CHECKPOINT_KINDS), "bytes": fields.optional(fields.size)},
                   True),
    "probe": ({"frame": fields.integer, "op_spec": fields.mapping, "strength": fields.number, "returns": fields.numbers(fields.number)},
              {"created_at": fields.optional(fields.iso_time)}, False),
    "finish": ({"frames": fields.integer}, {"wall_seconds": fields.optional(fields.number), "finished_at": fields.optional(fields.iso_time)}, False),
    "fail": ({"status": fields.one_of(*RUN_STATUSES_FAILED), "error": fields.optional(fields.text(100_000))},
             {"finished_at": fields.optional(fields.iso_time)}, False),
    "release": ({"released_at": fields.optional(fields.iso_time)}, {}, False),
}


def check(where: str, rec: Any) -> dict[str, Any]:
    """``rec`` if it is a valid record (its times made naive UTC, in place), else a :class:`JournalError` that
    starts with ``where``."""
    problem = problem_of(rec)
    if problem:
        raise JournalError(f"{where}: {problem}")
    value = rec["value"]
    for field in fields.TIME_FIELDS if rec["kind"] != "metrics" else ():  # one form of time in the database
        if isinstance(value.get(field), str):
            value[field] = fields.utc_naive(value[field]).isoformat()
    return rec


def problem_of(rec: Any) -> str | None:
    """What is wrong with record ``rec``, or None: its envelope first, then its key, then its value."""
    return (_envelope_problem(rec) or _key_problem(rec["kind"], rec["key"])
            or _value_problem(rec["kind"], rec["key"], rec["value"]))


def _envelope_problem(rec: Any) -> str | None:
    """What is wrong with the fields every record has (run id, attempt, kind, claim), or None."""
    if not isinstance(rec, dict):
        return f"a record is a mapping; got {type(rec).__name__}"
    missing = sorted({"run_id", "attempt", "kind", "key", "value"} - rec.keys())
    if missing:
        return f"a record needs run_id, attempt, kind, key and value; missing {', '.join(missing)}"
    try:
        names.check_run_id(rec["run_id"], "run_id")
    except ConfigError as e:
        return str(e)
    kind, attempt = rec["kind"], rec["attempt"]
    if _CLAIM(rec.get("claim")):
        return f"{kind} record: claim must be {_CLAIM(rec.get('claim'))}; got {show(rec.get('claim'))}"
    if kind not in SCHEMAS:
        return (f"unknown record kind {kind!r} (this code knows {', '.join(SCHEMAS)}): is the journal from a "
                "newer augstudy?")
    if fields.integer(attempt) or not 1 <= attempt <= MAX_ATTEMPT:
        return f"{kind} record: attempt must be an integer in [1, {MAX_ATTEMPT:,}]; got {attempt!r}"
    return None


def _key_problem(kind: str, key: Any) -> str | None:
    """What is wrong with the key of a record of a known ``kind``, or None."""
    if not isinstance(key, str):
        return f"{kind} record: key must be a string; got {key!r}"
    _, _, int_key = SCHEMAS[kind]
    if int_key and not (key.isascii() and key.isdigit() and len(key) <= 10 and int(key) <= fields.INT_MAX):
        return (f"{kind} record: key must be a frame or step (an integer in [0, {fields.INT_MAX:,}] as a string); got "
                f"{show(key)}")
    if kind in ("start", "finish", "fail") and key != "":
        return f"{kind} record: key must be empty (one {kind} per attempt); got {key!r}"
    if kind == "release" and key not in CHECKPOINT_KINDS:
        return f"release record: key must be the kind of checkpoint deleted, one of {', '.join(CHECKPOINT_KINDS)}; " \
               f"got {key[:80]!r}"
    return None


def _value_problem(kind: str, key: str, value: Any) -> str | None:
    """What is wrong with the value of a record of a known ``kind`` whose key is right, or None."""
    if not isinstance(value, dict):
        return f"{kind} record: value must be a mapping; got {type(value).__name__}"
    if kind == "metrics":
        return _metrics_problem(value)
    required, optional, _ = SCHEMAS[kind]
    unknown = sorted(value.keys() - required.keys() - optional.keys())
    if unknown:
        return f"{kind} record: unknown field {unknown[0]!r}; fields: {', '.join([*required, *optional])}"
    for field in required:
        if field not in value:
            return f"{kind} record: missing field {field!r}; required: {', '.join(required)}"
    for field, rule in {**required, **optional}.items():
        if field in value and rule(value[field]):
            return f"{kind} record: {field} must be {rule(value[field])}; got {show(value[field])}"
    return _consistency_problem(kind, key, value)


def _metrics_problem(value: dict[str, Any]) -> str | None:
    if len(value) > MAX_METRICS:
        return f"metrics record: at most {MAX_METRICS} metrics; got {len(value)}"
    for name, v in value.items():
        if not name or len(name) > 100:
            return f"metrics record: a metric name is 1 to 100 characters; got {name!r}"
        if fields.number(v):
            return f"metrics record: {name} must be a number; got {show(v)}"
    return None


def _consistency_problem(kind: str, key: str, value: dict[str, Any]) -> str | None:
    if kind == "eval" and len(value["returns"]) != len(value["lengths"]):
        return (f"eval record: {len(value['returns'])} returns but {len(value['lengths'])} lengths; one of each "
                "per episode")
    if kind == "resume" and int(key) != value["frame"]:
        return f"resume record: key {key!r} is not its frame {value['frame']}"
    if kind == "probe":
        if not isinstance(value["op_spec"].get("name"), str):
            return "probe record: op_spec must name its operation (op_spec.name)"
        if not math.isfinite(value["strength"]):
            return f"probe record: strength must be finite; got {value['strength']!r}"
        if len(value["op_spec"]["name"]) > 100 or len(json.dumps(value["op_spec"], sort_keys=True)) > 500:
            return "probe record: op_spec must be a name of at most 100 characters in at most 500 of JSON"
        expected = probe_key(value["frame"], value["op_spec"], value["strength"])
        if key != expected:
            return f"probe record: key {key[:80]!r} is not its frame, op and strength ({expected[:80]!r})"
    return None


def probe_key(frame: int, op_spec: dict[str, Any], strength: float) -> str:
    """The key of a probe record: ``<frame>:<op spec JSON>:<strength>``."""
    return f"{frame}:{json.dumps(op_spec, sort_keys=True)}:{float(strength)!r}"


def show(v: Any) -> str:
    """``v`` as a refusal quotes it: its repr, cut to 60 characters."""
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


# -- building records: the one place each kind's fields are written ---------------------------------------


class _Now:
    """The default of a builder's time: the moment it builds the record (a run's records say when they happened)."""

    def __repr__(self) -> str:
        return "now"


NOW = _Now()
Time = str | None | _Now
"""A record's time: an ISO string, None (not known), or :data:`NOW`."""


def now() -> str:
    """The time now as records hold it: UTC, naive, ISO 8601 (``2026-01-31T12:00:00.123456``)."""
    return utcnow().isoformat()


def _at(time: Time) -> str | None:
    return now() if isinstance(time, _Now) else time


def _placement(host: str, pid: int, device: str, job_id: str | None, code_version: str, run_dir: str | None,
               log_path: str | None, database: str | None, runtime: Mapping[str, Any] | None) -> dict[str, Any]:
    """Where and how an attempt runs: the fields start and resume records share."""
    value = {"host": host, "pid": pid, "device": device, "job_id": job_id, "code_version": code_version,
             "run_dir": run_dir, "log_path": log_path}
    if database:
        value["database"] = database
    if runtime is not None:
        value["runtime"] = dict(runtime)
    return value


def start(run_id: str, attempt: int, *, host: str, pid: int, device: str, job_id: str | None, code_version: str,
          run_dir: str | None, log_path: str | None, started_at: Time = NOW, database: str | None = None,
          config: Mapping[str, Any] | None = None, runtime: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Attempt ``attempt`` of the run begins; ``database``: the id of the database the run belongs to."""
    value = {**_placement(host, pid, device, job_id, code_version, run_dir, log_path, database, runtime),
             "started_at": _at(started_at)}
    if config is not None:
        value["config"] = dict(config)
    return journal.record(run_id, attempt, "start", "", value)


def resume(run_id: str, attempt: int, *, frame: int, step: int, host: str, pid: int, device: str,
           job_id: str | None, code_version: str, run_dir: str | None, log_path: str | None,
           resumed_at: Time = NOW, database: str | None = None,
           runtime: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Attempt ``attempt`` continues from its checkpoint at ``frame`` (agent step ``step``)."""
    value = {"frame": int(frame), "step": int(step),
             **_placement(host, pid, device, job_id, code_version, run_dir, log_path, database, runtime),
             "resumed_at": _at(resumed_at)}
    return journal.record(run_id, attempt, "resume", int(frame), value)


def evaluation(run_id: str, attempt: int, frame: int, returns: Sequence[float],
               lengths: Sequence[int]) -> dict[str, Any]:
    """The returns and lengths (agent steps) of the evaluation episodes at env frame ``frame``."""
    return journal.record(run_id, attempt, "eval", int(frame),
                          {"returns": [float(r) for r in returns], "lengths": [int(n) for n in lengths]})


def metrics(run_id: str, attempt: int, frame: int, values: Mapping[str, float]) -> dict[str, Any]:
    """Training metrics at env frame ``frame``, by name."""
    return journal.record(run_id, attempt, "metrics", int(frame), {k: float(v) for k, v in values.items()})


def schedule(run_id: str, attempt: int, step: int, op: str) -> dict[str, Any]:
    """Augmentation ``op`` is active from agent step ``step`` on."""
    return journal.record(run_id, attempt, "schedule", int(step), {"op": op})


def checkpoint(run_id: str, attempt: int, frame: int, step: int, path: str, *, kind: str = "resume",
               size: int | None = None, created_at: Time = NOW) -> dict[str, Any]:
    """A checkpoint of ``kind`` (CHECKPOINT_KINDS) at env frame ``frame`` (agent step ``step``) written to
    ``path``, ``size`` bytes on disk (a resume checkpoint's with its replay chunks; None: not known)."""
    return journal.record(run_id, attempt, "checkpoint", int(frame),
                          {"step": int(step), "path": str(path), "purpose": kind,
                           "bytes": None if size is None else int(size), "created_at": _at(created_at)})


def release(run_id: str, attempt: int, kind: str, *, released_at: Time = NOW) -> dict[str, Any]:
    """The run's files of checkpoint ``kind`` (of this attempt and the earlier ones) were deleted: a finished run
    keeps only what its ``launcher.keep`` says, the rest is released (or deleted later by ``study gc``)."""
    return journal.record(run_id, attempt, "release", kind, {"released_at": _at(released_at)})


def probe(run_id: str, attempt: int, frame: int, op_spec: Mapping[str, Any], strength: float,
          returns: Sequence[float], *, created_at: Time = NOW) -> dict[str, Any]:
    """Episode returns of the policy trained ``frame`` env frames, evaluated under augmentation ``op_spec``."""
    spec, frame, strength = dict(op_spec), int(frame), float(strength)
    return journal.record(run_id, attempt, "probe", probe_key(frame, spec, strength),
                          {"frame": frame, "op_spec": spec, "strength": strength,
                           "returns": [float(r) for r in returns], "created_at": _at(created_at)})


def finish(run_id: str, attempt: int, *, frames: int, wall_seconds: float | None,
           finished_at: Time = NOW) -> dict[str, Any]:
    """The attempt is done after ``frames`` env frames and ``wall_seconds`` (None: not known)."""
    return journal.record(run_id, attempt, "finish", "", {
        "frames": int(frames), "wall_seconds": None if wall_seconds is None else float(wall_seconds),
        "finished_at": _at(finished_at)})


def fail(run_id: str, attempt: int, *, error: str | None, status: str = "failed",
         finished_at: Time = NOW) -> dict[str, Any]:
    """The attempt ended without finishing: ``status`` failed or preempted, with ``error`` (None: not known)."""
    return journal.record(run_id, attempt, "fail", "",
                          {"status": status, "error": error, "finished_at": _at(finished_at)})
