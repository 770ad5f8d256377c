"""study.journal.records: what each journal record kind may say. The valid records are the real recorder's, read back
from a real journal; each invalid one is a valid one with one thing changed, as a person editing a file would."""

from __future__ import annotations

import copy

import pytest

from study import journal
from study.errors import JournalError
from study.job.recorder import JournaledRecorder
from study.journal import fields, records

RUN = "0123456789abcdef"


BANK = {"place": "augmentation", "op": "translate_hd", "seed": 7, "pinned": False, "diversity": 1,
        "strength": [8, 8], "sets": [[[4, -4]]]}


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, dict]:
    """One record of every kind, as the real recorder writes them (journal only)."""
    run_dir = tmp_path_factory.mktemp("run")
    rec = JournaledRecorder(RUN, run_dir, None, direct=False)
    rec.start(host="node1", pid=42, device="cpu", job_id=None, code_version="abc", log_path=None,
              config={"task": "walker_run"}, runtime={"threads": 1, "d_banks": [BANK]})
    rec.schedule(0, "rand_pr")
    rec.metrics(1000, {"critic_loss": 0.5, "fps": float("nan")})
    rec.evaluation(1000, [12.5, float("inf")], [1000, 1000])
    rec.checkpoint(1000, 500, "checkpoint.pt")
    rec.resume(1, frame=1000, step=500, host="node2", pid=7, device="cpu", job_id="9", code_version="abc",
               log_path="/tmp/log")
    rec.probe(1000, {"name": "rand_pr", "pad": 8}, 8, [3.0])
    rec.fail("boom")
    rec.finish(frames=2000, wall_seconds=1.5)
    rec.release("resume")
    rec.close()
    out = {}
    for _, r in journal.read(journal.journal_path(run_dir))[0]:
        out.setdefault(r["kind"], r)
    assert set(out) == set(records.SCHEMAS)
    return out


def test_every_record_the_recorder_writes_is_valid(written):
    for rec in written.values():
        assert records.problem_of(rec) is None, rec


def _edit(rec: dict, path: str, value) -> dict:
    rec = copy.deepcopy(rec)
    target, *keys = path.split(".")
    obj = rec
    for k in [target, *keys][:-1]:
        obj = obj[k]
    if value is _DELETE:
        del obj[[target, *keys][-1]]
    else:
        obj[[target, *keys][-1]] = value
    return rec


_DELETE = object()

CASES = [
    ("eval", "value.returns", ["9"], "returns must be a list of 1 to 10,000 values, each a number"),
    ("eval", "value.returns", [True], "each a number"),
    ("eval", "value.lengths", [1000.5, 1000], "each an integer in [0, 2,147,483,647]"),
    ("eval", "value.lengths", [1000], "2 returns but 1 lengths"),
    ("eval", "key", "-5", "key must be a frame or step"),
    ("eval", "key", 1000, "key must be a string"),
    ("eval", "attempt", 99999, "attempt must be an integer in [1, 10,000]"),
    ("eval", "attempt", 0, "attempt must be an integer in [1, 10,000]"),
    ("eval", "attempt", "1", "attempt must be an integer"),
    ("eval", "run_id", "../../etc", "a run id is 16 lowercase hex digits"),
    ("eval", "kind", "evaluation", "unknown record kind 'evaluation'"),
    ("eval", "value", [1, 2], "value must be a mapping"),
    ("eval", "value.extra", 1, "unknown field 'extra'"),
    ("eval", "value.returns", _DELETE, "missing field 'returns'"),
    ("metrics", "value.critic_loss", "0.5", "critic_loss must be a number"),
    ("metrics", "value.", 1.0, "a metric name is 1 to 100 characters"),
    ("start", "value.pid", -1, "pid must be an integer in [0, 2,147,483,647]"),
    ("start", "value.host", "h" * 201, "host must be a string of at most 200 characters"),
    ("start", "value.started_at", "yesterday", "started_at must be an ISO 8601 time"),
    ("start", "value.config", "walker", "config must be a mapping"),
    ("start", "key", "1", "key must be empty"),
    ("start", "value.runtime.d_banks", {"augmentation": BANK}, "runtime must be a mapping whose d_banks is a list"),
    ("start", "value.runtime.d_banks", [{**BANK, "extra": 1}], "d_banks are mappings of exactly place, op, seed"),
    ("start", "value.runtime.d_banks", [{**BANK, "sets": [[[4.5, -4]]]}], "d_banks' sets is a list per strength"),
    ("start", "value.runtime.d_banks", [{**BANK, "pinned": 0}], "d_banks' pinned is true or false"),
    ("start", "value.runtime.d_banks", [{**BANK, "seed": -1}], "d_banks' seed is an integer in [0, 9,223,372,036,854,775,807]"),
    ("resume", "key", "2000", "is not its frame 1000"),
    ("finish", "value.frames", "2000", "frames must be an integer in [0, 2,147,483,647]"),
    ("finish", "value.wall_seconds", "1.5", "wall_seconds must be a number or null"),
    ("fail", "value.status", "done", "status must be one of failed, preempted"),
    ("checkpoint", "value.step", 1.5, "step must be an integer"),
    ("checkpoint", "value.purpose", "replay", "purpose must be one of resume, policy"),
    ("checkpoint", "value.bytes", -1, "bytes must be an integer in [0, 2^63) or null"),
    ("release", "key", "replay", "key must be the kind of checkpoint deleted, one of resume, policy"),
    ("release", "value.released_at", "yesterday", "released_at must be an ISO 8601 time"),
    ("schedule", "value.op", 3, "op must be a string"),
    ("probe", "value.strength", 9.0, "key"),
    ("probe", "value.op_spec", {"pad": 8}, "op_spec must name its operation"),
]


@pytest.mark.parametrize(("kind", "path", "value", "fragment"), CASES, ids=[f"{c[0]}-{c[1]}-{'deleted' if c[2] is _DELETE else repr(c[2])}"[:60] for c in CASES])
def test_an_edited_record_is_refused_naming_where_and_what(written, kind, path, value, fragment):
    bad = _edit(written[kind], path, value) if path != "kind" else {**written[kind], "kind": value}
    with pytest.raises(JournalError) as e:
        records.check("run/journal.jsonl (byte 120)", bad)
    message = str(e.value)
    assert message.startswith("run/journal.jsonl (byte 120): ") and fragment in message, message


def test_a_record_missing_its_envelope_is_refused():
    assert "missing attempt, key" in records.problem_of({"run_id": RUN, "kind": "eval", "value": {}})
    assert "a record is a mapping" in records.problem_of([1])


def _built(time) -> dict[str, dict]:
    """One record of every kind from its builder, every optional field given; ``time`` for each time
    (``records.NOW``: the builder's default, None: not known, as imports and old rows say)."""
    placement = dict(host="node1", pid=42, device="cuda:0", job_id="7_1", code_version="abc", run_dir="/runs/r",
                     log_path="/runs/r/log", database="db1", runtime={"threads": 1})
    return {
        "start": records.start(RUN, 1, **placement, started_at=time, config={"task": "walker_run"}),
        "resume": records.resume(RUN, 1, frame=1000, step=500, **placement, resumed_at=time),
        "eval": records.evaluation(RUN, 1, 1000, [12.5, float("nan")], [1000, 1000]),
        "metrics": records.metrics(RUN, 1, 1000, {"critic_loss": 0.5}),
        "schedule": records.schedule(RUN, 1, 0, "rand_pr"),
        "checkpoint": records.checkpoint(RUN, 1, 1000, 500, "checkpoint.pt", kind="policy", size=10, created_at=time),
        "probe": records.probe(RUN, 1, 1000, {"name": "rand_pr", "pad": 8}, 8, [3.0], created_at=time),
        "finish": records.finish(RUN, 1, frames=2000, wall_seconds=1.5, finished_at=time),
        "fail": records.fail(RUN, 1, error="boom", status="preempted", finished_at=time),
        "release": records.release(RUN, 1, "resume", released_at=time),
    }


@pytest.mark.parametrize("time", [records.NOW, "2026-01-31T12:00:00", None], ids=["now", "given", "unknown"])
def test_every_builder_writes_what_its_schema_allows_and_all_of_it(time):
    built = _built(time)
    assert set(built) == set(records.SCHEMAS)  # a builder per kind
    for kind, rec in built.items():
        assert rec["kind"] == kind and records.check(f"{kind} builder", rec) is rec
        required, optional, _ = records.SCHEMAS[kind]
        if kind != "metrics":  # its fields are the metrics' names
            assert set(rec["value"]) == {*required, *optional}, kind  # no schema field the builder forgot


def test_builders_convert_once_what_a_run_hands_them():
    import numpy as np

    rec = records.evaluation(RUN, 1, np.int64(1000), np.array([1.5, 2.5]), np.array([10, 20]))
    assert rec["key"] == "1000" and rec["value"] == {"returns": [1.5, 2.5], "lengths": [10, 20]}
    assert [type(x) for x in (*rec["value"]["returns"], *rec["value"]["lengths"])] == [float, float, int, int]
    probe = records.probe(RUN, 1, np.int64(1000), {"name": "rand_pr"}, np.int64(8), [np.float32(3.0)])
    assert probe["key"] == records.probe_key(1000, {"name": "rand_pr"}, 8.0) and probe["value"]["strength"] == 8.0
    assert type(probe["value"]["returns"][0]) is float
    assert records.finish(RUN, 1, frames=2000, wall_seconds=None, finished_at=None)["value"] == {
        "frames": 2000, "wall_seconds": None, "finished_at": None}
    assert records.start(RUN, 1, host="h", pid=0, device="cpu", job_id=None, code_version="v", run_dir=None,
                         log_path=None, started_at=None)["value"].keys() == {
        "host", "pid", "device", "job_id", "code_version", "run_dir", "log_path", "started_at"}  # as imports write


def test_a_runs_real_d_bank_lands_whatever_its_drawn_seed():
    """Drawn bank seeds take 32 bits and pinned ones up to 2^63 - 1: past a 32-bit column's integer, yet a valid
    start record (the runtime is JSON text), as every run of an -HD cell writes it."""
    from agent.augment import bank_seed, d_banks

    spec = {"name": "translate_hd", "strength": 8, "diversity": 1}
    seed = next(s for s in range(100) if bank_seed(s) > fields.INT_MAX)
    pinned = {**spec, "seed": 2**63 - 1}
    for banks in (d_banks(spec, seed), d_banks(pinned, 0)):
        assert banks and banks[0]["seed"] > fields.INT_MAX
        rec = records.start(RUN, 1, host="node1", pid=42, device="cpu", job_id=None, code_version="abc",
                            run_dir=None, log_path=None, config={"task": "walker_run"}, runtime={"d_banks": banks})
        records.check("run/journal.jsonl (byte 0)", rec)
