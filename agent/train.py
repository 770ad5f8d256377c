"""Train one DrQ-v2 agent on one task, reporting results as they come to a :class:`Recorder`.

The loop is DrQ-v2's: uniform actions for the first ``num_expl_steps`` agent steps, no update
before ``seed_frames``, one update every ``update_every_steps`` agent steps, and an evaluation of
``eval_episodes`` mean-policy episodes at frame 0, every ``eval_every_frames`` and at the end.
As in DrQ-v2, updates sample completed episodes only: with ``seed_frames`` shorter than one episode
(never with the paper's settings) the first updates wait until an episode has ended.
Its schedule is named predicates (:class:`Schedule`, after DrQ-v2's ``Until``/``Every``); evaluation,
update and episode end are one method each of :class:`Training`, which holds what the loop changes.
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
from agent.timestep import TimeStep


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


@dataclasses.dataclass(frozen=True)
class Until:
    """True while a count is below ``until`` (DrQ-v2's ``utils.Until``)."""

    until: int

    def __call__(self, count: int) -> bool:
        return count < self.until


@dataclasses.dataclass(frozen=True)
class Every:
    """True on every multiple of ``every`` (DrQ-v2's ``utils.Every``); never with ``every`` 0 (off)."""

    every: int

    def __call__(self, count: int) -> bool:
        return self.every > 0 and count % self.every == 0


@dataclasses.dataclass(frozen=True)
class At:
    """True at the counts listed."""

    counts: frozenset[int]

    def __call__(self, count: int) -> bool:
        return count in self.counts


@dataclasses.dataclass(frozen=True)
class Schedule:
    """When the loop does what: agent steps, but updates for ``stability``."""

    training: Until
    """Train until the budget (``train_frames``)."""
    seeding: Until
    """No update while seeding (``seed_frames``)."""
    update: Every
    """One update every ``update_every_steps``."""
    evaluation: At
    """Evaluate at :meth:`RunConfig.eval_frames`."""
    stability: Every
    """Q variances every ``stability_every_updates`` updates (0: never)."""

    @classmethod
    def of(cls, config: RunConfig) -> Schedule:
        repeat = config.env.action_repeat  # each evaluation frame is a whole agent step (RunConfig.eval_frames)
        return cls(training=Until(config.train_steps), seeding=Until(config.agent.seed_frames // repeat),
                   update=Every(config.agent.update_every_steps),
                   evaluation=At(frozenset(f // repeat for f in config.eval_frames())),
                   stability=Every(config.stability_every_updates))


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


def _eval_envs(config: RunConfig, env: envs.PixelEnv) -> list[envs.PixelEnv]:
    """One environment per evaluation episode, stepped in lockstep; or one for its episodes in turn (CARLA)."""
    count = config.eval_episodes if env.lockstep_evaluation else 1
    return [envs.make(config.task, int(s), config.env, evaluation=True)
            for s in np.random.SeedSequence([config.seed, 1]).generate_state(count)]


class Training:
    """One run's agent, replay and environments, and the loop's state (:class:`Counters`, the episode's)."""

    def __init__(self, config: RunConfig, recorder: Recorder, env: envs.PixelEnv,
                 eval_envs: Sequence[envs.PixelEnv], replay_seed: int, device: str | torch.device,
                 speed: SpeedConfig, started: float):
        self.config, self.recorder, self.env, self.eval_envs = config, recorder, env, list(eval_envs)
        ac = config.agent
        self.aug = per_view(augment.build(config.augmentation, seed=config.seed), env.views)
        self.agent = DrQV2Agent(env.observation_shape, env.action_shape, self.aug, ac, device=device,
                                seed=config.seed, speed=speed)
        self.replay = ReplayBuffer(ac.replay_capacity, env.frame_shape, env.action_shape,
                                   config.env.frame_stack, ac.nstep, ac.discount, seed=replay_seed, device=device,
                                   on_device=speed.replay_on_device)
        self.counters = Counters(step=0, updates=0, active_op=None, last_eval_frame=-1, final=float("nan"),
                                 wall_seconds=0.0)
        self.started = started  # perf_counter of the run's start (earlier, on resume: its wall time so far)
        self.pending: dict[str, list[torch.Tensor]] = {}  # update metrics since the episode began
        self.episode_return, self.episode_steps, self.episode_start = 0.0, 0, started  # set by begin_episode

    @property
    def step(self) -> int:
        return self.counters.step

    @property
    def frame(self) -> int:
        return self.counters.step * self.config.env.action_repeat

    @property
    def evaluated_here(self) -> bool:
        """This frame has its evaluation (a resumed run's first frame, or the last one evaluated)."""
        return self.counters.last_eval_frame == self.frame

    def begin_episode(self) -> TimeStep:
        ts = self.env.reset()
        self.replay.add(ts.frame, None, 0.0, 1.0, first=True, last=False)
        self.episode_return, self.episode_steps, self.episode_start = 0.0, 0, time.perf_counter()
        return ts

    def evaluate(self) -> None:
        """``eval_episodes`` episodes of the mean policy, recorded at this frame."""
        rounds = self.config.eval_episodes // len(self.eval_envs)
        self.agent.train(False)
        results = [evaluate(self.agent, self.eval_envs, self.step) for _ in range(rounds)]
        self.agent.train(True)
        returns, lengths = [r for rs, _ in results for r in rs], [n for _, ns in results for n in ns]
        self.counters.last_eval_frame, self.counters.final = self.frame, float(np.mean(returns))
        self.recorder.evaluation(self.frame, returns, lengths)

    def update(self, stability_due: Every) -> None:
        """One update on a sampled batch (its metrics wait for the episode's end); a new active op is recorded."""
        step = self.step
        batch = self.replay.sample(self.config.agent.batch_size)
        metrics = self.agent.update(batch, step)
        self.counters.updates += 1
        if stability_due(self.counters.updates):
            self.recorder.metrics(self.frame, self.agent.stability(batch, step))
        for k, v in metrics.items():
            self.pending.setdefault(k, []).append(v)
        if self.aug.active != self.counters.active_op:
            self.counters.active_op = self.aug.active
            self.recorder.schedule(step, self.counters.active_op)

    def act(self, ts: TimeStep) -> np.ndarray:
        """The exploration policy's action (uniform for the first ``num_expl_steps``)."""
        return self.agent.act(ts.observation, self.step, eval_mode=False).cpu().numpy()

    def step_env(self, action: np.ndarray) -> TimeStep:
        ts = self.env.step(action)
        self.replay.add(ts.frame, action, ts.reward, ts.discount, first=False, last=ts.last)
        self.episode_return += ts.reward
        self.episode_steps += 1
        self.counters.step += 1
        return ts

    def end_episode(self) -> None:
        """The episode's return, length, speed and averaged update metrics: one host sync per episode."""
        frames = self.episode_steps * self.config.env.action_repeat
        values = {"episode_return": self.episode_return, "episode_length_frames": frames,
                  "fps": frames / max(time.perf_counter() - self.episode_start, 1e-9)}
        values.update({k: torch.stack(v).mean().item() for k, v in self.pending.items()})
        self.recorder.metrics(self.frame, values)
        self.pending.clear()

    # -- checkpoints: resume, save at an evaluation, save the final policy -----------------------------
    def resume(self, checkpoint: Checkpoint) -> bool:
        """Continue from ``checkpoint``'s latest state, if it has one."""
        resumed = checkpoint.restore(self.agent, self.replay, self.env, self.eval_envs)
        if resumed is None:
            return False
        self.counters, self.started = resumed, time.perf_counter() - resumed.wall_seconds
        return True

    def save_checkpoint(self, checkpoint: Checkpoint) -> None:
        """The whole run's state, right after an evaluation that falls on an episode boundary."""
        counters = dataclasses.replace(self.counters, wall_seconds=time.perf_counter() - self.started)
        checkpoint.save(self.agent, self.replay, self.env, self.eval_envs, frame=self.frame,
                        counters=counters)
        self.recorder.checkpoint(self.frame, self.step, str(checkpoint.path))

    def save_final_policy(self, checkpoint: Checkpoint) -> None:
        """The trained policy, for probes (hardness)."""
        checkpoint.save_policy(self.agent, step=self.step)

    def summary(self) -> Summary:
        return Summary(frames=self.frame, updates=self.counters.updates,
                       final_eval_return=self.counters.final, wall_seconds=time.perf_counter() - self.started)


def _use_speed_settings(speed: SpeedConfig, device: str | torch.device) -> None:
    """The process-wide parts of ``speed``: the CPU allocator's reuse of freed memory, the C kernels."""
    if speed.reuse_cpu_memory and torch.device(device).type == "cpu":
        memory.reuse_freed_cpu_memory()
    native.set_enabled(speed.native_augment)


def train(config: RunConfig, recorder: Recorder, device: str | torch.device = "cpu",
          checkpoint: Checkpoint | None = None, speed: SpeedConfig = SpeedConfig()) -> Summary:
    """Train; with ``checkpoint``, resume from its latest state if any and checkpoint after each evaluation
    that falls on an episode boundary (see :mod:`agent.checkpoint`). ``speed`` changes how fast, not
    what (see SpeedConfig); it is not part of the run id."""
    started = time.perf_counter()
    _use_speed_settings(speed, device)
    seeds = np.random.SeedSequence(config.seed).generate_state(3)
    env = envs.make(config.task, int(seeds[0]), config.env)
    eval_envs = _eval_envs(config, env)
    with envs.closing_all([env, *eval_envs]):
        run = Training(config, recorder, env, eval_envs, int(seeds[1]), device, speed, started)
        due = Schedule.of(config)
        ts = run.begin_episode()
        if checkpoint is not None and run.resume(checkpoint):
            ts = env.reset()  # the checkpoint's episode, replayed from the RNG state it was reset from
        while due.training(run.step):
            if ts.last:
                ts = run.begin_episode()
            if due.evaluation(run.step) and not run.evaluated_here:
                run.evaluate()
                if checkpoint is not None and ts.first:  # an episode boundary: nothing mid-episode to save
                    run.save_checkpoint(checkpoint)
            action = run.act(ts)
            if not due.seeding(run.step) and due.update(run.step) and len(run.replay) > 0:
                run.update(due.stability)
            ts = run.step_env(action)
            if ts.last:
                run.end_episode()
        if not run.evaluated_here:  # the final evaluation (config.final_frame)
            run.evaluate()
        if checkpoint is not None:
            run.save_final_policy(checkpoint)
        return run.summary()
