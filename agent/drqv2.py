"""DrQ-v2 (Yarats et al., 2021), read top to bottom like the paper.

The augmentation is an object passed in; the agent never builds one. ``obs`` and ``next_obs`` are
augmented with independently drawn parameters of the same operation, as in DrQ-v2.

Speed without changing the maths (see :class:`agent.config.SpeedConfig` and docs/performance.md):
channels-last convolutions with in-place ReLUs, pixel scaling written straight into that layout, fused Adam, one
foreach soft update, no gradients for the critic's weights in the actor step (DrQ-v2 computes and
discards them), metrics as 0-d tensors (no host sync). :mod:`agent.plain` is the reference it is
tested against.
"""

from __future__ import annotations

import contextlib
import copy

import torch
import torch.nn.functional as F

from agent.augment import Augmentation
from agent.config import AgentConfig, SpeedConfig, stddev_at
from agent.networks import Actor, Critic, Encoder, init_weights
from agent.stability import q_variance

Batch = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


class DrQV2Agent:
    def __init__(self, obs_shape: tuple[int, int, int], action_shape: tuple[int, ...],
                 augmentation: Augmentation, config: AgentConfig = AgentConfig(),
                 device: str | torch.device = "cpu", seed: int = 0, speed: SpeedConfig = SpeedConfig()):
        self.config, self.device, self.aug, self.speed = config, torch.device(device), augmentation, speed
        # One generator per purpose, all from the run seed: changing one use never shifts another's stream.
        init_gen = torch.Generator().manual_seed(seed)
        self.noise_gen = torch.Generator(self.device).manual_seed(seed + 1)
        self.aug_gen = torch.Generator(self.device).manual_seed(seed + 2)
        self.stability_gen = torch.Generator(self.device).manual_seed(seed + 3)  # measuring never shifts training
        self.action_dim = action_dim = action_shape[0]

        self.encoder = Encoder(obs_shape, inplace=True)
        repr_dim = self.encoder.repr_dim
        self.actor = Actor(repr_dim, action_dim, config.feature_dim, config.hidden_dim)
        self.critic = Critic(repr_dim, action_dim, config.feature_dim, config.hidden_dim)
        for net in (self.encoder, self.actor, self.critic):
            init_weights(net, init_gen)
            net.to(self.device)
        self.critic_target = copy.deepcopy(self.critic)
        if speed.channels_last:
            self.encoder.to(memory_format=torch.channels_last)
            self.encoder.memory_format = torch.channels_last
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())

        adam = {"fused": True} if speed.fused_optim else {"foreach": False}
        self.encoder_opt = torch.optim.Adam(self.encoder.parameters(), lr=config.lr, **adam)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr, **adam)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr, **adam)
        self.train(True)
        self.critic_target.train()
        if speed.compile:
            mode = "reduce-overhead" if speed.cuda_graphs and self.device.type == "cuda" else None
            for net in (self.encoder, self.actor, self.critic, self.critic_target):
                net.compile(mode=mode)  # in place: state_dict keys stay the same

    def _autocast(self):
        if self.speed.amp == "bf16":
            return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def train(self, training: bool = True) -> None:
        for net in (self.encoder, self.actor, self.critic):
            net.train(training)

    # -- acting ---------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs, step: int, eval_mode: bool) -> torch.Tensor:
        """Action in [-1, 1] for one observation ``(C, H, W)`` uint8; ``step`` in agent steps."""
        if not eval_mode and step < self.config.num_expl_steps:
            # Uniform exploration; DrQ-v2 computes the policy first and discards it, we skip that work.
            return torch.rand(self.action_dim, generator=self.noise_gen, device=self.device) * 2 - 1
        obs = torch.as_tensor(obs, device=self.device).unsqueeze(0)
        dist = self.actor(self.encoder(obs.float()), stddev_at(self.config.stddev_schedule, step))
        action = dist.mean if eval_mode else dist.sample(self.noise_gen, clip=None)
        return action[0]

    @torch.no_grad()
    def act_batch(self, obs: torch.Tensor, step: int) -> torch.Tensor:
        """Mean actions for a batch ``(B, C, H, W)`` (evaluation of several episodes at once)."""
        h = self.encoder(obs.to(self.device).float())
        return self.actor(h, stddev_at(self.config.stddev_schedule, step)).mean

    # -- learning -------------------------------------------------------------------------------------
    def update(self, batch: Batch, step: int) -> dict[str, torch.Tensor]:
        """One DrQ-v2 update from a replay batch; returns its metrics as 0-d tensors (no host sync)."""
        obs, action, reward, discount, next_obs = batch
        self.aug.set_step(step)
        # Augmented as floats, like DrQ-v2: an op that interpolates must not round to uint8 first.
        # An op that only moves or zeroes pixels gives those same floats on the uint8 batch, with
        # 4x fewer bytes moved, and the encoder converts while it scales.
        if not self.aug.exact_on_integers:
            obs, next_obs = obs.float(), next_obs.float()
        obs = self.aug(obs, self.aug_gen)
        next_obs = self.aug(next_obs, self.aug_gen)
        with self._autocast():
            h = self.encoder(obs)
            with torch.no_grad():
                next_h = self.encoder(next_obs)
            metrics = self.update_critic(h, action, reward, discount, next_h, step)
            metrics.update(self.update_actor(h.detach(), step))
        self.soft_update_target()
        return metrics

    def target_q(self, reward, discount, next_h, step: int, noise: torch.Tensor | None = None) -> torch.Tensor:
        """The critic's regression target; ``noise``: the standard-normal draw of the next action's exploration
        noise (``(N, action_dim)``), else a fresh one from the training noise generator."""
        std = stddev_at(self.config.stddev_schedule, step)
        dist = self.actor(next_h, std)
        clip = self.config.stddev_clip
        next_action = dist.sample(self.noise_gen, clip=clip) if noise is None else dist.at(noise, clip)
        target_q1, target_q2 = self.critic_target(next_h, next_action)
        return reward + discount * torch.min(target_q1, target_q2)

    @torch.no_grad()
    def stability(self, batch: Batch, step: int, k: int = 4) -> dict[str, float]:
        """The paper's Q variance and Q-target variance over ``k`` augmentations of ``batch`` (agent.stability).

        "Variance is consistently assessed through 4 forward passes, employing random data augmentation on
        identical observations": only the augmentation differs between the passes. The Q passes use the
        batch's own actions; the Q-target passes share one draw of the next action's exploration noise (the
        target keeps the noisy action it is trained on, the same noise in every pass), so with the identity
        augmentation both variances are exactly 0.
        """
        obs, action, reward, discount, next_obs = batch
        noise = torch.randn((len(obs), self.action_dim), generator=self.stability_gen, device=self.device)

        def target(next_obs_augmented: torch.Tensor) -> torch.Tensor:
            return self.target_q(reward, discount, self.encoder(next_obs_augmented), step, noise)

        return q_variance(self.encoder, self.critic, obs.float(), action, self.aug, self.stability_gen, k,
                          next_obs=next_obs.float(), target=target)

    def update_critic(self, h, action, reward, discount, next_h, step: int) -> dict[str, torch.Tensor]:
        with torch.no_grad():
            target_q = self.target_q(reward, discount, next_h, step)
        q1, q2 = self.critic(h, action)
        critic_loss = F.mse_loss(q1.float(), target_q.float()) + F.mse_loss(q2.float(), target_q.float())
        self.encoder_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.encoder_opt.step()
        return {"critic_loss": critic_loss.detach(), "critic_q1": q1.detach().mean(),
                "critic_q2": q2.detach().mean(), "critic_target_q": target_q.mean()}

    def update_actor(self, h, step: int) -> dict[str, torch.Tensor]:
        std = stddev_at(self.config.stddev_schedule, step)
        dist = self.actor(h, std)
        action = dist.sample(self.noise_gen, clip=self.config.stddev_clip)
        # The actor step needs d(Q)/d(action) only: freezing the critic skips its weight gradients
        # (and the whole trunk backward), which DrQ-v2 computes and throws away at the next zero_grad.
        for p in self._critic_params:
            p.requires_grad_(False)
        try:
            q1, q2 = self.critic(h, action)
        finally:
            for p in self._critic_params:
                p.requires_grad_(True)
        actor_loss = -torch.min(q1, q2).float().mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        return {"actor_loss": actor_loss.detach(), "actor_ent": dist.entropy().sum(-1).mean()}

    @torch.no_grad()
    def soft_update_target(self) -> None:
        # One multi-tensor kernel: tp + tau * (p - tp), DrQ-v2's tau * p + (1 - tau) * tp up to rounding.
        torch._foreach_lerp_(self._target_params, self._critic_params, self.config.critic_target_tau)

    # -- checkpointing --------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        nets = ("encoder", "actor", "critic", "critic_target", "encoder_opt", "actor_opt", "critic_opt")
        state = {name: getattr(self, name).state_dict() for name in nets}
        state["noise_gen"] = self.noise_gen.get_state()
        state["aug_gen"] = self.aug_gen.get_state()
        state["stability_gen"] = self.stability_gen.get_state()
        return state

    def load_state_dict(self, state: dict) -> None:
        for name, value in state.items():
            if name.endswith("_gen"):
                getattr(self, name).set_state(value)
            else:
                getattr(self, name).load_state_dict(value)
