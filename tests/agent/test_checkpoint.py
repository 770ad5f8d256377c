"""A checkpoint holds the replay's collected time steps, never its whole (paper-sized) storage."""

import numpy as np
import torch

from agent import augment, envs
from agent.checkpoint import Checkpoint, Counters
from agent.config import AgentConfig, EnvConfig
from agent.drqv2 import DrQV2Agent
from agent.replay import ReplayBuffer


def test_checkpoint_at_paper_capacity_is_small_and_restores(tmp_path):
    cfg = EnvConfig(image_size=16)
    env, eval_env = envs.make("cartpole_balance", 0, cfg), envs.make("cartpole_balance", 1, cfg)
    agent = DrQV2Agent(env.observation_shape, env.action_shape, augment.build("none"),
                       AgentConfig(hidden_dim=16, feature_dim=8), seed=0)
    replay = ReplayBuffer(1_000_000, env.frame_shape, env.action_shape, 3, 3, 0.99, seed=0)  # the paper's capacity
    ts = env.reset()
    eval_env.reset()
    replay.add(ts.frame, None, 0.0, 1.0, first=True, last=False)
    for t in range(40):
        ts = env.step(np.zeros(env.action_shape, dtype=np.float32))
        replay.add(ts.frame, np.zeros(env.action_shape, np.float32), ts.reward, ts.discount, False, t == 39)
    ckpt = Checkpoint(tmp_path / "ck", tag={"attempt": 1})
    ckpt.save(agent, replay, env, [eval_env], Counters(step=40, updates=0, active_op=None, last_eval_frame=0,
                                                     final=0.0, wall_seconds=1.0), frame=80)
    size = sum(p.stat().st_size for p in (tmp_path / "ck").rglob("*") if p.is_file())
    assert size < 5_000_000, f"{size} bytes: the checkpoint holds more than the 41 collected time steps"

    other = ReplayBuffer(1_000_000, env.frame_shape, env.action_shape, 3, 3, 0.99, seed=5)
    # restored into a fresh agent of another seed (as a resumed job builds one), not the one that saved it
    fresh = DrQV2Agent(env.observation_shape, env.action_shape, augment.build("none"),
                       AgentConfig(hidden_dim=16, feature_dim=8), seed=7)
    assert not torch.equal(fresh.actor.state_dict()["policy.0.weight"], agent.actor.state_dict()["policy.0.weight"])
    restored = Checkpoint(tmp_path / "ck").restore(fresh, other, env, [eval_env])
    assert restored.step == 40 and other.total == replay.total == 41
    saved, loaded = _flat(agent.state_dict()), _flat(fresh.state_dict())
    assert saved.keys() == loaded.keys() and len(saved) > 20
    for key, value in saved.items():
        assert torch.equal(value, loaded[key]) if isinstance(value, torch.Tensor) else value == loaded[key], key
    idx = np.array([1, 5, 20])
    for a, b in zip(replay.gather(idx), other.gather(idx), strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def _flat(state, prefix: str = "") -> dict:
    """Every leaf of a (nested) state dict (tensors, optimiser settings) by its dotted path."""
    out = {}
    for key, value in state.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        elif isinstance(value, list):
            out.update(_flat(dict(enumerate(value)), f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_the_policy_file_is_the_policy_alone_at_the_papers_sizes(tmp_path):
    """What a probe reads: the encoder and actor of an 84x84 agent with DrQ-v2's sizes (table:DMC), under 15 MB
    (the whole agent with its critics, target and optimisers is 104 MB); loaded, it acts as the trained one."""
    import torch

    obs_shape, action_shape = (9, 84, 84), (6,)
    agent = DrQV2Agent(obs_shape, action_shape, augment.build("none"), AgentConfig(), seed=0)
    saved = Checkpoint(tmp_path / "ck", tag={"attempt": 1}).save_policy(agent, step=500)
    assert saved == (tmp_path / "ck" / "final_policy.pt").stat().st_size < 15_000_000, saved
    other = DrQV2Agent(obs_shape, action_shape, augment.build("none"), AgentConfig(), seed=7)
    assert Checkpoint(tmp_path / "ck").load_policy(other) == 500
    obs = torch.randint(0, 256, (2, *obs_shape), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    assert torch.equal(agent.act_batch(obs, 500), other.act_batch(obs, 500))
