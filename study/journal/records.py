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

import datetime as dt
import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from study import journal, names
from study.clock import naive_utc, utcnow
from study.errors import ConfigError, JournalError

MAX_ATTEMPT = 10_000
"""Highest attempt number a record may carry (a run retried more often than this is not a run)."""
MAX_EPISODES = 10_000
"""Most episodes one evaluation or probe record may hold (the bound of ``eval.episodes`` is 1,000)."""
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


INT_MAX = 2**31 - 1
"""The largest integer a record may hold: PostgreSQL's ``integer``, the narrowest column its integers land in
(frames, steps, lengths, pids; a run's budget is at most 10^9 frames, so none of its frames or steps is refused)."""
NUMBER_MAX = 2**63
"""The largest integer a record may hold where a number belongs (a float column: any larger is no result)."""


def _int(v: Any) -> str | None:
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= INT_MAX
    return None if ok else f"an integer in [0, {INT_MAX:,}]"


def _bytes(v: Any) -> str | None:  # a file's size: the checkpoints.bytes column is a BIGINT (a resume state is GBs)
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**63
    return None if ok else "an integer in [0, 2^63)"


def _num(v: Any) -> str | None:  # NaN and infinities are results too (a diverged run): kept, not refused
    if isinstance(v, float) or (isinstance(v, int) and not isinstance(v, bool) and abs(v) <= NUMBER_MAX):
        return None
    return "a number"


def _text(limit: int) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        return None if isinstance(v, str) and len(v) <= limit else f"a string of at most {limit} characters"
    return check


def _optional(check: Callable[[Any], str | None]) -> Callable[[Any], str | None]:
    def optional(v: Any) -> str | None:
        problem = check(v)
        return None if v is None or problem is None else f"{problem} or null"
    return optional


def utc_naive(text: str) -> dt.datetime:
    """The one form a record's time takes: naive UTC (a time with an offset converted; one without is UTC)."""
    when = dt.datetime.fromisoformat(text)
    return naive_utc(when)


def _time(v: Any) -> str | None:
    if isinstance(v, str) and len(v) <= 64:
        try:
            utc_naive(v)
            return None
        except (ValueError, OverflowError):
            pass
    return "an ISO 8601 time (2026-01-31T12:00:00) that UTC can hold"


TIME_FIELDS = ("started_at", "resumed_at", "created_at", "finished_at")


def _mapping(v: Any) -> str | None:
    return None if isinstance(v, dict) else "a mapping"


def _numbers(item: Callable[[Any], str | None]) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if not isinstance(v, list) or not 1 <= len(v) <= MAX_EPISODES or any(item(x) for x in v):
            return f"a list of 1 to {MAX_EPISODES:,} values, each {item(None)}"
        return None
    return check


def _one_of(*allowed: str) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        return None if v in allowed else f"one of {', '.join(allowed)}"
    return check


def _ints(depth: int) -> Callable[[Any], bool]:
    """Whether a value is a list nested ``depth`` deep whose leaves are integers (a D-bank's sets)."""
    def ok(v: Any) -> bool:
        if depth == 0:
            return isinstance(v, int) and not isinstance(v, bool)
        return isinstance(v, list) and all(_ints(depth - 1)(x) for x in v)
    return ok


SEED_MAX = 2**63 - 1
"""The largest D-bank seed: an op's pinned ``seed`` (agent.augment.hd) or a drawn one (32 bits); it lands in the
runtime's JSON text, not an integer column, so :data:`INT_MAX` does not bound it."""


def _seed(v: Any) -> str | None:
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= SEED_MAX
    return None if ok else f"an integer in [0, {SEED_MAX:,}]"


_BANK = {"place": _text(1000), "op": _text(200), "seed": _seed, "pinned": lambda v: None if isinstance(v, bool) else
         "true or false", "diversity": _int, "strength": lambda v: None if _ints(1)(v) and len(v) == 2 else
         "[lo, hi]", "sets": lambda v: None if _ints(3)(v) else "a list per strength of lists of integer sets"}


def _runtime(v: Any) -> str | None:
    """A mapping; its ``d_banks`` (the D-banks the run sampled from, agent.augment.d_banks) a list of banks."""
    if not isinstance(v, dict):
        return "a mapping"
    banks = v.get("d_banks", [])
    if not isinstance(banks, list) or len(banks) > 1000:
        return "a mapping whose d_banks is a list of at most 1,000 banks"
    for bank in banks:
        if not isinstance(bank, dict) or set(bank) != set(_BANK):
            return f"a mapping whose d_banks are mappings of exactly {', '.join(_BANK)}"
        for field, field_check in _BANK.items():
            problem = field_check(bank[field])
            if problem:
                return f"a mapping whose d_banks' {field} is {problem}"
    return None


# Column widths of the runs table (PostgreSQL refuses longer strings; SQLite would keep them silently).
_HOST, _DEVICE, _JOB, _CODE, _PATH = _text(200), _text(100), _optional(_text(100)), _text(100), _text(4096)
_CLAIM = _optional(_text(64))  # the token of the claim a job wrote the record under (runs.claim)
_PLACEMENT = {"host": _HOST, "pid": _int, "device": _DEVICE, "code_version": _CODE}
_PLACEMENT_OPTIONAL = {"job_id": _JOB, "run_dir": _optional(_PATH), "log_path": _optional(_PATH),
                       "runtime": _optional(_runtime), "database": _optional(_text(64))}

# kind -> (required fields, optional fields, whether the key is an integer frame or step)
SCHEMAS: dict[str, tuple[dict[str, Callable], dict[str, Callable], bool]] = {
    "start": ({**_PLACEMENT, "started_at": _optional(_time)}, {**_PLACEMENT_OPTIONAL, "config": _mapping}, False),
    "resume": ({**_PLACEMENT, "frame": _int, "step": _int},
               {**_PLACEMENT_OPTIONAL, "resumed_at": _optional(_time)}, True),
    "eval": ({"returns": _numbers(_num), "lengths": _numbers(_int)}, {}, True),
    "metrics": ({}, {}, True),  # a mapping of metric names to numbers, checked on its own
    "schedule": ({"op": _text(100)}, {}, True),
    "checkpoint": ({"step": _int, "path": _PATH},
                   {"created_at": _optional(_time), "purpose": _one_of(*CHECKPOINT_KINDS), "bytes": _optional(_bytes)},
                   True),
    "probe": ({"frame": _int, "op_spec": _mapping, "strength": _num, "returns": _numbers(_num)},
              {"created_at": _optional(_time)}, False),
    "finish": ({"frames": _int}, {"wall_seconds": _optional(_num), "finished_at": _optional(_time)}, False),
    "fail": ({"status": _one_of(*RUN_STATUSES_FAILED), "error": _optional(_text(100_000))},
             {"finished_at": _optional(_time)}, False),
    "release": ({"released_at": _optional(_time)}, {}, False),
}


def check(where: str, rec: Any) -> dict[str, Any]:
    """``rec`` if it is a valid record (its times made naive UTC, in place), else a :class:`JournalError` that
    starts with ``where``."""
    problem = problem_of(rec)
    if problem:
        raise JournalError(f"{where}: {problem}")
    value = rec["value"]
    for field in TIME_FIELDS if rec["kind"] != "metrics" else ():  # one form of time in the database
        if isinstance(value.get(field), str):
            value[field] = utc_naive(value[field]).isoformat()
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
        return f"{kind} record: claim must be {_CLAIM(rec.get('claim'))}; got {_show(rec.get('claim'))}"
    if kind not in SCHEMAS:
        return (f"unknown record kind {kind!r} (this code knows {', '.join(SCHEMAS)}): is the journal from a "
                "newer augstudy?")
    if _int(attempt) or not 1 <= attempt <= MAX_ATTEMPT:
        return f"{kind} record: attempt must be an integer in [1, {MAX_ATTEMPT:,}]; got {attempt!r}"
    return None


def _key_problem(kind: str, key: Any) -> str | None:
    """What is wrong with the key of a record of a known ``kind``, or None."""
    if not isinstance(key, str):
        return f"{kind} record: key must be a string; got {key!r}"
    _, _, int_key = SCHEMAS[kind]
    if int_key and not (key.isascii() and key.isdigit() and len(key) <= 10 and int(key) <= INT_MAX):
        return (f"{kind} record: key must be a frame or step (an integer in [0, {INT_MAX:,}] as a string); got "
                f"{_show(key)}")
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
            return f"{kind} record: {field} must be {rule(value[field])}; got {_show(value[field])}"
    return _consistency_problem(kind, key, value)


def _metrics_problem(value: dict[str, Any]) -> str | None:
    if len(value) > MAX_METRICS:
        return f"metrics record: at most {MAX_METRICS} metrics; got {len(value)}"
    for name, v in value.items():
        if not name or len(name) > 100:
            return f"metrics record: a metric name is 1 to 100 characters; got {name!r}"
        if _num(v):
            return f"metrics record: {name} must be a number; got {_show(v)}"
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


def _show(v: Any) -> str:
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
