"""The Q-variance stability measure (agent/stability.py) on tiny real torch modules."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from agent.augment import build
from agent.stability import q_variance


class TinyEncoder(nn.Module):
    def __init__(self, c=3, size=12, features=16):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(c, 4, 3, stride=2), nn.ReLU(), nn.Flatten(),
                                 nn.Linear(4 * ((size - 3) // 2 + 1) ** 2, features))

    def forward(self, obs):
        return self.net(obs / 255.0 - 0.5)


class TinyCritic(nn.Module):
    def __init__(self, features=16, actions=2):
        super().__init__()
        self.q1 = nn.Linear(features + actions, 1)
        self.q2 = nn.Linear(features + actions, 1)

    def forward(self, h, action):
        ha = torch.cat([h, action], dim=-1)
        return self.q1(ha), self.q2(ha)


@pytest.fixture
def nets():
    torch.manual_seed(0)
    return TinyEncoder(), TinyCritic()


def data(n=10):
    g = torch.Generator().manual_seed(3)
    obs = torch.randint(0, 256, (n, 3, 12, 12), generator=g).float()
    action = torch.rand(n, 2, generator=g) * 2 - 1
    return obs, action


def test_no_augmentation_has_zero_variance(nets):
    encoder, critic = nets
    obs, action = data()
    out = q_variance(encoder, critic, obs, action, build("none"), torch.Generator().manual_seed(0))
    assert out == {"q_variance": 0.0}


def test_variance_matches_a_manual_replay(nets):
    encoder, critic = nets
    obs, action = data()
    aug = build({"name": "pad_crop", "pad": 2})

    def target(next_obs_aug):
        q1, q2 = critic(encoder(next_obs_aug), action)
        return 1.0 + 0.99 * torch.min(q1, q2)

    out = q_variance(encoder, critic, obs, action, aug, torch.Generator().manual_seed(5), k=4,
                     next_obs=obs.flip(0), target=target)
    g = torch.Generator().manual_seed(5)
    with torch.no_grad():
        qs = torch.stack([torch.cat(critic(encoder(aug(obs, g)), action), dim=1) for _ in range(4)])
        targets = torch.stack([target(aug(obs.flip(0), g)) for _ in range(4)])
    assert out["q_variance"] == pytest.approx(float(qs.var(dim=0).mean()), rel=1e-6)
    assert out["q_target_variance"] == pytest.approx(float(targets.var(dim=0).mean()), rel=1e-6)
    assert out["q_variance"] > 0 and out["q_target_variance"] > 0


def test_measures_the_op_a_schedule_uses_now(nets):
    encoder, critic = nets
    obs, action = data()
    cyc = build({"name": "cycling", "ops": ["none", "pad_crop"], "interval_steps": 10})
    cyc.set_step(5)
    assert q_variance(encoder, critic, obs, action, cyc, torch.Generator())["q_variance"] == 0.0
    cyc.set_step(10)
    assert q_variance(encoder, critic, obs, action, cyc, torch.Generator())["q_variance"] > 0


def test_does_not_build_a_graph_and_checks_its_arguments(nets):
    encoder, critic = nets
    obs, action = data()
    q_variance(encoder, critic, obs, action, build("pad_crop"), torch.Generator())
    assert all(p.grad is None for p in encoder.parameters())
    with pytest.raises(ValueError, match="k must be >= 2"):
        q_variance(encoder, critic, obs, action, build("pad_crop"), torch.Generator(), k=1)
    with pytest.raises(ValueError, match="next_obs"):
        q_variance(encoder, critic, obs, action, build("pad_crop"), torch.Generator(), target=lambda x: x)


def test_a_target_with_fresh_noise_per_pass_is_not_zero_under_the_identity(nets):
    """Why the agent shares one noise draw across the Q-target passes: a target that samples its own noise in
    each pass has a variance without any augmentation."""
    encoder, critic = nets
    obs, action = data()
    noise = torch.Generator().manual_seed(1)

    def noisy_target(next_obs_aug):
        a = (action + torch.randn(action.shape, generator=noise)).clamp(-1, 1)
        return torch.min(*critic(encoder(next_obs_aug), a))

    out = q_variance(encoder, critic, obs, action, build("none"), torch.Generator(), next_obs=obs, target=noisy_target)
    assert out["q_variance"] == 0.0 and out["q_target_variance"] > 0
