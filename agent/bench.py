"""``study bench agent``: our agent next to the plain DrQ-v2 implementation, measured in one run.

Every figure comes from timing real components: the update of both agents on the same replay
batches (interleaved, so that load from other processes hits both alike), replay sampling, real
DMC environment steps with 84x84 rendering, the acting forward, and a lockstep batched evaluation.
On CPU the updates are timed twice: with glibc's allocator as it comes (how DrQ-v2 runs), then
with freed memory kept for reuse (``SpeedConfig.reuse_cpu_memory``, how our CPU runs allocate):
keys ending ``_reused_memory``. Frames/s end to end is composed from those parts on the paper's schedule (one update every 2 agent
steps, 10 evaluation episodes every 10k frames): per 10k training frames, 5k env steps + acts +
2.5k updates, plus 10 episodes of evaluation. The plain side steps its evaluation episodes one at a
time (DrQ-v2's loop); ours steps them in lockstep with one batched forward.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import os
import resource
import statistics
import time

import numpy as np
import torch

from agent import augment, envs, memory
from agent.augment import native
from agent.config import AgentConfig, EnvConfig, SpeedConfig
from agent.drqv2 import DrQV2Agent
from agent.plain import PlainDrQV2, RandomShiftsAug, StackedReplay
from agent.replay import ReplayBuffer


@dataclasses.dataclass(frozen=True)
class BenchSize:
    batch: int = 256
    """Update batch (the paper's: 256)."""
    updates: int = 4
    """Timed updates per agent (after one warm-up each); the fastest is reported, and the median."""
    env_steps: int = 100
    """Timed environment steps (agent steps, 2 frames each)."""
    eval_envs: int = 10
    """Environments stepped in lockstep for the evaluation figure (the paper's 10 episodes)."""
    eval_steps: int = 20
    """Timed lockstep evaluation steps."""
    replay_transitions: int = 100_000
    """Transitions written into a fresh replay for the memory figure."""


FULL = BenchSize()
TINY = BenchSize(batch=8, updates=2, env_steps=10, eval_envs=2, eval_steps=3, replay_transitions=2_000)
EVAL_EPISODE_STEPS = 500  # DMC: 1000 frames at action repeat 2
PAPER_EVAL_EVERY_FRAMES, PAPER_EVAL_EPISODES = 10_000, 10


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports KiB


class _Clock:
    def __init__(self, device: torch.device):
        self.cuda = device.type == "cuda"

    def __call__(self) -> float:
        if self.cuda:
            torch.cuda.synchronize()
        return time.perf_counter()


def _fill_replay(replay: ReplayBuffer, transitions: int, action_dim: int, rng: np.random.Generator,
                 episode_steps: int = EVAL_EPISODE_STEPS) -> None:
    frame = rng.integers(0, 256, replay.frames.shape[1:], dtype=np.uint8)
    t = 0
    while t < transitions:
        for s in range(episode_steps + 1):
            replay.add(frame, rng.uniform(-1, 1, action_dim).astype(np.float32), float(rng.uniform()), 1.0,
                       first=s == 0, last=s == episode_steps)
            t += 1
            if t >= transitions and s == episode_steps:
                break


def bench_updates(size: BenchSize, device: torch.device, speed: SpeedConfig, seed: int = 0) -> dict:
    """Updates/s of ours and plain on identical batches, and the largest loss gap between them."""
    obs_shape, action_shape = (9, 84, 84), (1,)
    config = AgentConfig(batch_size=size.batch)
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(20_000, (3, 84, 84), action_shape, 3, config.nstep, config.discount, seed=seed,
                          device=device, on_device=speed.replay_on_device)
    _fill_replay(replay, 2 * EVAL_EPISODE_STEPS + 2, 1, rng)
    for t in range(replay.total):  # distinct frames, so the augmentation and convolutions see real variety
        replay.frames[t] = torch.from_numpy(rng.integers(0, 256, (3, 84, 84), dtype=np.uint8))
    batches = [replay.sample(size.batch) for _ in range(size.updates + 1)]
    ours = DrQV2Agent(obs_shape, action_shape, augment.build({"name": "pad_crop", "pad": 4}), config,
                      device=device, seed=seed, speed=speed)
    plain = PlainDrQV2(obs_shape, action_shape, RandomShiftsAug(4), config, device=device, seed=seed)
    clock = _Clock(device)
    times: dict[str, list[float]] = {"ours": [], "plain": []}
    gap = 0.0
    for i, batch in enumerate(batches):  # interleaved: the same background load for both
        t0 = clock()
        got = {k: float(v) for k, v in ours.update(batch, 2000 + i).items()}
        t1 = clock()
        want = plain.update(batch, 2000 + i)
        t2 = clock()
        if i > 0:  # the first update of each is a warm-up (allocator, kernels, compile)
            times["ours"].append(t1 - t0)
            times["plain"].append(t2 - t1)
        gap = max(gap, *(abs(got[k] - w) / max(abs(w), 1e-3) for k, w in want.items()))
    t0 = clock()
    for _ in range(5):
        replay.sample(size.batch)
    sample_s = (clock() - t0) / 5
    # The fastest of the timed updates: other processes on a shared machine only ever add time.
    ours_s, plain_s = min(times["ours"]), min(times["plain"])
    return {"batch": size.batch, "update_s_ours": ours_s, "update_s_plain": plain_s,
            "update_s_median_ours": statistics.median(times["ours"]),
            "update_s_median_plain": statistics.median(times["plain"]),
            "updates_per_s_ours": 1 / ours_s, "updates_per_s_plain": 1 / plain_s,
            "update_speedup": plain_s / ours_s, "max_relative_loss_gap": gap,
            "replay_sample_s": sample_s, "replay_sample_fraction_of_update": sample_s / ours_s,
            "_agents": (ours, plain)}


def bench_env(size: BenchSize, device: torch.device, ours: DrQV2Agent, plain: PlainDrQV2,
              task: str, seed: int = 0) -> dict:
    """Environment steps/s, acting forward and lockstep evaluation step, with real rendering."""
    from agent.train import evaluate

    env = envs.make(task, seed, EnvConfig())
    ts = env.reset()
    clock = _Clock(device)
    env_s, act_ours, act_plain = [], [], []
    rng = np.random.default_rng(seed)
    for _ in range(size.env_steps):
        t0 = clock()
        ours.act(ts.observation, 10_000, eval_mode=False)
        t1 = clock()
        with torch.no_grad():
            obs = torch.as_tensor(ts.observation, device=device).unsqueeze(0).float()
            plain.actor(plain.encoder(obs), 0.1).sample(plain.noise_gen, clip=None).cpu()
        t2 = clock()
        ts = env.step(rng.uniform(-1, 1, env.action_shape).astype(np.float32))
        env_s.append(time.perf_counter() - t2)
        act_ours.append(t1 - t0)
        act_plain.append(t2 - t1)
        if ts.last:
            ts = env.reset()
    eval_envs = [envs.make(task, seed + i, EnvConfig()) for i in range(size.eval_envs)]

    class Truncated:  # evaluate() on the first eval_steps steps of each episode
        def __init__(self, inner):
            self.inner, self.n = inner, 0

        def reset(self):
            self.n = 0
            return self.inner.reset()

        def step(self, action):
            self.n += 1
            ts = self.inner.step(action)
            return dataclasses.replace(ts, last=ts.last or self.n >= size.eval_steps)

    with envs.closing_all([env, *eval_envs]):
        t0 = clock()
        evaluate(ours, [Truncated(e) for e in eval_envs], 10_000)
        lockstep_s = (clock() - t0) / size.eval_steps  # one step of all eval_envs episodes
    return {"env_step_s": statistics.median(env_s), "env_steps_per_s": 1 / statistics.median(env_s),
            "act_s_ours": statistics.median(act_ours), "act_s_plain": statistics.median(act_plain),
            "eval_lockstep_s": lockstep_s, "eval_envs": size.eval_envs}


def compose_fps(u: dict, e: dict) -> dict:
    """Frames/s on the paper's schedule from the measured parts (see the module docstring)."""
    frames = PAPER_EVAL_EVERY_FRAMES
    steps = frames // 2  # action repeat 2
    out = {}
    for side in ("ours", "plain"):
        train_s = steps * (e["env_step_s"] + e[f"act_s_{side}"]) + (steps // 2) * u[f"update_s_{side}"]
        if side == "ours":  # lockstep: all episodes advance together, one batched forward per step
            eval_s = EVAL_EPISODE_STEPS * e["eval_lockstep_s"] * PAPER_EVAL_EPISODES / e["eval_envs"]
        else:  # one episode after another, one forward per step
            eval_s = PAPER_EVAL_EPISODES * EVAL_EPISODE_STEPS * (e["env_step_s"] + e["act_s_plain"])
        out[f"train_frames_per_s_{side}"] = frames / train_s
        out[f"end_to_end_frames_per_s_{side}"] = frames / (train_s + eval_s)
    out["end_to_end_speedup"] = out["end_to_end_frames_per_s_ours"] / out["end_to_end_frames_per_s_plain"]
    return out


def bench_memory(size: BenchSize, device: torch.device, speed: SpeedConfig) -> dict:
    """Replay bytes per transition (ours, DrQ-v2's stacked storage) and the memory of N filled transitions."""
    gc.collect()
    before = _rss_bytes()
    replay = ReplayBuffer(size.replay_transitions, (3, 84, 84), (1,), 3, 3, 0.99, seed=0, device=device,
                          on_device=speed.replay_on_device)
    _fill_replay(replay, size.replay_transitions, 1, np.random.default_rng(0))
    rss_delta = _rss_bytes() - before
    out = {"replay_transitions": size.replay_transitions, "replay_nbytes": replay.nbytes,
           "replay_rss_delta_bytes": rss_delta if not speed.replay_on_device else None,
           "replay_bytes_per_transition_ours": replay.nbytes / replay.capacity,
           "replay_bytes_per_transition_plain": StackedReplay.bytes_per_transition((9, 84, 84), (1,))}
    out["replay_memory_ratio"] = out["replay_bytes_per_transition_plain"] / out["replay_bytes_per_transition_ours"]
    del replay
    return out


def run(device: str = "cpu", size: BenchSize = FULL, task: str = "cartpole_balance",
        speed: SpeedConfig = SpeedConfig(), threads: int | None = None, seed: int = 0) -> dict:
    """Every figure of ``study bench agent`` as one flat dict (seconds, bytes, per-second rates)."""
    if threads:
        torch.set_num_threads(threads)
    dev = torch.device(device)
    native.set_enabled(speed.native_augment)
    load = os.getloadavg()[0]
    result: dict = {"device": str(dev), "torch": torch.__version__, "threads": torch.get_num_threads(),
                    "cuda": torch.version.cuda, "load_1min_before": round(load, 2), "task": task,
                    "speed": dataclasses.asdict(speed)}
    if dev.type == "cuda":
        result["gpu"] = torch.cuda.get_device_name(dev)
    result.update(bench_memory(size, dev, speed))
    # glibc's own allocator behaviour first (how DrQ-v2 runs), then memory reuse as our CPU runs use it
    memory.reuse_freed_cpu_memory(False)
    updates = bench_updates(size, dev, speed, seed)
    ours, plain = updates.pop("_agents")
    result.update(updates)
    if speed.reuse_cpu_memory and dev.type == "cpu" and memory.reuse_freed_cpu_memory():
        reused = bench_updates(size, dev, speed, seed)
        reused.pop("_agents")
        result.update({f"{k}_reused_memory": reused[k] for k in ("update_s_ours", "update_s_plain", "update_speedup")})
    result.update(bench_env(size, dev, ours, plain, task, seed))
    result.update(compose_fps(result, result))
    result["peak_rss_bytes"] = _peak_rss_bytes()
    with contextlib.suppress(Exception):
        result["load_1min_after"] = round(os.getloadavg()[0], 2)
    return result
