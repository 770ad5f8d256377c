"""End to end: the README's main job on the micro-grid, for real (dm_control rendering, SQLite file)."""

import hashlib
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, study_cmd


def table_digest(db) -> str:
    con = sqlite3.connect(db)
    h = hashlib.sha256()
    for table in ("studies", "cells", "runs", "eval_episodes", "train_metrics", "aug_schedule"):
        for row in con.execute(f"SELECT * FROM {table} ORDER BY 1"):  # noqa: S608 (fixed table names)
            h.update(repr(row).encode())
    return h.hexdigest()


def _watch_a_run_between_evaluations(launch: subprocess.Popen, db, env, cwd) -> None:
    """While the launch runs: a run past its first training episode (frame 1,000) and before its next
    evaluation (2,000) has a progress line in its log, and ``study status`` shows its frames there."""
    deadline = time.time() + 900
    while time.time() < deadline:
        assert launch.poll() is None, "the launch ended before a run was seen between its evaluations"
        try:
            con = sqlite3.connect(db, timeout=5)
            row = con.execute("SELECT id, log_path FROM runs WHERE status = 'running' AND frames_done = 1000 "
                              "AND log_path IS NOT NULL").fetchone()
            con.close()
        except sqlite3.OperationalError:  # not created yet, or locked for a moment
            row = None
        if row:
            break
        time.sleep(0.5)
    else:
        pytest.fail("no run between its evaluations within 900 s")
    run_id, log_path = row
    log = Path(log_path).read_text()
    assert f"augstudy: run {run_id} frame 1,000/2,000 (50.0%) episode return" in log, log[-2000:]
    assert f"augstudy: run {run_id} frame 0/2,000 (0.0%) evaluation return" in log, log[-2000:]
    status = subprocess.run(study_cmd("status", "--runs", "10"), env=env, capture_output=True, text=True, cwd=cwd,
                            timeout=120)
    line = next(line for line in status.stdout.splitlines() if run_id[:8] in line)  # ids by a unique prefix
    assert "running" in line and "1,000/2,000" in line and "s ago" in line, status.stdout


@pytest.mark.slow
def test_micro_grid_end_to_end(tmp_path, subprocess_env):
    grid = str(ROOT / "grids" / "micro.yaml")
    launch = study_cmd("launch", grid, "--run-root", str(tmp_path / "runs"), "--no-progress")
    db = tmp_path / "study.db"
    running = subprocess.Popen(launch, env=subprocess_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=tmp_path)
    _watch_a_run_between_evaluations(running, db, subprocess_env, tmp_path)
    stdout, stderr = running.communicate(timeout=1500)
    assert running.returncode == 0, stdout + stderr
    assert "micro: 4/4 runs done" in stdout

    con = sqlite3.connect(db)
    assert con.execute("SELECT status, count(*) FROM runs GROUP BY status").fetchall() == [("done", 4)]
    per_run = con.execute("SELECT run_id, count(*), group_concat(DISTINCT frame) FROM eval_episodes "
                          "GROUP BY run_id").fetchall()
    assert len(per_run) == 4 and all(n == 2 and frames == "0,2000" for _, n, frames in per_run)
    host, device, version, config = con.execute("SELECT host, device, code_version, config FROM runs").fetchone()
    assert host and device == "cpu" and version and '"pad_crop"' in "".join(
        r[0] for r in con.execute("SELECT config FROM runs"))
    assert con.execute("SELECT count(*) FROM train_metrics WHERE name = 'critic_loss'").fetchone()[0] == 4  # once per run: its second episode updates
    # Done runs release what only a resume needs (the grid probes nothing: keep auto keeps nothing), and say so.
    assert con.execute("SELECT kind, count(*), min(bytes) > 0, count(deleted_at) FROM checkpoints GROUP BY kind "
                       "ORDER BY kind").fetchall() == [("policy", 4, 1, 4), ("resume", 4, 1, 4)]
    con.close()
    for run_dir in (tmp_path / "runs" / "micro").iterdir():
        if run_dir.name != "submitit":
            size = sum(p.stat().st_size for p in run_dir.rglob("*") if p.is_file())
            assert size < 1_000_000 and not (run_dir / "checkpoint" / "checkpoint.pt").exists(), (run_dir, size)

    before = table_digest(db)
    again = subprocess.run(launch, env=subprocess_env, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert again.returncode == 0 and "0 to launch" in again.stderr
    assert table_digest(db) == before  # launching again starts no run and changes no row

    report = subprocess.run(study_cmd("report", "study", "micro", "--reps", "500"), env=subprocess_env,
                            capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert report.returncode == 0, report.stderr
    out_dir = tmp_path / "reports" / "micro"
    for name in ("learning_curves.png", "learning_curves.pdf", "final_returns.csv", "final_returns.md"):
        assert (out_dir / name).stat().st_size > 0
    csv = (out_dir / "final_returns.csv").read_text().splitlines()
    assert csv[0].startswith("cell,task,runs") and len(csv) == 3
    assert all(",cartpole_balance,2,2000," in line for line in csv[1:])
