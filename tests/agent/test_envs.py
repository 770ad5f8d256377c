import numpy as np
import pytest

from agent import envs
from agent.config import EnvConfig
from agent.errors import UnknownKeyError


def test_pixels_stack_and_repeat():
    env = envs.make("cartpole_balance", seed=0)
    ts = env.reset()
    assert ts.first and not ts.last
    assert ts.frame.shape == (3, 84, 84) and ts.frame.dtype == np.uint8
    assert ts.observation.shape == (9, 84, 84)
    # The first frame fills the whole stack.
    assert all((ts.observation[3 * i:3 * i + 3] == ts.frame).all() for i in range(3))
    steps = 0
    while not ts.last:
        ts = env.step(np.zeros(env.action_shape, dtype=np.float32))
        steps += 1
    assert steps == 500  # 1000 frames at action repeat 2
    assert (ts.observation[6:] == ts.frame).all()
    assert ts.discount == 1.0  # a time limit, not a termination: DrQ-v2 bootstraps through it


def test_same_seed_same_pixels_and_action_scaling():
    a, b = envs.make("reacher_easy", 3), envs.make("reacher_easy", 3)
    assert (a.reset().frame == b.reset().frame).all()
    # An action of +1 is the spec's maximum after scaling.
    assert np.allclose(a._low + (np.ones(a.action_shape) + 1) * 0.5 * (a._high - a._low), a._high)


def test_quadruped_uses_camera_2():
    env = envs.make("quadruped_walk", 0, EnvConfig(image_size=32))
    assert env._camera == 2
    assert env.reset().frame.shape == (3, 32, 32)


def test_task_names_cover_the_suite_and_reach_duplo():
    names = envs.task_names()
    for task in ("cup_catch", "finger_turn_hard", "quadruped_run", "hopper_hop", "reach_duplo", "walker_run"):
        assert task in names


def test_one_vocabulary_resolves_the_suites_names_to_the_short_ones():
    table = envs.task_table()
    assert table["ball_in_cup_catch"] == table["cup_catch"] == "cup_catch"
    assert table["reach_duplo_vision"] == "reach_duplo" and table["walker_run"] == "walker_run"
    assert set(table.values()) == set(envs.task_names()) and "ball_in_cup_catch" not in envs.task_names()
    assert envs.suite_task("ball_in_cup_catch") == envs.suite_task("cup_catch") == ("ball_in_cup", "catch")
    env = envs.make("ball_in_cup_catch", 0, EnvConfig(image_size=16))
    try:
        assert env.task == "cup_catch"
    finally:
        env.close()
    with pytest.raises(UnknownKeyError, match="DMC suite task"):
        envs.suite_task("reach_duplo")


def test_unknown_task_lists_valid_ones():
    with pytest.raises(UnknownKeyError) as e:
        envs.make("cartpole_balanc", 0)
    assert "cartpole_balanc" in str(e.value) and "cartpole_balance" in str(e.value)


def test_reach_duplo_loads_as_drqv2_does():
    env = envs.make("reach_duplo", 0)
    ts = env.reset()
    assert ts.observation.shape == (9, 84, 84)
    assert env.action_shape == (9,)
    ts = env.step(np.zeros(env.action_shape, dtype=np.float32))
    assert ts.frame.dtype == np.uint8


def test_closing_all_frees_every_environment_even_when_the_block_fails():
    pair = [envs.make("cartpole_balance", seed) for seed in (0, 1)]
    with pytest.raises(RuntimeError, match="inside"), envs.closing_all(pair):
        pair[0].reset()
        pair[1].reset()
        raise RuntimeError("inside")
    for env in pair:
        assert env._env.physics._contexts is None  # its GL context is gone now, not when the collector gets to it
        with pytest.raises(AttributeError):  # and its MuJoCo data
            env.reset()
