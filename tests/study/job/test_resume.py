"""Checkpoint and resume: a run killed with SIGKILL and relaunched ends with exactly the evaluation rows
of an uninterrupted twin (same config, another study name), in the same attempt, none lost or duplicated.

Exact equality (no float tolerance): both runs execute the same code on the same CPU with the same
thread count, every RNG is restored, and the resumed run replays the episode's reset from the task RNG.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agent.checkpoint import Checkpoint
from study.grid import load_grid
from study.store import Store, reading

ROOT = Path(__file__).resolve().parents[3]

# Tiny but real: action repeat 10 makes a 1000-frame episode 100 agent steps; evaluations at frames 0,
# 1000, 2000 each fall on an episode boundary, so each is followed by a checkpoint.
GRID = """\
study: {name}
tasks: [cartpole_balance]
seeds: [3]
train_frames: 2000
eval: {{every_frames: 1000, episodes: 1}}
augmentation: {{name: pad_crop, pad: 4}}
env: {{action_repeat: 10, image_size: 48}}
agent: {{seed_frames: 500, num_expl_steps: 20, batch_size: 8, hidden_dim: 32, feature_dim: 16, replay_capacity: 150}}
launcher: {{executor: local, max_parallel: 1, device: cpu}}
"""


def _launch(tmp_path: Path, name: str) -> subprocess.Popen:
    path = tmp_path / f"{name}.yaml"
    path.write_text(GRID.format(name=name))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.Popen([sys.executable, "-m", "study", "launch", str(path), "--db", _db(tmp_path, name),
                             "--run-root", str(tmp_path / f"runs_{name}"), "--no-progress"],
                            cwd=tmp_path, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _db(tmp_path: Path, name: str = "killed") -> str:
    # One database (and run root) per study: the twin is the same run (same resolved configuration, so the
    # same run id), trained uninterrupted beside the killed one.
    return f"sqlite:///{tmp_path / f'{name}.db'}"


def _evals(store: Store, study: str) -> list[tuple]:
    df = reading.episodes(store, study)
    return [tuple(r) for r in df[["frame", "episode", "return", "length"]].itertuples(index=False)]


def test_sigkill_then_relaunch_matches_uninterrupted_twin(tmp_path):
    twin = _launch(tmp_path, "twin")
    killed = _launch(tmp_path, "killed")
    run_id = load_grid_run_id(tmp_path, "killed")
    ckpt = Checkpoint(tmp_path / "runs_killed" / "killed" / run_id / "checkpoint")
    deadline = time.time() + 240
    while time.time() < deadline:  # wait for the checkpoint after the evaluation at frame 1000
        info = _info(ckpt)
        if info and info["frame"] >= 1000:
            break
        assert killed.poll() is None, killed.communicate()[0]
        time.sleep(0.2)
    else:
        pytest.fail("no checkpoint at frame 1000 in time")
    os.killpg(killed.pid, signal.SIGKILL)
    killed.wait()
    store = Store(_db(tmp_path))
    assert store.run_states([run_id])[run_id]["status"] == "running"  # died without a word
    relaunch = _launch(tmp_path, "killed")
    out = relaunch.communicate(timeout=300)[0]
    assert relaunch.returncode == 0, out
    assert twin.wait(timeout=300) == 0, twin.communicate()[0]
    twin_store = Store(_db(tmp_path, "twin"))
    for s in (store, twin_store):
        runs = reading.runs(s)
        assert set(runs["status"]) == {"done"} and set(runs["attempt"]) == {1}, runs[["study", "status", "attempt"]]
    killed_rows, twin_rows = _evals(store, "killed"), _evals(twin_store, "twin")
    assert [r[0] for r in twin_rows] == [0, 1000, 2000]
    assert killed_rows == twin_rows
    assert store.row_counts()["eval_episodes"] == 3  # no row of the interrupted process left over
    logs = "".join(p.read_text() for p in (tmp_path / "runs_killed" / "killed").rglob("*_log.out"))
    assert f"run {run_id} resumes attempt 1 from its checkpoint at frame 1000" in logs, logs[-3000:]


def load_grid_run_id(tmp_path: Path, name: str) -> str:
    return load_grid(tmp_path / f"{name}.yaml").runs[0].run_id


def _info(ckpt: Checkpoint):
    try:
        return ckpt.info()
    except (OSError, RuntimeError, EOFError):  # being replaced right now
        return None
