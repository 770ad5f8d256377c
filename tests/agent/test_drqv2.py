"""The optimised DrQ-v2 update computes what the plain (original-repository) update computes."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from agent import augment
from agent.config import AgentConfig, SpeedConfig
from agent.drqv2 import DrQV2Agent
from agent.plain import PlainDrQV2, RandomShiftsAug
from agent.replay import ReplayBuffer

# Frames smaller than the paper's 84x84 and narrower MLPs keep 2 x 50 updates to seconds on a shared
# CPU; the code paths are the same. `study bench agent` reports the same loss gap at full size.
SIZE = 36
OBS, ACTION = (9, SIZE, SIZE), (2,)
# Optimisations that reorder floating-point sums (fused Adam, foreach lerp soft update, channels-last
# convolutions, the grid_sample shift's bilinear weights that are 1 - O(1e-7) rather than exactly 1)
# move the losses by float32 rounding; after 50 updates the measured relative gap is below 1e-4.
RTOL, ATOL = 2e-3, 1e-5


@pytest.fixture(autouse=True)
def one_thread():
    # Two OpenMP threads on a CPU shared with other jobs wait on each other at every barrier (10x slower).
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def filled_replay(seed: int = 0, episodes: int = 3, length: int = 40) -> ReplayBuffer:
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(1000, (3, SIZE, SIZE), ACTION, frame_stack=3, nstep=3, discount=0.99, seed=seed)
    for _ in range(episodes):
        for t in range(length + 1):
            frame = rng.integers(0, 256, (3, SIZE, SIZE), dtype=np.uint8)
            replay.add(frame, rng.uniform(-1, 1, ACTION).astype(np.float32), float(rng.uniform()), 1.0,
                       first=t == 0, last=t == length)
    return replay


def run_updates(agent, batches, start_step=2000):
    out = []
    for i, batch in enumerate(batches):
        metrics = agent.update(batch, start_step + i)
        out.append({k: float(v) for k, v in metrics.items()})
    return out


def test_plain_shift_equals_pad_crop():
    x = torch.randint(0, 256, (8, 9, 84, 84)).float()
    plain = RandomShiftsAug(4)(x, torch.Generator().manual_seed(5))
    ours = augment.build({"name": "pad_crop", "pad": 4})(x, torch.Generator().manual_seed(5))
    # Bilinear weights at integer shifts are 1 - O(1e-7), not exactly 1: at most ~4e-3 on the 0-255 scale.
    torch.testing.assert_close(plain, ours, rtol=0, atol=1e-2)


@pytest.mark.parametrize("speed", [SpeedConfig(), SpeedConfig(channels_last=False, fused_optim=False)],
                         ids=["default", "no-layout-no-fused"])
def test_first_50_updates_match_plain(speed):
    config = AgentConfig(batch_size=16, hidden_dim=256)
    replay = filled_replay()
    batches = [replay.sample(config.batch_size) for _ in range(50)]
    ours = DrQV2Agent(OBS, ACTION, augment.build({"name": "pad_crop", "pad": 4}), config, seed=3, speed=speed)
    plain = PlainDrQV2(OBS, ACTION, RandomShiftsAug(4), config, seed=3)
    for a, b in zip(ours.encoder.parameters(), plain.encoder.parameters(), strict=True):
        assert torch.equal(a, b)
    got, want = run_updates(ours, batches), run_updates(plain, batches)
    assert got[0].keys() == want[0].keys()
    worst = 0.0
    for g, w in zip(got, want, strict=True):
        for key in w:
            assert g[key] == pytest.approx(w[key], rel=RTOL, abs=ATOL), key
            worst = max(worst, abs(g[key] - w[key]) / max(abs(w[key]), 1e-6))
    print(f"worst relative gap over 50 updates: {worst:.2e}")


def test_state_dict_round_trip_continues_identically():
    config = AgentConfig(batch_size=8, hidden_dim=64)
    replay = filled_replay(1, episodes=2, length=20)
    batches = [replay.sample(8) for _ in range(4)]
    a = DrQV2Agent(OBS, ACTION, augment.build("pad_crop"), config, seed=0)
    run_updates(a, batches[:2])
    b = DrQV2Agent(OBS, ACTION, augment.build("pad_crop"), config, seed=9)
    buffer = io.BytesIO()  # through bytes, as a checkpoint goes: loaded optimiser state must not alias a's
    torch.save(a.state_dict(), buffer)
    buffer.seek(0)
    b.load_state_dict(torch.load(buffer, weights_only=True))
    assert run_updates(a, batches[2:]) == run_updates(b, batches[2:])


@pytest.mark.parametrize("speed", [
    SpeedConfig(amp="bf16"),
    # torch.compile takes about a minute of CPU to compile the four networks and their backward.
    pytest.param(SpeedConfig(compile=True), marks=pytest.mark.slow),
], ids=["bf16", "compile"])
def test_speed_flags_run_on_cpu(speed):
    config = AgentConfig(batch_size=4, hidden_dim=32, feature_dim=8)
    obs = (9, 16, 16)
    agent = DrQV2Agent(obs, ACTION, augment.build("pad_crop"), config, seed=0, speed=speed)
    batch = (torch.randint(0, 256, (4, *obs), dtype=torch.uint8), torch.zeros(4, 2), torch.ones(4, 1),
             torch.ones(4, 1), torch.randint(0, 256, (4, *obs), dtype=torch.uint8))
    for step in range(2):
        metrics = agent.update(batch, step)
    assert all(torch.isfinite(v) for v in metrics.values())
    assert agent.act_batch(batch[0], 0).shape == (4, 2)


def test_bad_amp_mode_names_the_valid_ones():
    from agent.errors import ConfigError

    with pytest.raises(ConfigError, match="bf16"):
        SpeedConfig(amp="fp8")


def test_q_target_variance_is_augmentation_only():
    """The k passes of the stability measure differ by their augmentation alone: with the identity both variances
    are exactly 0 (the next action's exploration noise is one draw shared by the passes), with PadCrop not."""
    config = AgentConfig(feature_dim=8, hidden_dim=16, batch_size=16)
    batch = filled_replay(seed=2).sample(16)
    for name, zero in (("none", True), ("pad_crop", False)):
        agent = DrQV2Agent(OBS, ACTION, augment.build(name), config, seed=1)
        out = agent.stability(batch, step=100)  # early: exploration stddev about 1, a wide noise
        assert (out["q_variance"] == 0.0 and out["q_target_variance"] == 0.0) is zero, (name, out)
