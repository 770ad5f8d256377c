"""Frame-once replay against DrQ-v2's stacked storage: same indices, same batches; a third of the memory."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
import torch

from agent.errors import ConfigError
from agent.plain import StackedReplay
from agent.replay import ReplayBuffer

K, NSTEP, GAMMA, ACTION = 3, 3, 0.99, (2,)


def fill(capacity: int, lengths: list[int], size: int = 12, seed: int = 0):
    """The same random episodes into both buffers, stacking frames as agent.envs.PixelEnv does."""
    rng = np.random.default_rng(seed)
    ours = ReplayBuffer(capacity, (3, size, size), ACTION, K, NSTEP, GAMMA, seed=seed)
    ref = StackedReplay((3 * K, size, size), ACTION, NSTEP, GAMMA)
    for length in lengths:
        stack: deque = deque(maxlen=K)
        for t in range(length + 1):
            frame = rng.integers(0, 256, (3, size, size), dtype=np.uint8)
            stack.extend([frame] * K if t == 0 else [frame])
            action = rng.uniform(-1, 1, ACTION).astype(np.float32)
            reward = float(rng.uniform())
            discount = 0.0 if (t == length and rng.uniform() < 0.5) else 1.0
            ours.add(frame, action, reward, discount, first=t == 0, last=t == length)
            ref.add(np.concatenate(list(stack)), action, reward, discount, first=t == 0)
    return ours, ref


def test_same_indices_give_the_same_batches_as_stacked_storage():
    ours, ref = fill(10_000, [5, 17, 3, 30])
    idx = ours.sample_indices(512)
    got = [t.numpy() for t in ours.gather(idx)]
    want = ref.gather(idx)
    for name, g, w in zip(("obs", "action", "reward", "discount", "next_obs"), got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-6, err_msg=name)
    assert got[0].dtype == np.uint8 and got[0].shape == (512, 9, 12, 12)


def test_sampling_is_uniform_over_valid_transitions_and_respects_episodes():
    ours, _ = fill(10_000, [5, 17, 3, 30])
    firsts = np.cumsum([0, 6, 18, 4])  # global index of each episode's first time step
    valid = {f + 1 + o for f, n in zip(firsts, [5, 17, 3, 30], strict=True) for o in range(n - NSTEP + 1)}
    draws = ours.sample_indices(40_000)
    assert set(draws.tolist()) == valid
    counts = np.bincount(draws)[sorted(valid)]
    assert counts.min() > 0.7 * counts.mean()  # 40k draws over 48 transitions: ~833 each
    assert len(ours) == len(valid)


def test_eviction_drops_whole_oldest_episodes():
    ours, _ = fill(40, [10, 10, 10, 10])  # 44 time steps into 40 slots: the first episode goes
    assert len(ours) == 3 * (10 - NSTEP + 1)
    assert ours.sample_indices(1000).min() >= 11 + 1
    with pytest.raises(ConfigError, match="smaller than one episode"):
        fill(8, [10])


def test_bytes_per_transition_and_100k_memory():
    replay = ReplayBuffer(100_000, (3, 84, 84), (6,), K, NSTEP, GAMMA, seed=0)
    per = replay.nbytes / replay.capacity
    assert per <= 21_500
    stacked = StackedReplay.bytes_per_transition((9, 84, 84), (6,))
    assert stacked / per > 2.99
    assert abs(replay.nbytes - 100_000 * 21_500) <= 0.1 * 100_000 * 21_500


def test_state_dict_round_trip_samples_identically():
    ours, _ = fill(100, [20, 20])
    copy = ReplayBuffer(100, (3, 12, 12), ACTION, K, NSTEP, GAMMA, seed=7)
    copy.load_state_dict(ours.state_dict())
    for a, b in zip(ours.sample(16), copy.sample(16), strict=True):
        assert torch.equal(a, b)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="GPU residency needs a CUDA device")
def test_on_device_storage_gives_the_same_batches():
    cpu, _ = fill(1000, [20, 20])
    gpu = ReplayBuffer(1000, (3, 12, 12), ACTION, K, NSTEP, GAMMA, seed=0, device="cuda", on_device=True)
    gpu.load_state_dict(cpu.state_dict())
    idx = cpu.sample_indices(64)
    for a, b in zip(cpu.gather(idx), gpu.gather(idx), strict=True):
        assert b.device.type == "cuda" and torch.equal(a, b.cpu())


def test_paper_capacity_commits_memory_only_as_it_fills():
    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096

    before = rss()
    replay = ReplayBuffer(1_000_000, (3, 84, 84), (6,), K, NSTEP, GAMMA, seed=0)  # 21 GB if committed at once
    assert rss() - before < 200e6
    assert replay.nbytes > 21e9
