"""study/simulate.py: the simulate executor through the real command line, marked as simulated, and its
records shaped as a real run's (the same evaluation frames and the same CycAug schedule as agent.train)."""

from __future__ import annotations

import math

from click.testing import CliRunner

import study.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from agent.augment import build
from agent.config import AgentConfig, EnvConfig, RunConfig
from agent.train import train
from study import results, simulate
from study.cli import _register, cli
from study.store import Store
from tests.conftest import ROOT


def test_launch_with_the_simulate_executor_fills_the_real_grid_and_says_so(tmp_path):
    _register()
    url = f"sqlite:///{tmp_path / 'sim.db'}"
    args = ["launch", str(ROOT / "grids" / "micro.yaml"), "--executor", "simulate", "--db", url,
            "--run-root", str(tmp_path / "runs"), "--no-progress"]
    first = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert first.exit_code == 0 and "micro: 4/4 runs done" in first.output
    runs = results.runs(url, study="micro")
    assert set(runs.status) == {"done"} and set(runs.device) == {simulate.DEVICE}
    assert runs.code_version.str.startswith(f"simulated ({simulate.MODEL})").all()
    assert all(r["simulated"] and r["model"] == simulate.MODEL for r in runs.runtime)
    assert all((tmp_path / "runs" / "micro" / rid / "journal.jsonl").exists() for rid in runs.run_id)
    eps = results.episodes(url, study="micro")
    assert sorted(set(eps.frame)) == [0, 2000] and len(eps) == 4 * 2 * 2  # the grid's schedule and episodes
    before = Store(url).row_counts()
    again = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert again.exit_code == 0 and Store(url).row_counts() == before  # nothing is simulated twice
    # The planted effect a reader can check: PadCrop beats no augmentation.
    finals = results.final_returns(url, study="micro").groupby("cell").score.mean()
    assert finals["augmentation=pad_crop"] > finals["augmentation=none"]


def test_the_simulated_schedule_and_evaluations_are_the_training_loops():
    config = RunConfig("cartpole_balance", seed=0, train_frames=2000, eval_every_frames=1000, eval_episodes=1,
                       augmentation=build({"name": "cycling", "ops": ["pad_crop", "rand_pr"],
                                           "interval_steps": 45}).spec(),
                       env=EnvConfig(image_size=32, action_repeat=10),
                       agent=AgentConfig(seed_frames=500, num_expl_steps=10, batch_size=4, hidden_dim=16,
                                         feature_dim=8, replay_capacity=500))

    class Recorder:
        evals, schedule_rows = [], []

        def evaluation(self, frame, returns, lengths):
            self.evals.append(frame)

        def metrics(self, frame, values):
            pass

        def schedule(self, step, op):
            self.schedule_rows.append((step, op))

        def checkpoint(self, frame, step, path):
            pass

    rec = Recorder()
    train(config, rec)
    # The first update waits for the first episode (100 steps here); then a switch every 45 steps, at an update.
    assert rec.schedule_rows == simulate.schedule(config) == [(100, "pad_crop"), (136, "rand_pr"), (180, "pad_crop")]
    assert rec.evals == config.eval_frames() == [0, 1000, 2000]


def test_planted_quality_follows_the_documented_effects():
    q = lambda **spec: simulate.quality(build(spec).spec())  # noqa: E731
    assert q(name="translate_hd", strength=4) > q(name="translate_hd", strength=8)  # hardness lowers it
    assert q(name="pad_resize_hd", strength=[0, 16]) < q(name="pad_resize_hd", strength=[8, 8])  # so does a range
    assert q(name="crop_shift_hd", diversity=2) < q(name="crop_shift_hd", diversity=8) < q(name="crop_shift_hd")
    pc, pr = {"name": "pad_crop", "pad": 4}, {"name": "rand_pr"}
    cycaug = q(name="cycling", ops=[pc, pr])
    assert cycaug > q(**pr) > q(**pc) > q(name="none")
    assert q(name="mixing", ops=[pc, pr]) < min(q(**pc), q(**pr))
    assert 200 <= simulate.task_base("walker_run") <= 800 and math.isfinite(simulate.task_base("cup_catch"))
