"""The paper's training-stability measurement (its "Training Stability" figure, after SVEA).

On one batch of raw observations, ``k`` independent augmentations are pushed through the critic
(and through the target computation); the variance across the ``k`` passes is taken per sample
and averaged over the batch. Pure function of plain callables, so the agent decides when to call
it (every M updates, off by default) and logs the result.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

Encoder = Callable[[torch.Tensor], torch.Tensor]
Critic = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


def across_augmentations(values: list[torch.Tensor]) -> float:
    """Variance across the k passes (unbiased, over the first axis), per sample and output, averaged."""
    stacked = torch.stack([v.reshape(v.shape[0], -1) for v in values])  # (k, N, outputs)
    return float(stacked.var(dim=0, correction=1).mean())


@torch.no_grad()
def q_variance(encoder: Encoder, critic: Critic, obs: torch.Tensor, action: torch.Tensor, aug,
               generator: torch.Generator, k: int = 4, *, next_obs: torch.Tensor | None = None,
               target: Callable[[torch.Tensor], torch.Tensor] | None = None) -> dict[str, float]:
    """Q variance and Q-target variance under ``k`` independent augmentations of the same observations.

    ``encoder(x) -> h`` and ``critic(h, action) -> (q1, q2)``; the Q of a pass is both heads (the
    variance is averaged over them). ``target(next_obs_augmented) -> target_Q`` computes the
    critic's regression target from augmented next observations (encoder, actor, target critic,
    reward and discount closed over by the caller); give it with ``next_obs`` to get
    ``q_target_variance``; it must give the same result for the same input in every pass (no noise drawn of its
    own: the agent shares one next-action noise draw), so that the variance is the augmentation's alone. ``aug(x, generator)`` is the training augmentation; pass a generator of its own (not the
    training one) so that measuring does not shift the training draws. Returns
    ``{"q_variance": ..., "q_target_variance": ...}`` (the second only with a target).
    """
    if k < 2:
        raise ValueError(f"k must be >= 2 to measure a variance; got {k}")
    qs = []
    for _ in range(k):
        q1, q2 = critic(encoder(aug(obs, generator)), action)
        qs.append(torch.cat([q1.reshape(len(q1), -1), q2.reshape(len(q2), -1)], dim=1))
    out = {"q_variance": across_augmentations(qs)}
    if target is not None:
        if next_obs is None:
            raise ValueError("target needs next_obs")
        out["q_target_variance"] = across_augmentations([target(aug(next_obs, generator)) for _ in range(k)])
    return out
