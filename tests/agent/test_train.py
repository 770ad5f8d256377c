import math

import numpy as np
import torch

from agent.augment import build
from agent.config import AgentConfig, EnvConfig, RunConfig
from agent.drqv2 import DrQV2Agent
from agent.train import train


class ListRecorder:
    def __init__(self):
        self.evals, self.metrics_rows, self.schedule_rows, self.checkpoints = [], [], [], []

    def evaluation(self, frame, returns, lengths):
        self.evals.append((frame, list(returns), list(lengths)))

    def metrics(self, frame, values):
        self.metrics_rows.append((frame, dict(values)))

    def schedule(self, step, op):
        self.schedule_rows.append((step, op))

    def checkpoint(self, frame, step, path):
        self.checkpoints.append((frame, step, path))


def test_tiny_training_run_reports_everything():
    # Action repeat 4 (not the paper's 2) halves the rendered steps of this test; the loop is the same.
    cfg = RunConfig("cartpole_balance", seed=0, augmentation=build("pad_crop").spec(), train_frames=1500,
                    eval_every_frames=1000, eval_episodes=1,
                    stability_every_updates=50, env=EnvConfig(action_repeat=4),
                    agent=AgentConfig(seed_frames=1000, num_expl_steps=150, batch_size=8))
    rec = ListRecorder()
    summary = train(cfg, rec)
    assert [e[0] for e in rec.evals] == [0, 1000, 1500] == cfg.eval_frames()  # frame 0, every 1000 frames, the end
    assert all(len(r) == 1 and lengths == [250] for _, r, lengths in rec.evals)
    # Updates start after the 1000 seed frames (agent step 250), one every 2 agent steps.
    assert summary.frames == 1500 and summary.updates == len(range(250, 375, 2))
    # The seed episode ended at frame 1000 (the next one is unfinished); Q variance at the 50th update.
    (frame, values), (q_frame, q_values) = rec.metrics_rows
    assert frame == 1000 and values["episode_length_frames"] == 1000
    assert q_frame == (250 + 2 * 49) * 4 and set(q_values) == {"q_variance", "q_target_variance"}
    assert all(v >= 0 and math.isfinite(v) for v in q_values.values())
    assert {"episode_return", "fps"} <= set(values)
    assert all(math.isfinite(v) for v in values.values())
    assert rec.schedule_rows == [(250, "pad_crop")]
    assert summary.final_eval_return == rec.evals[-1][1][0]


def _batch(gen, b=8):
    obs = torch.randint(0, 256, (b, 9, 84, 84), generator=gen, dtype=torch.uint8)
    nxt = torch.randint(0, 256, (b, 9, 84, 84), generator=gen, dtype=torch.uint8)
    return obs, torch.rand(b, 1, generator=gen) * 2 - 1, torch.rand(b, 1, generator=gen), torch.full((b, 1), 0.99), nxt


def test_same_seed_same_updates():
    losses = []
    for _ in range(2):
        agent = DrQV2Agent((9, 84, 84), (1,), build("pad_crop"), AgentConfig(hidden_dim=64), seed=7)
        gen = torch.Generator().manual_seed(0)
        losses.append([float(agent.update(_batch(gen), step=4000)["critic_loss"]) for _ in range(3)])
    assert losses[0] == losses[1]


def test_exploration_then_policy_actions():
    agent = DrQV2Agent((9, 84, 84), (2,), build("none"), AgentConfig(hidden_dim=64), seed=0)
    obs = np.zeros((9, 84, 84), dtype=np.uint8)
    explore = agent.act(obs, step=0, eval_mode=False)
    assert explore.shape == (2,) and explore.abs().max() <= 1
    mean1 = agent.act(obs, step=10_000, eval_mode=True)
    assert torch.equal(mean1, agent.act(obs, step=10_000, eval_mode=True))  # the mean policy is deterministic
