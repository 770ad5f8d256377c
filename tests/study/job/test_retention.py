"""A finished run releases what only a resume needs: a job killed between its finish record and the release leaves
a done run that `study gc` cleans; a run root holding everything (as runs before releasing left it) is cleaned by
the next launch of its grid. Real runs (tiny budgets), real processes, a real SQLite file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from study.grid import load_grid
from study.job.retention import HOLD_ENV, HOLD_FILE, checkpoint_of
from study.store import Store
from tests.study.processes import child_env
from tests.study.tiny_grids import training_grid

TINY = training_grid()


def _study(tmp_path: Path, *args: str, env: dict | None = None, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "study", *args, "--db", f"sqlite:///{tmp_path / 'db.sqlite'}",
                           "--run-root", str(tmp_path / "runs")], cwd=tmp_path, env=env or child_env(),
                          capture_output=True, text=True, timeout=timeout)



def _rows(tmp_path: Path, run_id: str):
    return Store(f"sqlite:///{tmp_path / 'db.sqlite'}").checkpoints(run_id)


def test_sigkill_between_finish_and_release_leaves_a_done_run_that_gc_cleans(tmp_path):
    grid = tmp_path / "tiny.yaml"
    grid.write_text(TINY)
    run_id = load_grid(grid).runs[0].run_id
    run_dir = tmp_path / "runs" / "tiny" / run_id
    launch = subprocess.Popen([sys.executable, "-m", "study", "launch", str(grid), "--db",
                               f"sqlite:///{tmp_path / 'db.sqlite'}", "--run-root", str(tmp_path / "runs"),
                               "--no-progress"], cwd=tmp_path, env=child_env(**{HOLD_ENV: "1"}),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 240
    while not (run_dir / HOLD_FILE).exists():  # the job holds after its finish record, before its release
        assert launch.poll() is None and time.time() < deadline, launch.communicate()[0]
        time.sleep(0.2)
    time.sleep(0.2)  # the pid is written
    os.kill(int((run_dir / HOLD_FILE).read_text()), signal.SIGKILL)
    out = launch.communicate(timeout=120)[0]
    assert launch.returncode == 0 and "tiny: 1/1 runs done" in out, out
    checkpoint = checkpoint_of(run_dir)
    left = checkpoint.files("resume") + checkpoint.files("policy")
    assert checkpoint.path in left and checkpoint.policy_path in left and len(left) >= 3, left  # + a replay chunk

    status = _study(tmp_path, "status")
    assert status.returncode == 0 and "100.0%" in status.stdout and "unfinished" not in status.stdout, status.stdout
    listed = _study(tmp_path, "gc")
    assert listed.returncode == 0, listed.stderr
    assert "would delete" in listed.stdout and f"run {run_id} (keep nothing)" in listed.stdout, listed.stdout
    assert all(p.exists() for p in left)  # listing deletes nothing
    rows = _rows(tmp_path, run_id)
    assert set(rows["kind"]) == {"resume", "policy"} and rows["deleted_at"].isna().all(), rows

    deleted = _study(tmp_path, "gc", "--yes")
    assert deleted.returncode == 0 and "deleted" in deleted.stdout and run_id in deleted.stdout, deleted.stdout
    assert not any(p.exists() for p in left)
    assert sorted(p.name for p in run_dir.rglob("*") if p.is_file() and "checkpoint" in p.parts) == []
    rows = _rows(tmp_path, run_id)
    assert rows["deleted_at"].notna().all() and (rows["bytes"] > 0).all(), rows
    again = _study(tmp_path, "gc")
    assert "would delete 0.0 MB of 0 done runs" in again.stdout, again.stdout
    assert Store(f"sqlite:///{tmp_path / 'db.sqlite'}").run_states([run_id])[run_id]["status"] == "done"


def test_a_relaunch_releases_what_a_done_run_kept_and_its_grid_does_not(tmp_path):
    """A run that kept everything (the job's own default, as every run did before runs released their files) is
    cleaned by the next launch of a grid that keeps nothing; a probe grid's run keeps its policy file."""
    from study.job.runner import RunJob
    from study.launch import resources
    from study.launch.launcher import launch

    # 1,500 frames: the evaluations at 0 and 1,000 are each followed by a checkpoint; updates from step 100 on
    grid = load_grid_text(tmp_path, TINY.replace("executor: local, max_parallel: 1", "executor: debug")
                          .replace("train_frames: 1000", "train_frames: 1500"))
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    store = Store(url, migrate=True)
    store.register(grid)
    run_id = grid.runs[0].run_id
    run_dir = tmp_path / "runs" / "tiny" / run_id
    summary = RunJob(run_id=run_id, db_url=url, run_dir=str(run_dir), device="cpu", database=store.database_id)()
    assert summary["updates"] == resources.updates(grid.runs[0].config) == 25  # what the dry run says
    checkpoint = checkpoint_of(run_dir)
    assert checkpoint.files("resume") and checkpoint.files("policy")  # keep: resume (the default of a bare job)
    report = launch(grid, url, run_root=tmp_path / "runs", progress=False)
    assert report.already_done == 1 and not report.outcomes
    assert not checkpoint.files("resume") and not checkpoint.files("policy")
    assert store.checkpoints(run_id)["deleted_at"].notna().all()


def load_grid_text(tmp_path: Path, text: str):
    path = tmp_path / "tiny.yaml"
    path.write_text(text)
    return load_grid(path)


@pytest.mark.parametrize("keep", ["policy", "resume", "nothing", "auto"])
def test_keep_is_a_launcher_setting(tmp_path, keep):
    grid = load_grid_text(tmp_path, TINY.replace("device: cpu}", f"device: cpu, keep: {keep}}}"))
    assert grid.launcher.keep == keep


def test_keep_errors_name_the_file_and_line(tmp_path):
    from study.errors import GridError

    with pytest.raises(GridError, match=r"tiny.yaml:9: launcher.keep: unknown keep 'all'; valid: auto, policy"):
        load_grid_text(tmp_path, TINY.replace("device: cpu}", "device: cpu, keep: all}"))
    probe = "probe:\n  episodes: 1\n  include:\n    - {augmentation: {name: pad_crop, pad: 4}}\n"
    with pytest.raises(GridError, match=r"launcher.keep: nothing deletes the policy files that this grid's probe"):
        load_grid_text(tmp_path, TINY.replace("device: cpu}", "device: cpu, keep: nothing}") + probe)
