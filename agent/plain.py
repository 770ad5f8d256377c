"""The plain DrQ-v2 update, written as the original repository writes it: the yardstick.

Kept for two jobs only: the equivalence test (the optimised :class:`agent.drqv2.DrQV2Agent` must
compute the same losses from the same seed) and ``study bench agent`` (speed-ups are ratios to this
path measured in the same run). float32, channels-first, DrQ-v2's ``grid_sample`` random shift,
default (single-tensor) Adam, and the soft update as ``tau * p + (1 - tau) * tp``. Training never
uses it.

Randomness is drawn in the optimised agent's order from generators seeded the same way (shift of
``obs``, shift of ``next_obs``, target-action noise, actor-action noise), so both paths see the same
numbers.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F

from agent.config import AgentConfig, stddev_at
from agent.networks import Actor, Critic, Encoder, init_weights


class RandomShiftsAug:
    """DrQ-v2's ``RandomShiftsAug``: replicate-pad, then a bilinear ``grid_sample`` at an integer shift.

    The shifts are drawn as our ``pad_crop`` draws them (uniform integers in [0, 2*pad] per sample and
    axis, same generator stream), so that comparing the two paths compares the maths, not two RNG laws.
    """

    def __init__(self, pad: int = 4):
        self.pad = pad

    def __call__(self, x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        n, _, h, w = x.size()
        assert h == w
        x = F.pad(x, (self.pad,) * 4, "replicate")
        eps = 1.0 / (h + 2 * self.pad)
        arange = torch.linspace(-1.0 + eps, 1.0 - eps, h + 2 * self.pad, device=x.device, dtype=x.dtype)[:h]
        arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
        base_grid = torch.cat([arange, arange.transpose(1, 0)], dim=2)
        base_grid = base_grid.unsqueeze(0).repeat(n, 1, 1, 1)
        from agent.augment.ops import PadCrop

        shift = PadCrop(self.pad).sample(x.shape, generator=generator, device=x.device)["shift"]
        shift = shift.to(x.dtype).view(n, 1, 1, 2)  # (dx, dy), as grid_sample's (x, y)
        shift *= 2.0 / (h + 2 * self.pad)
        grid = base_grid + shift
        return F.grid_sample(x, grid, padding_mode="zeros", align_corners=False)


class PlainDrQV2:
    """DrQ-v2's agent, update only. Same constructor arguments and seeding as ``DrQV2Agent``."""

    def __init__(self, obs_shape: tuple[int, int, int], action_shape: tuple[int, ...], augmentation=None,
                 config: AgentConfig = AgentConfig(), device: str | torch.device = "cpu", seed: int = 0):
        self.config, self.device = config, torch.device(device)
        self.aug = augmentation if augmentation is not None else RandomShiftsAug(4)
        init_gen = torch.Generator().manual_seed(seed)
        self.noise_gen = torch.Generator(self.device).manual_seed(seed + 1)
        self.aug_gen = torch.Generator(self.device).manual_seed(seed + 2)
        action_dim = action_shape[0]
        self.encoder = Encoder(obs_shape)
        self.actor = Actor(self.encoder.repr_dim, action_dim, config.feature_dim, config.hidden_dim)
        self.critic = Critic(self.encoder.repr_dim, action_dim, config.feature_dim, config.hidden_dim)
        for net in (self.encoder, self.actor, self.critic):
            init_weights(net, init_gen)
            net.to(self.device)
        self.critic_target = copy.deepcopy(self.critic)
        self.encoder_opt = torch.optim.Adam(self.encoder.parameters(), lr=config.lr, foreach=False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr, foreach=False)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr, foreach=False)

    def update(self, batch, step: int) -> dict[str, float]:
        obs, action, reward, discount, next_obs = (t.to(self.device) for t in batch)
        obs = self.aug(obs.float(), self.aug_gen)
        next_obs = self.aug(next_obs.float(), self.aug_gen)
        obs = self.encoder(obs)
        with torch.no_grad():
            next_obs = self.encoder(next_obs)
        metrics = self.update_critic(obs, action, reward, discount, next_obs, step)
        metrics.update(self.update_actor(obs.detach(), step))
        tau = self.config.critic_target_tau
        for p, tp in zip(self.critic.parameters(), self.critic_target.parameters(), strict=True):
            tp.data.copy_(tau * p.data + (1 - tau) * tp.data)
        return metrics

    def update_critic(self, obs, action, reward, discount, next_obs, step):
        with torch.no_grad():
            stddev = stddev_at(self.config.stddev_schedule, step)
            dist = self.actor(next_obs, stddev)
            next_action = dist.sample(self.noise_gen, clip=self.config.stddev_clip)
            target_q1, target_q2 = self.critic_target(next_obs, next_action)
            target_q = reward + (discount * torch.min(target_q1, target_q2))
        q1, q2 = self.critic(obs, action)
        critic_loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)
        self.encoder_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.encoder_opt.step()
        return {"critic_loss": critic_loss.item(), "critic_q1": q1.mean().item(),
                "critic_q2": q2.mean().item(), "critic_target_q": target_q.mean().item()}

    def update_actor(self, obs, step):
        stddev = stddev_at(self.config.stddev_schedule, step)
        dist = self.actor(obs, stddev)
        action = dist.sample(self.noise_gen, clip=self.config.stddev_clip)
        q1, q2 = self.critic(obs, action)
        actor_loss = -torch.min(q1, q2).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        return {"actor_loss": actor_loss.item(), "actor_ent": dist.entropy().sum(dim=-1).mean().item()}


class StackedReplay:
    """DrQ-v2's storage: the stacked ``(3k, H, W)`` observation of every time step, n-step law at sampling.

    The reference :class:`agent.replay.ReplayBuffer` is tested against (same indices, same batches) and
    measured next to (bytes per transition). Episodes are kept whole, as DrQ-v2's episode files are.
    """

    def __init__(self, obs_shape: tuple[int, int, int], action_shape: tuple[int, ...], nstep: int,
                 discount: float):
        self.obs_shape, self.action_shape, self.nstep, self.gamma = obs_shape, action_shape, nstep, discount
        self.obs: list = []
        self.actions: list = []
        self.rewards: list = []
        self.discounts: list = []

    @staticmethod
    def bytes_per_transition(obs_shape, action_shape) -> int:
        """uint8 observation + float32 action, reward and discount, as DrQ-v2's episode arrays hold them."""
        import math

        return math.prod(obs_shape) + 4 * (math.prod(action_shape) + 2)

    def add(self, obs, action, reward: float, discount: float, first: bool) -> None:
        """The stacked observation of one time step (global indices count from 0, like ReplayBuffer's)."""
        import numpy as np

        self.obs.append(np.array(obs, dtype=np.uint8))
        self.actions.append(np.zeros(self.action_shape, np.float32) if first else np.asarray(action, np.float32))
        self.rewards.append(0.0 if first else reward)
        self.discounts.append(1.0 if first else discount)

    def gather(self, idx):
        import numpy as np

        obs = np.stack([self.obs[i - 1] for i in idx])
        next_obs = np.stack([self.obs[i + self.nstep - 1] for i in idx])
        reward, disc = [], []
        for i in idx:
            r, d = 0.0, 1.0
            for j in range(self.nstep):
                r += d * self.rewards[i + j]
                d *= self.discounts[i + j] * self.gamma
            reward.append(r)
            disc.append(d)
        action = np.stack([self.actions[i] for i in idx])
        return obs, action, np.array(reward)[:, None], np.array(disc)[:, None], next_obs
