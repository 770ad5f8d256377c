"""An honest ``study status``: a run whose process stops beating is shown stalled, then (its lease lapsed)
recovered as preempted, and ``study retry --preempted`` resumes it from its checkpoint. Real processes: a
local launch of a tiny grid, a job frozen with SIGSTOP (a hung process: alive, silent), ``status`` through
the command line, under a 20-second lease (``AUGSTUDY_LEASE_SECONDS``) so that the bounds pass in seconds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pandas as pd
import pytest

from agent.checkpoint import Checkpoint
from study.grid import load_grid
from study.store import Store, reading
from tests.conftest import study_cmd
from tests.study.processes import child_env, until

# action repeat 10: a 1000-frame episode is 100 agent steps; a checkpoint follows each evaluation
GRID = """\
study: stall
tasks: [cartpole_balance]
seeds: [5]
train_frames: 2000
eval: {every_frames: 1000, episodes: 1}
augmentation: {name: pad_crop, pad: 4}
env: {action_repeat: 10, image_size: 48}
agent: {seed_frames: 500, num_expl_steps: 20, batch_size: 8, hidden_dim: 32, feature_dim: 16, replay_capacity: 300}
launcher: {executor: local, max_parallel: 1, device: cpu}
"""
LEASE = 20  # seconds: heartbeats every 4 s, stalled after 10 s without one, recovered after 20
STALLED = LEASE / 5 * 2.5


def _env() -> dict:
    return child_env(AUGSTUDY_LEASE_SECONDS=str(LEASE))


def _status(db: str, run_root: Path) -> str:
    out = subprocess.run(study_cmd("status", "--db", db, "--run-root", str(run_root)), env=_env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout



@pytest.mark.slow
def test_a_silent_run_is_stalled_then_preempted_and_retry_resumes_it(tmp_path):
    grid = tmp_path / "stall.yaml"
    grid.write_text(GRID)
    run_id = load_grid(grid).runs[0].run_id
    db, run_root = f"sqlite:///{tmp_path / 'stall.db'}", tmp_path / "runs"
    launch = subprocess.Popen(study_cmd("launch", str(grid), "--db", db, "--run-root", str(run_root), "--no-progress"),
                              cwd=tmp_path, env=_env(), start_new_session=True, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        ckpt = Checkpoint(run_root / "stall" / run_id / "checkpoint")

        def checkpointed():
            """a checkpoint of the running run at frame 1000"""
            assert launch.poll() is None, launch.communicate()[0]
            try:
                info = ckpt.info()
            except (OSError, RuntimeError, EOFError):  # being replaced right now
                return None
            return info is not None and info["frame"] >= 1000  # then the retry has one episode left to train

        until(checkpointed, 240)
        pid = Store(db).run_states([run_id])[run_id]["pid"]
        os.kill(pid, signal.SIGSTOP)  # alive but silent: no heartbeat, no record
        lease_until = reading.open_runs(Store(db), "stall").lease_until.iloc[0]  # naive UTC, as the database keeps time

        def left() -> float:
            return (lease_until - pd.Timestamp.now(tz="UTC").tz_localize(None)).total_seconds()

        # timed from the last heartbeat the database holds, not from the stop (a beat may be 4 s old by then):
        # status then judges half a lease before the lapse, however slowly a loaded host starts it
        time.sleep(max(left() - (LEASE - STALLED) + 0.5, 0))
        short = run_id[:reading.short_ids(Store(db))]  # status lists ids by their shortest unique prefix
        row = next(line for line in _status(db, run_root).splitlines() if short in line)
        assert left() > 0, "status took longer than half a lease: it could not judge the stall"
        assert "stalled" in row and "s ago" in row, row
        lapse = left()
        time.sleep(max(lapse, 0) + 1)  # the lease lapses: no heartbeat for its length
        out = _status(db, run_root)
        assert "recovered 1 run(s) whose process is gone" in out, out
        row = next((line for line in out.splitlines() if short in line), out)
        assert "preempted" in row, row
        assert Store(db).run_states([run_id])[run_id]["status"] == "preempted"
    finally:
        os.killpg(launch.pid, signal.SIGKILL)
        launch.wait()

    retry = subprocess.run(study_cmd("retry", "--preempted", "--db", db, "--run-root", str(run_root),
                                     "--executor", "local", "--device", "cpu", "--no-progress"),
                           cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
    assert retry.returncode == 0, retry.stdout + retry.stderr
    runs = reading.runs(Store(db))
    assert list(runs.status) == ["done"] and list(runs.attempt) == [1], runs[["status", "attempt"]]  # resumed
    logs = "".join(p.read_text() for p in run_root.rglob("*_log.out"))
    assert f"run {run_id} resumes attempt 1 from its checkpoint" in logs, logs[-3000:]
