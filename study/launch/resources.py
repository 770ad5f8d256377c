"""What a run needs of a machine: peak RAM, disk while it runs and after it is done, and its updates.

Worked out from the run's configuration and the real objects it builds: bytes per transition from the replay
itself (:class:`agent.replay.ReplayBuffer`, frame + action + reward + discount: 21,180 B for an 84x84 DMC task
with one action), the weights from the networks themselves. What a run holds at its peak:

- the replay at its fill for the budget: min(capacity, agent steps + 1) transitions (host memory grows as it
  fills: agent.memory.lazy_zeros);
- the networks: encoder, actor, critic and its target, Adam's two moments and the gradients;
- one update's working set (the float batch and the encoder's feature maps, kept for the backward pass);
- the checkpoint being written (the replay's rows since the previous one, copied into a chunk);
- the process and its environments: PROCESS_BYTES, and ENV_BYTES per environment (one to train, one per
  evaluation episode stepped in lockstep), measured with software EGL.

On disk while it runs: the replay's chunks (the whole replay, written a chunk per checkpoint), the checkpoint
twice while it is replaced, and the policy; after it is done: what its keep setting keeps (study.job.retention).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterable, Sequence

from study.errors import LaunchError
from study.launch.executors import executor_for

PROCESS_BYTES = 500_000_000
"""One run's process before its replay and networks: Python, torch, MuJoCo and the first GL context (measured:
290 MB after imports, 220 MB more with the first environment, software EGL, rounded down)."""
ENV_BYTES = 85_000_000
"""Each further environment: its physics and its render buffers (measured: 83 MB per cartpole env, software EGL)."""
SMALL_FILES_BYTES = 1_000_000
"""A done run's journal and logs, which it always keeps (about 100 KB at the paper's budgets)."""
GB = 1e9


@dataclasses.dataclass(frozen=True)
class RunResources:
    """One run's needs (bytes) and its updates."""

    updates: int
    transitions: int
    """Replay transitions held at the end (its fill for the budget)."""
    bytes_per_transition: int
    replay: int
    models: int
    ram: int
    """Peak RAM of the run's process."""
    disk_running: int
    """Peak disk while it runs: the replay's chunks, the checkpoint (twice while replaced) and the policy."""
    disk_done: int
    """Disk left once it is done and released (its keep setting's)."""


EPISODE_FRAMES = 1000
"""Frames of a DMC episode (the suite's 1,000 steps of physics at the task's control rate: DrQ-v2's setting)."""


def updates(config) -> int:
    """Updates a run makes (agent.train): one every ``update_every_steps`` agent steps from ``seed_frames`` on, once
    the replay holds a completed episode (an episode of EPISODE_FRAMES; a CARLA episode may end sooner)."""
    every, repeat = config.agent.update_every_steps, config.env.action_repeat
    start = max(config.agent.seed_frames // repeat, -(-EPISODE_FRAMES // repeat))
    first = -(-start // every) * every
    return max(0, -(-(config.train_steps - first) // every))


@functools.cache
def bytes_per_transition(frame_shape: tuple[int, ...], action_shape: tuple[int, ...]) -> int:
    """What one transition takes in the real replay (its arrays' bytes per slot; the chunks on disk hold the same)."""
    from agent.replay import ReplayBuffer

    replay = ReplayBuffer(2, frame_shape, action_shape, frame_stack=3, nstep=1, discount=0.99, seed=0)
    return replay.nbytes // replay.capacity


@functools.cache
def _parameters(obs_shape: tuple[int, ...], action_dim: int, feature_dim: int, hidden_dim: int) -> tuple[int, ...]:
    """Parameters of the encoder, actor and critic, and the encoder's feature-map elements per observation."""
    import torch

    from agent.networks import Actor, Critic, Encoder

    encoder = Encoder(obs_shape)
    count = [sum(p.numel() for p in net.parameters()) for net in
             (encoder, Actor(encoder.repr_dim, action_dim, feature_dim, hidden_dim),
              Critic(encoder.repr_dim, action_dim, feature_dim, hidden_dim))]
    maps, x = 0, torch.zeros(1, *obs_shape)
    with torch.no_grad():
        for layer in encoder.convnet:
            x = layer(x)
            maps += x.numel() if isinstance(layer, torch.nn.Conv2d) else 0
    return (*count, maps)


def of_run(config, keep: str) -> RunResources:
    """The needs of the run ``config`` (agent.config.RunConfig) that keeps ``keep`` (resolved) once done."""
    from agent import envs
    from study.job.retention import DELETES

    frame_shape, action_shape = envs.shapes(config.task, config.env)
    per = bytes_per_transition(frame_shape, action_shape)
    ac, stack = config.agent, config.env.frame_stack
    # One time step per agent step, and one first time step per episode (DMC episodes are 1,000 frames).
    transitions = min(ac.replay_capacity, config.train_steps + -(-config.train_frames // EPISODE_FRAMES))
    obs_shape = (frame_shape[0] * stack, *frame_shape[1:])
    encoder, actor, critic, maps = _parameters(obs_shape, action_shape[0], ac.feature_dim, ac.hidden_dim)
    trained = encoder + actor + critic
    models = 4 * (trained + critic + 3 * trained)  # weights and the critic's target; Adam's moments; gradients
    batch = ac.batch_size * (2 * math.prod(obs_shape) + 3 * maps) * 4  # float obs, next_obs; maps kept, grads
    chunk = min(transitions, max(1, config.eval_every_frames // config.env.action_repeat)) * per
    envs_count = 1 + (config.eval_episodes if config.task not in _carla_tasks() else 1)
    replay = transitions * per
    ram = PROCESS_BYTES + (envs_count - 1) * ENV_BYTES + replay + models + batch + chunk
    checkpoint = 4 * (trained + critic + 2 * trained)  # the agent's state: weights, target, Adam's moments
    policy = 4 * (encoder + actor)
    disk_running = replay + chunk + 2 * checkpoint + policy + SMALL_FILES_BYTES
    kept = {"resume": replay + chunk + checkpoint, "policy": policy}
    disk_done = SMALL_FILES_BYTES + sum(size for kind, size in kept.items() if kind not in DELETES[keep])
    return RunResources(updates(config), transitions, per, replay, models, ram, disk_running, disk_done)


@functools.cache
def _carla_tasks() -> frozenset[str]:
    from agent.carla import WEATHERS

    return frozenset(WEATHERS)


def fmt(size: float) -> str:
    """Bytes as TB from 1 TB, GB from 1 GB, else MB."""
    if size >= 1e12:
        return f"{size / 1e12:,.2f} TB"
    return f"{size / GB:,.1f} GB" if size >= GB else f"{size / 1e6:,.1f} MB"


# -- the node's memory, and the runs packed into one job --------------------------------------------------


def node_memory(settings) -> tuple[int | None, str]:
    """Bytes of memory of a node the jobs of ``settings`` run on, and where that figure comes from:
    ``launcher.memory_per_node``, else what their executor knows (the Slurm partition's RealMemory, this host's
    memory: study.launch.executors); None where it cannot be read."""
    if settings.memory_per_node:
        return int(settings.memory_per_node * GB), "launcher.memory_per_node"
    return executor_for(settings).node_memory()


def check_fits(per_run_ram: Iterable[tuple[str, int]], runs_per_job: int, settings) -> None:
    """Refuse, in one line naming the numbers, ``runs_per_job`` runs per job that cannot fit a node's memory:
    the largest ``runs_per_job`` of ``per_run_ram`` (``(label, bytes)``) together."""
    if runs_per_job < 2:
        return
    ram = sorted(per_run_ram, key=lambda pair: -pair[1])[:runs_per_job]
    node, where = node_memory(settings)
    if not ram or node is None:
        return
    need = sum(size for _, size in ram)
    if need > node:
        fits = max(1, sum(1 for i in range(1, len(ram) + 1) if sum(s for _, s in ram[:i]) <= node))
        raise LaunchError(f"launcher.runs_per_job {runs_per_job}: {len(ram)} runs of up to {fmt(ram[0][1])} peak RAM "
                          f"each ({ram[0][0]}) need {fmt(need)}, more than a node's {fmt(node)} ({where}); "
                          f"pack at most {fits} runs per job, or set launcher.memory_per_node")


def job_memory(per_run_ram: Sequence[int], runs_per_job: int) -> int:
    """Bytes the largest job of ``runs_per_job`` runs needs (its Slurm --mem)."""
    ram = sorted(per_run_ram, reverse=True)[:max(1, runs_per_job)]
    return sum(ram)


def for_jobs(jobs: Sequence, settings, store=None):
    """``settings`` for submitting ``jobs``: refused (LaunchError) when ``runs_per_job`` of their runs cannot fit a
    node's memory; on Slurm with ``mem_gb`` 0, --mem set to what the largest job needs (its runs' peak RAM, 10%
    over) where a node's memory is known (``memory_per_node``, or RealMemory set in slurm.conf). Jobs that are not training runs (probes) count nothing."""
    from agent.config import RunConfig
    from study.job.runner import RunJob

    runs = [job for job in jobs if isinstance(job, RunJob)]
    executor = executor_for(settings)
    asks_memory = executor.requests_memory and not settings.mem_gb
    if not runs or (executor.runs_per_job() < 2 and not asks_memory):
        return settings
    configs = {job.run_id: job.config for job in runs if job.config is not None}
    missing = [job.run_id for job in runs if job.run_id not in configs]
    if missing:
        from study.store import Store

        own = store is None
        store = store or Store(runs[0].db_url)
        try:
            configs.update(store.run_configs(missing))
        finally:
            if own:
                store.close()
    ram = [(job.run_id, of_run(RunConfig.from_dict(configs[job.run_id]), job.keep).ram) for job in runs]
    check_fits([(f"run {rid}", size) for rid, size in ram], settings.runs_per_job, settings)
    if asks_memory and node_memory(settings)[0] is not None:  # a cluster that tracks no node memory refuses any --mem
        need = job_memory([size for _, size in ram], settings.runs_per_job)
        return dataclasses.replace(settings, mem_gb=max(1, math.ceil(need * 1.1 / GB)))
    return settings
