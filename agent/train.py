"""Train one DrQ-v2 agent on one task, reporting results as they come to a :class:`Recorder`.

The loop is DrQ-v2's: uniform actions for the first ``num_expl_steps`` agent steps, no update
before ``seed_frames``, one update every ``update_every_steps`` agent steps, and an evaluation of
``eval_episodes`` mean-policy episodes at frame 0, every ``eval_every_frames`` and at the end.
As in DrQ-v2, updates sample completed episodes only: with ``seed_frames`` shorter than one episode
(never with the paper's settings) the first updates wait until an episode has ended.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np
import torch

from agent import augment, envs, memory
from agent.augment import native
from agent.augment.views import per_view
from agent.checkpoint import Checkpoint, Counters
from agent.config import RunConfig, SpeedConfig
from agent.drqv2 import DrQV2Agent
from agent.replay import ReplayBuffer


class Recorder(Protocol):
    """Where a run's results go (the study's database or journal). Frames are environment frames."""

    def evaluation(self, frame: int, returns: Sequence[float], lengths: Sequence[int]) -> None: ...

    def metrics(self, frame: int, values: Mapping[str, float]) -> None: ...

    def schedule(self, step: int, op: str) -> None:
        """The augmentation ``op`` is active from agent step ``step`` on."""
        ...

    def checkpoint(self, frame: int, step: int, path: str) -> None:
        """A checkpoint of the run at ``frame`` (agent step ``step``) was written to ``path``."""
        ...


@dataclasses.dataclass
class Summary:
    frames: int
    updates: int
    final_eval_return: float
    wall_seconds: float


def evaluate(agent: DrQV2Agent, eval_envs: Sequence[envs.PixelEnv], step: int) -> tuple[list[float], list[int]]:
    """One episode in each env, stepped in lockstep with one batched forward of the mean policy."""
    steps = [e.reset() for e in eval_envs]
    returns = [0.0] * len(eval_envs)
    lengths = [0] * len(eval_envs)
    alive = list(range(len(eval_envs)))
    while alive:
        obs = torch.from_numpy(np.stack([steps[i].observation for i in alive]))
        actions = agent.act_batch(obs, step).cpu().numpy()
        for i, action in zip(alive, actions, strict=True):
            steps[i] = eval_envs[i].step(action)
            returns[i] += steps[i].reward
            lengths[i] += 1
        alive = [i for i in alive if not steps[i].last]
    return returns, lengths


def train(config: RunConfig, recorder: Recorder, device: str | torch.device = "cpu",
          checkpoint: Checkpoint | None = None, speed: SpeedConfig = SpeedConfig()) -> Summary:
    """Train; with ``checkpoint``, resume from its latest state if any and checkpoint after each evaluation
    that falls on an episode boundary (see :mod:`agent.checkpoint`). ``speed`` changes how fast, not
    what (see SpeedConfig); it is not part of the run id."""
    start = time.perf_counter()
    cfg, ac = config, config.agent
    if speed.reuse_cpu_memory and torch.device(device).type == "cpu":
        memory.reuse_freed_cpu_memory()
    native.set_enabled(speed.native_augment)
    seeds = np.random.SeedSequence(cfg.seed).generate_state(3)
    env = envs.make(cfg.task, int(seeds[0]), cfg.env)
    # One environment per evaluation episode, stepped in lockstep; or one, for its episodes in turn (CARLA).
    eval_count = cfg.eval_episodes if env.lockstep_evaluation else 1
    eval_envs = [envs.make(cfg.task, int(s), cfg.env, evaluation=True)
                 for s in np.random.SeedSequence([cfg.seed, 1]).generate_state(eval_count)]
    with envs.closing_all([env, *eval_envs]):
        aug = per_view(augment.build(cfg.augmentation, seed=cfg.seed), env.views)
        agent = DrQV2Agent(env.observation_shape, env.action_shape, aug, ac, device=device, seed=cfg.seed,
                           speed=speed)
        replay = ReplayBuffer(ac.replay_capacity, env.frame_shape, env.action_shape, cfg.env.frame_stack,
                              ac.nstep, ac.discount, seed=int(seeds[1]), device=device,
                              on_device=speed.replay_on_device)
        repeat = cfg.env.action_repeat
        eval_at = set(cfg.eval_frames())
        seed_steps = ac.seed_frames // repeat
        last_eval_frame, updates, active_op = -1, 0, None
        pending: dict[str, list[torch.Tensor]] = {}

        def run_eval(step: int) -> float:
            nonlocal last_eval_frame
            agent.train(False)
            rounds = [evaluate(agent, eval_envs, step) for _ in range(cfg.eval_episodes // eval_count)]
            returns, lengths = [r for rs, _ in rounds for r in rs], [n for _, ns in rounds for n in ns]
            agent.train(True)
            last_eval_frame = step * repeat
            recorder.evaluation(last_eval_frame, returns, lengths)
            return float(np.mean(returns))

        step, final = 0, float("nan")
        ts = env.reset()
        replay.add(ts.frame, None, 0.0, 1.0, first=True, last=False)
        episode_return, episode_steps, episode_start = 0.0, 0, time.perf_counter()
        # -- checkpoint/resume hook (1/2): continue from the latest checkpoint ---------------------------
        resumed = checkpoint.restore(agent, replay, env, eval_envs) if checkpoint is not None else None
        if resumed is not None:
            step, updates, active_op = resumed.step, resumed.updates, resumed.active_op
            last_eval_frame, final = resumed.last_eval_frame, resumed.final
            start = time.perf_counter() - resumed.wall_seconds
            ts = env.reset()  # the checkpoint's episode, replayed from the RNG state it was reset from
        # ------------------------------------------------------------------------------------------------
        while step < cfg.train_steps:
            if ts.last:
                ts = env.reset()
                replay.add(ts.frame, None, 0.0, 1.0, first=True, last=False)
                episode_return, episode_steps, episode_start = 0.0, 0, time.perf_counter()
            if step * repeat in eval_at and step * repeat != last_eval_frame:
                final = run_eval(step)
                # -- checkpoint/resume hook (2/2): right after the evaluation, at an episode boundary -----
                if checkpoint is not None and ts.first:
                    checkpoint.save(agent, replay, env, eval_envs, frame=step * repeat, counters=Counters(
                        step=step, updates=updates, active_op=active_op, last_eval_frame=last_eval_frame,
                        final=final, wall_seconds=time.perf_counter() - start))
                    recorder.checkpoint(step * repeat, step, str(checkpoint.path))
                # ---------------------------------------------------------------------------------------
            action = agent.act(ts.observation, step, eval_mode=False).cpu().numpy()
            if step >= seed_steps and step % ac.update_every_steps == 0 and len(replay) > 0:
                batch = replay.sample(ac.batch_size)
                metrics = agent.update(batch, step)
                updates += 1
                if cfg.stability_every_updates and updates % cfg.stability_every_updates == 0:
                    recorder.metrics(step * repeat, agent.stability(batch, step))
                for k, v in metrics.items():
                    pending.setdefault(k, []).append(v)
                if aug.active != active_op:
                    active_op = aug.active
                    recorder.schedule(step, active_op)
            ts = env.step(action)
            replay.add(ts.frame, action, ts.reward, ts.discount, first=False, last=ts.last)
            episode_return += ts.reward
            episode_steps += 1
            step += 1
            if ts.last:  # one host sync per episode for the averaged update metrics
                values = {"episode_return": episode_return, "episode_length_frames": episode_steps * repeat,
                          "fps": episode_steps * repeat / max(time.perf_counter() - episode_start, 1e-9)}
                values.update({k: torch.stack(v).mean().item() for k, v in pending.items()})
                recorder.metrics(step * repeat, values)
                pending.clear()
        if last_eval_frame != step * repeat:  # the final evaluation (cfg.final_frame)
            final = run_eval(step)
        if checkpoint is not None:  # checkpoint hook (3/3): the final policy, for probes (hardness)
            checkpoint.save_policy(agent, step=step)
        return Summary(frames=step * repeat, updates=updates, final_eval_return=final,
                       wall_seconds=time.perf_counter() - start)
