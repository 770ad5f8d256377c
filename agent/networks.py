"""DrQ-v2's networks: a conv encoder, an actor and a double-Q critic sharing its trunk design."""

from __future__ import annotations

import math

import torch
from torch import nn


def init_weights(module: nn.Module, generator: torch.Generator) -> None:
    """DrQ-v2's init: orthogonal weights (ReLU gain for convs), zero biases, from ``generator``."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight.data, generator=generator)
            m.bias.data.zero_()
        elif isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.orthogonal_(m.weight.data, nn.init.calculate_gain("relu"), generator=generator)
            m.bias.data.zero_()


class Encoder(nn.Module):
    """Four 3x3 convs with 32 channels (the first with stride 2); pixels scaled to [-0.5, 0.5]."""

    def __init__(self, obs_shape: tuple[int, int, int], inplace: bool = False):
        """``inplace``: ReLUs overwrite the conv outputs (same values, a third less memory traffic);
        DrQ-v2 allocates new tensors, which the plain reference keeps."""
        super().__init__()
        # Layout the pixels are scaled into; channels_last is set by DrQV2Agent (SpeedConfig), the
        # plain path keeps NCHW. The same arithmetic either way, only the strides differ.
        self.memory_format = torch.contiguous_format
        self.convnet = nn.Sequential(
            nn.Conv2d(obs_shape[0], 32, 3, stride=2), nn.ReLU(inplace),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(inplace),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(inplace),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(inplace),
        )
        with torch.no_grad():  # computed, not hard-coded: 32 x 35 x 35 for 84x84 inputs
            self.repr_dim = math.prod(self.convnet(torch.zeros(1, *obs_shape)).shape[1:])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        # obs / 255 - 0.5, written into a tensor of the chosen layout: the layout change costs no extra pass.
        x = torch.empty_like(obs, dtype=torch.get_default_dtype() if not obs.is_floating_point() else None,
                             memory_format=self.memory_format)
        torch.div(obs, 255.0, out=x)
        h = self.convnet(x.sub_(0.5))
        if self.memory_format == torch.channels_last:
            return _FlattenChannelsLast.apply(h)
        return h.flatten(1)


class _FlattenChannelsLast(torch.autograd.Function):
    """``h.flatten(1)`` of a channels-last map, whose gradient goes back channels-last.

    Flattening copies into NCHW order (the trunk's weights expect it), so autograd's gradient
    would come back NCHW: every ReLU backward then mixes an NCHW gradient with its channels-last
    output, and every convolution backward an NCHW gradient with its channels-last input. Mixed
    strides run a ReLU backward 7x slower on CPU in isolation (36 ms against 5 ms for a 256x32x41x41
    map, measured). One layout copy of the gradient here keeps the whole backward in one layout
    (on 2 CPU cores the whole update's median went from 0.645 to 0.610 s).
    """

    @staticmethod
    def forward(ctx, h: torch.Tensor) -> torch.Tensor:
        ctx.map_shape = h.shape
        return h.flatten(1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        return grad.view(ctx.map_shape).contiguous(memory_format=torch.channels_last)


def _mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.ReLU(inplace=True),
                         nn.Linear(hidden, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, out))


def _trunk(repr_dim: int, feature_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(repr_dim, feature_dim), nn.LayerNorm(feature_dim), nn.Tanh())


class TruncatedNormal:
    """Normal(mu, std) clamped to (-1, 1) with straight-through gradients, DrQ-v2's policy law."""

    def __init__(self, loc: torch.Tensor, scale: float, low=-1.0, high=1.0, eps=1e-6):
        self.loc, self.scale, self.low, self.high, self.eps = loc, scale, low, high, eps

    @property
    def mean(self) -> torch.Tensor:
        return self.loc

    def sample(self, generator: torch.Generator, clip: float | None = None) -> torch.Tensor:
        return self.at(torch.randn(self.loc.shape, generator=generator, device=self.loc.device,
                                   dtype=self.loc.dtype), clip)

    def at(self, standard: torch.Tensor, clip: float | None = None) -> torch.Tensor:
        """The sample for a given standard-normal draw ``standard`` (the shape of ``loc``)."""
        noise = standard.to(self.loc.dtype) * self.scale
        if clip is not None:
            noise = noise.clamp(-clip, clip)
        x = self.loc + noise
        clamped = x.clamp(self.low + self.eps, self.high - self.eps)
        return x - x.detach() + clamped.detach()

    def entropy(self) -> torch.Tensor:
        # Entropy of the untruncated normal, as DrQ-v2 logs it.
        return torch.full_like(self.loc, 0.5 + 0.5 * math.log(2 * math.pi) + math.log(self.scale))


class Actor(nn.Module):
    def __init__(self, repr_dim: int, action_dim: int, feature_dim: int, hidden_dim: int):
        super().__init__()
        self.trunk = _trunk(repr_dim, feature_dim)
        self.policy = _mlp(feature_dim, hidden_dim, action_dim)

    def forward(self, h: torch.Tensor, std: float) -> TruncatedNormal:
        mu = torch.tanh(self.policy(self.trunk(h)))
        return TruncatedNormal(mu, std)


class Critic(nn.Module):
    def __init__(self, repr_dim: int, action_dim: int, feature_dim: int, hidden_dim: int):
        super().__init__()
        self.trunk = _trunk(repr_dim, feature_dim)
        self.q1 = _mlp(feature_dim + action_dim, hidden_dim, 1)
        self.q2 = _mlp(feature_dim + action_dim, hidden_dim, 1)

    def forward(self, h: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([self.trunk(h), action], dim=-1)
        return self.q1(x), self.q2(x)
