"""The launcher: planning (what to launch, what is still held), settings overrides, retry and cancel."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pandas as pd
import pytest

from study.errors import LaunchError
from study.grid import load_grid, parse_grid
from study.journal import records
from study.launch.launcher import plan, retry
from study.store import Store, reading
from tests.study.attempts import begin
from tests.study.tiny_grids import training_grid

MICRO = Path(__file__).resolve().parents[3] / "grids" / "micro.yaml"
TINY = training_grid("{executor: debug, device: cpu}")


def _dead_pid() -> int:
    pid = 2**22 - 7
    while True:
        try:
            os.kill(pid, 0)
            pid -= 1
        except ProcessLookupError:
            return pid
        except PermissionError:
            pid -= 1


def _start(store: Store, run_id: str, pid: int, job_id: str | None = None) -> int:
    return begin(store, run_id, host=socket.gethostname(), pid=pid, job_id=job_id)


def test_plan_launches_dead_and_pending_runs_and_leaves_live_ones(tmp_path):
    grid = load_grid(MICRO)
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    store.register(grid)
    ids = [r.run_id for r in grid.runs]
    _start(store, ids[0], os.getpid())  # alive: this process
    _start(store, ids[1], _dead_pid())  # died without a word
    attempt = _start(store, ids[2], os.getpid())
    store.ingest([("test", records.finish(ids[2], attempt, frames=2000, wall_seconds=1.0))])
    todo, running, done = plan(store, ids)
    assert running == [ids[0]] and done == 1 and sorted(todo) == sorted([ids[1], ids[3]])
    assert store.run_states([ids[1]])[ids[1]]["status"] == "preempted"


def test_plan_never_resubmits_a_run_slurm_may_still_hold(tmp_path, monkeypatch):
    grid = load_grid(MICRO)
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    store.register(grid)
    ids = [r.run_id for r in grid.runs]
    store.set_submitted({ids[0]: "41_0"})  # submitted, still pending in the queue
    monkeypatch.setenv("PATH", str(tmp_path))  # no squeue here: the scheduler cannot be asked
    todo, running, _ = plan(store, ids)
    assert running == [ids[0]] and ids[0] not in todo


def test_command_line_overrides_the_grids_launcher_settings():
    grid = parse_grid(TINY.replace("launcher: {executor: debug, device: cpu}",
                                   "launcher: {executor: slurm, partition: gpu, sbatch: {qos: high}}"), "t.yaml")
    settings = grid.launcher.with_overrides(partition="debug", timeout_min=30, executor=None, mem_gb=None)
    assert (settings.executor, settings.partition, settings.timeout_min, settings.sbatch) == \
        ("slurm", "debug", 30, {"qos": "high"})
    with pytest.raises(LaunchError, match="unknown executor 'k8s'; valid: debug, local, slurm"):
        grid.launcher.with_overrides(executor="k8s")


def test_retry_failed_runs_a_failed_run_again(tmp_path):
    grid = parse_grid(TINY, str(tmp_path / "tiny.yaml"))
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    store = Store(url, migrate=True)
    store.register(grid)
    rid = grid.runs[0].run_id
    attempt = _start(store, rid, os.getpid())
    store.ingest([("test", records.fail(rid, attempt, error="RuntimeError: boom"))])
    report = retry(url, statuses=("failed",), overrides={"executor": "debug", "device": "cpu"},
                   progress=False, run_root=tmp_path / "runs")
    assert report.launched == 1 and report.ok
    runs = reading.runs(store)
    assert list(runs["status"]) == ["done"] and list(runs["attempt"]) == [2]  # no checkpoint: a new attempt
    assert sorted(set(reading.episodes(store)["frame"])) == [0, 1000]


def test_probe_evaluates_the_final_policy_under_each_augmentation(tmp_path):
    import json

    from click.testing import CliRunner

    from study import cli
    from study.launch.launcher import launch

    text = TINY + "probe:\n  episodes: 1\n  include:\n    - {augmentation: {name: pad_crop, pad: 4}}\n"
    path = tmp_path / "tiny.yaml"
    path.write_text(text)
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    grid = load_grid(path)
    assert launch(grid, url, run_root=tmp_path / "runs", progress=False).ok
    # Done: the resume state is released, the policy file alone stays (the grid probes the run: keep auto).
    from study.job.retention import checkpoint_of

    checkpoint = checkpoint_of(tmp_path / "runs" / "tiny" / grid.runs[0].run_id)
    assert not checkpoint.files("resume") and checkpoint.files("policy") == [checkpoint.policy_path]
    assert checkpoint.policy_path.stat().st_size < 15_000_000
    rows = Store(url).checkpoints(grid.runs[0].run_id).set_index("kind")
    assert pd.notna(rows.loc["resume", "deleted_at"])
    assert pd.isna(rows.loc["policy", "deleted_at"]) and rows.loc["policy", "bytes"] > 0
    cli.register_commands()
    result = CliRunner().invoke(cli.cli, ["probe", str(path), "--db", url, "--no-progress",
                                              "--run-root", str(tmp_path / "runs")])
    assert result.exit_code == 0, (result.output, result.exception)
    out = json.loads(next((tmp_path / "runs").rglob("probe.json")).read_text())
    assert [r["augmentation"]["name"] for r in out["results"]] == ["none", "pad_crop"]
    assert out["results"][0]["hardness"] == 1.0 and out["step"] == 100
    probes = reading.probes(Store(url))
    assert sorted(probes.op.unique()) == ["none", "pad_crop"]
    assert len(probes) == 2 and set(probes.strength) == {0.0, 4.0}  # one episode per augmentation
    clean = probes[probes.op == "none"]["return"].iloc[0]
    assert clean == out["results"][0]["returns"][0]


def test_journal_only_probes_are_landed_before_probe_returns(tmp_path):
    """Simulated probe jobs write their journals only (as Slurm jobs on SQLite do): `study probe` lands them."""
    from study.launch.launcher import launch, launcher_console
    from study.launch.probe import probe_grid
    from tests.study.tiny_grids import tiny_grid

    probe = "probe:\n  episodes: 1\n  include:\n    - {augmentation: {name: pad_crop, pad: 4}}\n"
    grid = parse_grid(tiny_grid("sim", seeds="[1, 2]") + probe, "sim.yaml")
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    assert launch(grid, url, run_root=tmp_path / "runs", progress=False).done == 2
    report = probe_grid(grid, url, grid.launcher, launcher_console(), run_root=tmp_path / "runs")
    assert report.ok and report.done == 2
    probes = reading.probes(Store(url))
    assert len(probes) == 4 and sorted(probes.op.unique()) == ["none", "pad_crop"]
