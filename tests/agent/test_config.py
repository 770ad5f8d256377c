"""The defaults are the paper's appendix table "A default set of hyper-parameters used in DMC evaluation"."""

import re

import pytest

from agent.config import AgentConfig, EnvConfig, RunConfig, stddev_at
from agent.docs import field_docs
from agent.errors import ConfigError
from tests.conftest import SHARED

PAPER = SHARED / "paper" / "learning-better-with-less.tex"


def paper_table_dmc() -> dict[str, str]:
    text = PAPER.read_text()
    start = text.index(r"\label{table:DMC}")
    body = text[start:text.index(r"\end{tabular}", start)]
    rows = {}
    for line in body.splitlines():
        m = re.match(r"\s*(.+?)\s*&\s*(.+?)\s*\\\\", line)
        if m:
            rows[m.group(1).replace("$", "")] = m.group(2).replace("$", "").strip()
    return rows


@pytest.mark.skipif(not PAPER.exists(), reason="the paper's source (../shared/paper) is not beside this checkout")
def test_defaults_equal_the_papers_table():
    t = paper_table_dmc()
    a, e = AgentConfig(), EnvConfig()
    number = {"10^6": 1_000_000, "10^{-4}": 1e-4}
    assert a.replay_capacity == number[t["Replay buffer capacity"]]
    assert e.action_repeat == int(t["Action repeat"])
    assert a.seed_frames == int(t["Seed frames"])
    assert a.num_expl_steps == int(t["Exploration steps"])
    assert a.nstep == int(t["n-step returns"])
    assert a.batch_size == int(t["Mini-batch size"])
    assert a.discount == float(t[r"Discount \gamma"])
    assert t["Optimizer"] == "Adam"
    assert a.lr == number[t["Learning rate"]]
    assert a.update_every_steps == int(t["Agent update frequency"])
    assert a.critic_target_tau == float(t[r"Critic Q-function soft-update rate \tau"])
    assert a.feature_dim == int(t["Features dim."])
    assert a.hidden_dim == int(t["Hidden dim."])
    assert a.stddev_clip == float(t["Exploration stddev. clip"])
    assert a.stddev_schedule.replace(" ", "") == t["Exploration stddev. schedule"].replace(r"\mathrm{", "").replace(
        "}", "").replace(" ", "")


def test_frame_and_step_units():
    cfg = RunConfig("cartpole_balance", 0, {"name": "none"}, train_frames=1000)
    assert cfg.train_steps == 500  # action repeat 2


def test_stddev_schedule():
    assert stddev_at("linear(1.0,0.1,500000)", 0) == 1.0
    assert stddev_at("linear(1.0,0.1,500000)", 250_000) == pytest.approx(0.55)
    assert stddev_at("linear(1.0,0.1,500000)", 10**7) == pytest.approx(0.1)
    assert stddev_at("0.2", 5) == 0.2
    with pytest.raises(ConfigError, match="stddev_schedule"):
        AgentConfig(stddev_schedule="cosine(1,2)")


def test_every_field_has_help_text():
    for cls in (AgentConfig, EnvConfig, RunConfig):
        docs = field_docs(cls)
        import dataclasses

        assert {f.name for f in dataclasses.fields(cls)} == set(docs), cls
        assert all(docs.values())


def test_round_trip():
    cfg = RunConfig("cup_catch", 3, {"name": "pad_crop", "pad": 4}, agent=AgentConfig(batch_size=64))
    assert RunConfig.from_dict(cfg.to_dict()) == cfg


# DrQ-v2's per-task settings, as facts (its cfgs/task/*.yaml), against which agent.config.task_defaults is held.
DRQV2_EASY = {"cartpole_balance", "cartpole_balance_sparse", "cartpole_swingup", "cup_catch", "finger_spin",
              "hopper_stand", "pendulum_swingup", "walker_stand", "walker_walk"}
DRQV2_HARD = {"humanoid_stand", "humanoid_walk", "humanoid_run"}
DRQV2_SCHEDULE = {"easy": "linear(1.0,0.1,100000)", "medium": "linear(1.0,0.1,500000)",
                  "hard": "linear(1.0,0.1,2000000)"}


def test_every_task_gets_drqv2s_own_settings():
    from agent import envs
    from agent.config import task_defaults

    for task in envs.task_names():
        level = "easy" if task in DRQV2_EASY else "hard" if task in DRQV2_HARD else "medium"
        expected = {"stddev_schedule": DRQV2_SCHEDULE[level]}
        if task.startswith("walker_"):
            expected.update(nstep=1, batch_size=512)
        if task == "quadruped_run":
            expected.update(replay_capacity=100_000)
        if task in DRQV2_HARD:
            expected.update(lr=8e-5, feature_dim=100)
        assert task_defaults(task) == expected, task
        AgentConfig(**task_defaults(task))  # valid settings
    assert task_defaults("reach_duplo") == {"stddev_schedule": DRQV2_SCHEDULE["medium"]}


def test_every_bound_names_a_field_and_each_config_checks_its_own():
    import dataclasses

    import pytest

    from agent.config import BOUNDS, AgentConfig, EnvConfig, RunConfig
    from agent.errors import ConfigError

    fields = {f.name for f in dataclasses.fields(RunConfig)}
    fields |= {f"env.{f.name}" for f in dataclasses.fields(EnvConfig)}
    fields |= {f"agent.{f.name}" for f in dataclasses.fields(AgentConfig)}
    assert set(BOUNDS) <= fields
    for cls, field in ((AgentConfig, "batch_size"), (EnvConfig, "image_size")):
        with pytest.raises(ConfigError, match=f"{field}: must be in"):
            cls(**{field: 0})
    with pytest.raises(ConfigError, match=r"seed: must be in \[0, 2147483647\]"):
        RunConfig(task="cartpole_balance", seed=2**40, augmentation={"name": "none"})
    defaults = RunConfig(task="cartpole_balance", seed=0, augmentation={"name": "none"})  # the paper's: in bounds
    assert defaults.train_frames == 1_500_000
