"""The plan's resources: the dry run's RAM and disk figures held to what the real replay measures, packs that cannot
fit a node refused in one line, a budget that never trains refused naming both keys."""

from __future__ import annotations

import re

import numpy as np
import pytest
from click.testing import CliRunner

from agent.checkpoint import Checkpoint, _rows, _save
from agent.replay import ReplayBuffer
from study import cli
from study.errors import GridError, LaunchError
from study.grid import load_grid, parse_grid
from study.launch import resources
from study.launch.resources import check_fits
from tests.conftest import ROOT


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def _measured_bytes_per_transition(tmp_path, frame_shape=(3, 84, 84), action_shape=(1,), n=4000) -> tuple[float, float]:
    """Bytes one transition takes in a real replay as it fills (resident memory), and in a real checkpoint chunk."""
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (8, *frame_shape), dtype=np.uint8)  # a few frames, reused: only the replay grows
    replay = ReplayBuffer(100_000, frame_shape, action_shape, 3, 3, 0.99, seed=0)
    action = np.zeros(action_shape, np.float32)
    before = _rss()
    replay.add(frames[0], None, 0.0, 1.0, first=True, last=False)
    for i in range(1, n):
        replay.add(frames[i % 8], action, 1.0, 1.0, first=False, last=False)
    in_memory = (_rss() - before) / n
    slots, _ = Checkpoint._slot_arrays(replay, replay.state_dict())
    chunk = tmp_path / "chunk.pt"
    _save({k: _rows(v, np.arange(n)) for k, v in slots.items()}, chunk)  # what Checkpoint.save writes
    return in_memory, chunk.stat().st_size / n


def test_the_dry_runs_figures_hold_to_the_replays_measured_bytes_per_transition(tmp_path):
    cli.register_commands()
    out = CliRunner().invoke(cli.cli, ["launch", str(ROOT / "grids" / "dmc.yaml"), "--dry-run",
                                       "--db", f"sqlite:///{tmp_path / 'x.db'}"]).output
    m = re.search(r"peak RAM up to ([\d,.]+) GB \(replay ([\d,.]+) GB: ([\d,]+) transitions x ([\d,]+) B;", out)
    assert m, out
    ram, replay, transitions, per = (float(m[1].replace(",", "")), float(m[2].replace(",", "")),
                                     int(m[3].replace(",", "")), int(m[4].replace(",", "")))
    disk = float(re.search(r"disk up to ([\d,.]+) GB while it runs", out)[1].replace(",", ""))
    in_memory, on_disk = _measured_bytes_per_transition(tmp_path)
    assert transitions == 751_500  # 750k agent steps of 1.5M frames at action repeat 2, a first step per episode
    assert abs(per - in_memory) / in_memory < 0.10, (per, in_memory)
    assert abs(replay * 1e9 / transitions - in_memory) / in_memory < 0.10, (replay, in_memory)
    assert abs(disk * 1e9 / transitions - on_disk) / on_disk < 0.10, (disk, on_disk)  # the chunks are the replay
    assert replay < ram < replay * 1.3, (ram, replay)  # the replay is most of a run, not all of it
    assert "updates/run" in out and "374,000" in out  # (750,000 - 2,000 seed steps) / 2
    assert re.search(r"dmc in all: [\d,]+ RAM-GB-hours at 40 frames/s", out), out


def test_a_pack_that_cannot_fit_a_node_is_refused_naming_the_numbers():
    grid = load_grid(ROOT / "grids" / "dmc.yaml")
    settings = grid.launcher.with_overrides(runs_per_job=8, memory_per_node=128)
    ram = [(f"run {r.run_id}", resources.of_run(r.config, "nothing").ram) for r in grid.runs[:8]]
    with pytest.raises(LaunchError) as e:
        check_fits(ram, 8, settings)
    message, sizes = str(e.value), sorted((size for _, size in ram), reverse=True)
    fit = max(k for k in range(1, 9) if sum(sizes[:k]) <= 128e9)
    assert "\n" not in message and f"launcher.runs_per_job 8: 8 runs of up to {resources.fmt(sizes[0])}" in message
    assert f"need {resources.fmt(sum(sizes))}, more than a node's 128.0 GB (launcher.memory_per_node); " \
           f"pack at most {fit} runs per job" in message, message
    assert 5 <= fit < 8
    check_fits(ram, fit, settings)  # that many fit


def test_slurm_asks_the_plans_memory_unless_the_grid_says(tmp_path):
    from study.job.runner import RunJob

    grid = load_grid(ROOT / "grids" / "hardness_probe.yaml")
    jobs = [RunJob(run_id=r.run_id, db_url="sqlite://", run_dir=str(tmp_path), config=r.config.to_dict(), keep="policy")
            for r in grid.runs[:4]]
    planned = resources.for_jobs(jobs, grid.launcher.with_overrides(executor="slurm", mem_gb=0, runs_per_job=2,
                                                                     memory_per_node=512))
    per_run = resources.of_run(grid.runs[0].config, "policy").ram
    assert planned.mem_gb == int(np.ceil(2 * per_run * 1.1 / 1e9))
    given = grid.launcher.with_overrides(executor="slurm", mem_gb=40, memory_per_node=512)
    assert resources.for_jobs(jobs, given).mem_gb == 40


def test_a_budget_that_never_trains_is_refused_naming_both_keys():
    text = ("study: t\ntasks: [cartpole_balance]\nseeds: 1\ntrain_frames: 1000\naugmentation: none\n"
            "agent: {seed_frames: 1000}\n")
    with pytest.raises(GridError) as e:
        parse_grid(text, "t.yaml")
    assert str(e.value).startswith("t.yaml:4: train_frames: 1,000 is at or below agent.seed_frames 1,000"), e.value
    assert parse_grid(text.replace("seed_frames: 1000", "seed_frames: 998"), "t.yaml").runs


def test_updates_per_run_follow_the_training_loop():
    micro = load_grid(ROOT / "grids" / "micro.yaml")
    assert resources.updates(micro.runs[0].config) == 250  # its second episode updates: 500 steps, one in two
