"""Store: export/load between databases, NaN/inf kept, row counts, and the db commands."""

from __future__ import annotations

import math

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
