"""study/job/simulate.py: the simulate executor through the real command line, marked as simulated, and its
records shaped as a real run's (the same evaluation frames and the same CycAug schedule as agent.train)."""

from __future__ import annotations

import math

from click.testing import CliRunner

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from agent.augment import build
from agent.config import AgentConfig, EnvConfig, RunConfig
from agent.train import train
from study import results
from study.cli import cli, register_commands
from study.job import simulate
from study.store import Store
from tests.conftest import ROOT


def test_launch_with_the_simulate_executor_fills_the_real_grid_and_says_so(tmp_path):
    register_commands()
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
    assert sorted(set(eps.frame)) == [0, 2000] and len(eps) == 4 * 2 * 1  # the grid's schedule and episodes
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


BANK_GRID = """\
study: banks
tasks: [cartpole_balance]
seeds: 10
train_frames: 2000
eval: {every_frames: 2000, episodes: 1}
agent: {seed_frames: 1000}
axes:
  augmentation:
    - {name: translate_hd, strength: 8, diversity: 1}
    - {name: translate_hd, strength: 8, diversity: 1, seed: 5}
    - {name: composing, ops: [{name: translate_hd, diversity: 2}, {name: translate_hd, diversity: 2}]}
"""


def test_each_runs_d_bank_is_recorded_and_read_back_from_the_database(tmp_path):
    """A run's start record keeps the D-banks it sampled from, ingest stores them, study.results reads them: the
    10 seeds of a D=1 cell move in several directions, a pinned seed gives every run one bank, a composed op's
    members each their own, and each recorded bank is the one the training loop builds for that run."""
    from agent.augment import d_banks

    register_commands()
    grid = tmp_path / "banks.yaml"
    grid.write_text(BANK_GRID)
    url = f"sqlite:///{tmp_path / 'sim.db'}"
    out = CliRunner().invoke(cli, ["launch", str(grid), "--executor", "simulate", "--db", url,
                                   "--run-root", str(tmp_path / "runs"), "--no-progress"], catch_exceptions=False)
    assert out.exit_code == 0 and "banks: 30/30 runs done" in out.output
    banks = results.d_banks(url, study="banks")
    runs = results.runs(url, study="banks").set_index("run_id")
    for rid, group in banks.groupby("run_id"):
        recorded = runs.loc[rid, "runtime"]["d_banks"]
        assert recorded == d_banks(runs.loc[rid, "config"]["augmentation"], int(runs.loc[rid, "seed"]))
        assert len(group) == len(recorded)
    composed = banks[banks.place != "augmentation"]
    pinned = banks[banks.place.eq("augmentation") & banks.pinned]
    free = banks[banks.place.eq("augmentation") & ~banks.pinned]
    assert len(free) == 10 and len({s[0] for s in free.sets}) >= 5 and not free.pinned.any()
    assert len(pinned) == 10 and len({s[0] for s in pinned.sets}) == 1 and pinned.pinned.all()
    assert set(composed.place) == {"augmentation.ops[0]", "augmentation.ops[1]"} and len(composed) == 20
    assert composed.bank_seed.nunique() == 20


class _Discard:
    """A recorder that keeps nothing."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def test_the_executors_null_runs_vary_as_the_calibrations_plant_draws_them(monkeypatch):
    """Under ``null`` a simulated run's final score about its level has the mean and the seed-to-seed spread
    of calibration.PlantSource's arrays (the claim verdicts are calibrated on those), seeded by run id."""
    import numpy as np

    from study.grid import load_grid
    from study.launch.calibration import PlantSource
    from study.launch.rehearsal import rehearsal_overrides

    monkeypatch.setenv(simulate.PROFILE_ENV, "null")
    path = ROOT / "grids" / "fusion.yaml"  # 510 runs on one task, one null level
    grid = load_grid(path, rehearsal_overrides(path, evaluations=2))
    plant = simulate.profile("null")
    job = simulate.SimulatedRunJob.__new__(simulate.SimulatedRunJob)
    executor = []
    for r in grid.runs:
        job.run_id = r.run_id
        executor.append(job._simulate(r.config, _Discard()).final_eval_return / simulate.level(r.config, plant))
    source = PlantSource(ROOT / "grids", "null", sims=4)
    source.adopt(grid)
    units, values = source.units(grid.name, "final")
    arrays = (values * 1000 / np.array([simulate.level(r.config, plant) for r in grid.runs])[:, None]).ravel()
    executor = np.asarray(executor)
    assert len(set(r.run_id for r in grid.runs)) == len(grid.runs) == len(units)
    assert abs(executor.mean() - arrays.mean()) < 0.03  # standard error about 0.007
    assert abs(executor.std() / arrays.std() - 1) < 0.15  # standard error about 0.035
