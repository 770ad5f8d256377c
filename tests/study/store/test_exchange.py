"""Store: export/load between databases, NaN/inf kept, row counts, and the db commands."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from click.testing import CliRunner

from study import results
from study.cli import cli, register_commands
from study.errors import ConfigError, DatabaseError
from study.job.recorder import JournaledRecorder
from study.store import Store, reading
from study.store.models import SCHEMA_VERSION
from tests.study.test_results import build_small_db


def _cli(*args: str) -> str:
    register_commands()
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture
def source(tmp_path):
    url = build_small_db(tmp_path / "source.db")
    store = Store(url)
    rid = results.runs(store, status="done").run_id.iloc[0]
    rec = JournaledRecorder(rid, tmp_path / "runs" / rid, url)  # a done run gets probes and a checkpoint
    rec.attempt = store.run_states([rid])[rid]["attempt"]
    rec.metrics(2000, {"loss": math.inf, "q": math.nan})
    rec.schedule(0, "none")
    rec.checkpoint(2000, 1000, "/ckpt/2000.pt")
    rec.probe(2000, {"name": "pad_crop", "pad": 8}, 8.0, [1.0, math.nan])
    rec.close()
    return url


@pytest.mark.parametrize("suffix", [".jsonl", ".jsonl.gz"])
def test_export_then_load_into_another_database(source, tmp_path, suffix):
    out = tmp_path / f"small{suffix}"
    assert "12 runs" in _cli("db", "export", "--db", source, "--study", "small", "--out", str(out))
    target = f"sqlite:///{tmp_path / 'target.db'}"
    first = _cli("db", "load", str(out), "--db", target)
    assert "already there" in first and " 0 records added" not in first
    assert " 0 records added" in _cli("db", "load", str(out), "--db", target)
    a, b = Store(source), Store(target)
    assert a.row_counts() | {"journal_progress": 0} == b.row_counts() | {"journal_progress": 0}
    cols = ["run_id", "cell", "task", "seed", "status", "attempt", "frames_done", "host", "started_at",
            "finished_at", "wall_seconds", "error", "config", "params"]
    assert reading.runs(a)[cols].astype(str).equals(reading.runs(b)[cols].astype(str))
    ea, eb = reading.episodes(a), reading.episodes(b)
    assert ea.drop(columns="return").equals(eb.drop(columns="return"))
    assert ea["return"].equals(eb["return"])  # NaN where NaN
    pa, pb = reading.probes(a), reading.probes(b)
    assert math.isnan(pb["return"].iloc[1]) and pa.drop(columns="return").equals(pb.drop(columns="return"))
    with b.engine.connect() as conn:
        metrics = dict(conn.exec_driver_sql("SELECT name, value FROM train_metrics").all())
    assert metrics == {"loss": math.inf, "q": None}  # inf is stored as inf, NaN as NULL


def test_load_refuses_a_file_that_is_not_an_export(tmp_path):
    bad = tmp_path / "x.jsonl"
    bad.write_text('{"hello": 1}\n')
    with pytest.raises(ConfigError, match="not an augstudy study export"):
        from study.store.exchange import load_study

        load_study(Store(f"sqlite:///{tmp_path / 't.db'}", migrate=True), bad)


def test_export_of_an_unknown_study_names_the_known_ones(source):
    from study.store.exchange import export_study

    with pytest.raises(DatabaseError, match="no study 'nope'; studies there: small"):
        export_study(Store(source), "nope", "/tmp/never-written.jsonl")


def test_db_info_counts_per_table_and_study(source):
    out = _cli("db", "info", "--db", source)
    assert f"url: {source}" in out and f"schema version: {SCHEMA_VERSION}" in out
    assert "eval_episodes      70" in out and "probe_results      2" in out
    assert "small" in out.splitlines()[-1]


def test_every_option_has_help():
    register_commands()
    from study.commands.db import BENCH_COMMANDS, COMMANDS

    def walk(cmd):
        yield cmd
        for sub in getattr(cmd, "commands", {}).values():
            yield from walk(sub)

    for top in COMMANDS + BENCH_COMMANDS:
        for cmd in walk(top):
            assert cmd.help, cmd.name
            for param in cmd.params:
                if param.param_type_name == "option":
                    assert param.help, (cmd.name, param.name)


def _skipping_study(tmp_path, seeds: int = 5):
    """Study ``tiny`` of ``seeds`` runs in a real SQLite file: the first run done (simulate executor), the others
    skipped by an adaptive study with reason ``"adaptive study tiny: cell none stopped after wave 1"``, the last
    one then taken back and run by a launch that wanted it. Returns (url, grid, run ids, reason)."""
    from study.grid import parse_grid
    from study.launch.launcher import launch
    from tests.study.tiny_grids import tiny_grid

    url = f"sqlite:///{tmp_path / 'source.db'}"
    grid = parse_grid(tiny_grid("tiny", seeds=str(list(range(1, seeds + 1)))), "tiny.yaml")
    ids, why = [r.run_id for r in grid.runs], "adaptive study tiny: cell none stopped after wave 1"
    store = Store(url, migrate=True)
    store.register(grid)
    assert launch(grid, url, run_root=tmp_path / "runs", progress=False, only={ids[0]}).ok
    assert store.skip({rid: why for rid in ids[1:]}) == ids[1:]
    assert launch(grid, url, run_root=tmp_path / "runs", progress=False, only={ids[-1]}).ok  # taken back, run
    store.close()
    return url, grid, ids, why


def _export(url, tmp_path) -> str:
    out = tmp_path / "tiny.jsonl"
    _cli("db", "export", "--db", url, "--study", "tiny", "--out", str(out))
    return str(out)


def test_a_skipped_run_comes_back_skipped_with_its_reason_and_a_launch_still_runs_it(tmp_path):
    from study.launch.launcher import launch

    source, grid, ids, why = _skipping_study(tmp_path)
    out = _export(source, tmp_path)
    target = f"sqlite:///{tmp_path / 'target.db'}"
    assert "3 runs skipped as exported, 0 kept" in _cli("db", "load", out, "--db", target)
    again = _cli("db", "load", out, "--db", target)  # twice: nothing added, no reason written twice
    assert " 0 records added" in again and "3 runs skipped as exported, 0 kept" in again, again
    store = Store(target)
    states = store.run_states(ids)
    assert [states[rid]["status"] for rid in ids] == ["done", "skipped", "skipped", "skipped", "done"]
    listed = results.skipped(store)
    assert sorted(listed.run_id) == sorted(ids[1:4]) and (listed.reason == why).all()
    reasons = results.runs(store, study="tiny").set_index("run_id").skip_reason
    assert reasons[ids[-1]].startswith(f"{why}; launched after all for study tiny at ")  # its history travels
    assert reasons[ids[-1]] == results.runs(Store(source), study="tiny").set_index("run_id").skip_reason[ids[-1]]
    assert set(results.excluded(store, study="tiny").run_id) == set(ids[1:4])
    with pytest.warns(results.ExcludedRunsWarning, match="3 skipped: adaptive study tiny"):
        assert results.final_scores(store, protocol="runs")["base"].shape == (2, 1)  # the skipped runs in no score
    assert launch(grid, target, run_root=tmp_path / "target-runs", progress=False).ok  # wants every seed
    states = store.run_states(ids)
    assert {s["status"] for s in states.values()} == {"done"}
    reasons = results.runs(store, study="tiny").set_index("run_id").skip_reason
    assert reasons[ids[1:4]].str.startswith(f"{why}; launched after all for study tiny at ").all()
    store.close()


def test_a_skip_in_an_export_never_downgrades_what_the_target_database_holds(tmp_path):
    from study.launch.launcher import launch

    source, grid, ids, why = _skipping_study(tmp_path)
    out = _export(source, tmp_path)
    target = f"sqlite:///{tmp_path / 'target.db'}"
    store = Store(target, migrate=True)
    store.register(grid)
    assert launch(grid, target, run_root=tmp_path / "target-runs", progress=False, only={ids[1]}).ok  # done here
    assert store.skip({ids[3]: "adaptive study other: cell none stopped after wave 2"}) == [ids[3]]
    assert store.claim([ids[2]], "host:1:launcher") == [ids[2]]  # a launcher here is about to run it
    before = results.runs(store, study="tiny").set_index("run_id")
    loaded = _cli("db", "load", out, "--db", target)
    assert "0 runs skipped as exported, 3 kept as this database has them" in loaded, loaded
    _cli("db", "load", out, "--db", target)
    states = store.run_states(ids)
    assert [states[rid]["status"] for rid in ids] == ["done", "done", "pending", "skipped", "done"]
    assert states[ids[2]]["leased"] == "host:1:launcher"
    after = results.runs(store, study="tiny").set_index("run_id")
    assert after.skip_reason[ids[3]] == "adaptive study other: cell none stopped after wave 2"  # this database's
    assert after.skip_reason[ids[1]] is None and after.skip_reason[ids[2]] is None  # run or claimed here: not skipped
    assert after.loc[ids[1], ["finished_at", "frames_done"]].equals(before.loc[ids[1], ["finished_at", "frames_done"]])
    store.close()


@pytest.mark.parametrize(("change", "message"), [
    ({"status": "done"}, r"status must be skipped \(a run line's only status; the others come from the run's "
                         r"records\) or absent; got 'done'"),
    ({"skip_reason": 7}, "skip_reason must be a string of at most 10000 characters or null; got 7"),
    ({"skip_reason": "x" * 10_001}, "skip_reason must be a string of at most 10000 characters or null; got 'xxx"),
    ({"status": "skipped", "skip_reason": None}, "a skipped run needs its skip_reason"),
], ids=["status-done", "reason-not-a-string", "reason-too-long", "skipped-without-reason"])
def test_load_refuses_a_run_line_whose_skip_is_malformed(tmp_path, change, message):
    import json

    from study.store.exchange import load_study

    source, _, ids, _ = _skipping_study(tmp_path, seeds=2)  # its second run taken back: a reason, no status
    out = _export(source, tmp_path)
    lines = [json.loads(line) for line in Path(out).read_text().splitlines()]
    n = next(i for i, obj in enumerate(lines) if obj.get("run_id") == ids[1] and obj.get("type") == "run")
    lines[n].update(change)
    Path(out).write_text("".join(json.dumps(obj) + "\n" for obj in lines))
    target = Store(f"sqlite:///{tmp_path / 'target.db'}", migrate=True)
    with pytest.raises(ConfigError, match=f"^{out}:{n + 1}: run {ids[1]}: {message}"):
        load_study(target, out)
    assert target.studies() == []  # nothing loaded
