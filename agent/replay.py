"""Replay that stores each frame once and rebuilds frame stacks and n-step returns when sampling.

Sampling law (DrQ-v2's): a transition is drawn uniformly among those of *completed* episodes in
the buffer. For a draw at time step ``i`` of an episode (1 <= i <= len - nstep):

    obs      = stack(frames i-k .. i-1, clamped to the episode's first frame)   (k = frame_stack)
    action   = action taken at step i-1 (stored with time step i)
    reward   = sum_{j<n} gamma^j * prod_{l<j} d_{i+l} * r_{i+j}
    discount = gamma^n * prod_{j<n} d_{i+j}
    next_obs = stack(frames i+n-k .. i+n-1, clamped)

Storage is one ring of time steps (frame uint8 (3, H, W), action, reward, discount); the oldest
episode is dropped whole as soon as its first time step is overwritten. Capacity is counted in
time steps (transitions): 21,168 bytes of frame + 4 x (action_dim + 2) per transition, a third of
DrQ-v2's stacked storage (:class:`agent.plain.StackedReplay`).

Frames live on ``storage_device``: the CPU (default; batches are copied to ``device`` through pinned
memory) or the run's GPU (``SpeedConfig.replay_on_device``; the gather runs there). Indices,
rewards and discounts stay on the host, where the bookkeeping is; sampling needs no worker processes.
"""

from __future__ import annotations

import numpy as np
import torch

from agent.errors import ConfigError
from agent.memory import lazy_zeros


class ReplayBuffer:
    def __init__(self, capacity: int, frame_shape: tuple[int, int, int], action_shape: tuple[int, ...],
                 frame_stack: int, nstep: int, discount: float, seed: int,
                 device: str | torch.device = "cpu", on_device: bool = False):
        if capacity < 2:
            raise ConfigError(f"replay_capacity must be >= 2; got {capacity}")
        self.capacity, self.frame_stack, self.nstep, self.gamma = capacity, frame_stack, nstep, discount
        self.device = torch.device(device)
        self.storage_device = self.device if on_device else torch.device("cpu")
        self.rng = np.random.Generator(np.random.PCG64(seed))
        # Host storage is committed as it fills (memory.lazy_zeros): 21 GB of frames at the paper's capacity.
        if self.storage_device.type == "cpu":
            self.frames = torch.from_numpy(lazy_zeros((capacity, *frame_shape), np.uint8))
        else:
            self.frames = torch.zeros((capacity, *frame_shape), dtype=torch.uint8, device=self.storage_device)
        self.actions = lazy_zeros((capacity, *action_shape), np.float32)
        self.rewards = lazy_zeros((capacity,), np.float32)
        self.discounts = lazy_zeros((capacity,), np.float32)
        self.total = 0  # time steps ever added; the next one goes to slot total % capacity
        self._open_start: int | None = None  # global index of the running episode's first time step
        self._episodes: list[tuple[int, int]] = []  # completed episodes: (first, last) global indices
        self._counts = np.zeros(0, dtype=np.int64)
        self._cum = np.zeros(0, dtype=np.int64)
        self._firsts = np.zeros(0, dtype=np.int64)

    # -- writing --------------------------------------------------------------------------------------
    def add(self, frame: np.ndarray, action: np.ndarray | None, reward: float, discount: float,
            first: bool, last: bool) -> None:
        """Append one time step. ``first``: ``action`` is ignored (nothing led to it)."""
        if first:
            self._open_start = self.total
        elif self._open_start is None:
            raise ValueError("replay: the first time step of an episode must have first=True")
        slot = self.total % self.capacity
        self.frames[slot] = torch.as_tensor(frame)
        self.actions[slot] = 0.0 if first else action
        self.rewards[slot] = 0.0 if first else reward
        self.discounts[slot] = 1.0 if first else discount
        self.total += 1
        self._evict()
        if last:
            self._episodes.append((self._open_start, self.total - 1))
            self._open_start = None
            self._recount()

    def _evict(self) -> None:
        oldest = self.total - self.capacity  # global index of the oldest time step still stored
        dropped = False
        while self._episodes and self._episodes[0][0] < oldest:
            self._episodes.pop(0)
            dropped = True
        if self._open_start is not None and self._open_start < oldest:
            raise ConfigError(f"replay_capacity {self.capacity} is smaller than one episode")
        if dropped:
            self._recount()

    def _recount(self) -> None:
        self._counts = np.array([max(last - first - self.nstep + 1, 0) for first, last in self._episodes],
                                dtype=np.int64)
        self._cum = np.cumsum(self._counts)
        self._firsts = np.array([f for f, _ in self._episodes], dtype=np.int64)

    @property
    def nbytes(self) -> int:
        """Bytes held by the stored arrays (all of them, allocated at construction)."""
        return (self.frames.numel() * self.frames.element_size() + self.actions.nbytes
                + self.rewards.nbytes + self.discounts.nbytes)

    def __len__(self) -> int:
        """Number of transitions that can be sampled."""
        return int(self._counts.sum())

    # -- sampling -------------------------------------------------------------------------------------
    def sample_indices(self, batch_size: int) -> np.ndarray:
        """Global time-step indices ``i`` of ``batch_size`` uniform draws (see the module docstring)."""
        n = len(self)
        if n == 0:
            raise RuntimeError("replay: no completed episode long enough to sample from yet")
        flat = self.rng.integers(0, n, size=batch_size)
        ep = np.searchsorted(self._cum, flat, side="right")
        offset = flat - (self._cum[ep] - self._counts[ep])
        return self._firsts[ep] + 1 + offset

    def sample(self, batch_size: int) -> tuple[torch.Tensor, ...]:
        idx = self.sample_indices(batch_size)
        return self.gather(idx)

    def gather(self, idx: np.ndarray) -> tuple[torch.Tensor, ...]:
        """The batch (obs, action, reward, discount, next_obs) for global indices ``idx``."""
        starts = self._episode_starts(idx)
        # obs and next_obs in one gather: (2, B, k) slots -> (2, B, k, 3, H, W) frames.
        slots = np.stack([self._stack_slots(idx - 1, starts), self._stack_slots(idx + self.nstep - 1, starts)])
        slots = torch.from_numpy(slots)
        if self.storage_device.type == "cuda":  # pinned, so the copy does not wait for the stream (no sync)
            slots = slots.pin_memory().to(self.storage_device, non_blocking=True)
        frames = self.frames[slots]
        two, b, k, c, h, w = frames.shape
        frames = frames.reshape(two, b, k * c, h, w)
        reward = np.zeros(len(idx), dtype=np.float32)
        disc = np.ones(len(idx), dtype=np.float32)
        for j in range(self.nstep):
            slot = (idx + j) % self.capacity
            reward += disc * self.rewards[slot]
            disc *= self.discounts[slot] * self.gamma
        action = self.actions[idx % self.capacity]
        to = self._to_device
        obs, next_obs = to(frames)
        return obs, to(torch.from_numpy(action)), to(torch.from_numpy(reward[:, None])), \
            to(torch.from_numpy(disc[:, None])), next_obs

    def _episode_starts(self, idx: np.ndarray) -> np.ndarray:
        return self._firsts[np.searchsorted(self._firsts, idx, side="right") - 1]

    def _stack_slots(self, end: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Ring slots (B, k) of the frames stacked into the observation at global step ``end``, oldest first."""
        k = self.frame_stack
        steps = end[:, None] + np.arange(1 - k, 1)[None, :]
        return np.maximum(steps, starts[:, None]) % self.capacity

    def _to_device(self, tensor: torch.Tensor) -> torch.Tensor:
        if tensor.device == self.device:
            return tensor
        if self.device.type == "cuda":
            return tensor.pin_memory().to(self.device, non_blocking=True)
        return tensor.to(self.device)

    # -- checkpointing --------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"frames": self.frames.cpu(), "actions": self.actions, "rewards": self.rewards,
                "discounts": self.discounts, "total": self.total, "open_start": self._open_start,
                "episodes": list(self._episodes), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        self.frames.copy_(torch.as_tensor(state["frames"]))
        self.actions[...] = state["actions"]
        self.rewards[...] = state["rewards"]
        self.discounts[...] = state["discounts"]
        self.total, self._open_start = state["total"], state["open_start"]
        self._episodes = [tuple(e) for e in state["episodes"]]
        self.rng.bit_generator.state = state["rng"]
        self._recount()
