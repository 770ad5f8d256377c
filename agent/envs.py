"""DeepMind Control tasks as pixel MDPs, exactly as DrQ-v2 builds them.

84x84 RGB frames (camera 2 for quadruped, 0 otherwise), actions scaled to [-1, 1], each action
repeated ``action_repeat`` frames with rewards summed, and the last ``frame_stack`` frames stacked
along channels (the first frame of an episode repeated to fill the stack).
"""

from __future__ import annotations

import contextlib
import functools
from collections import deque
from collections.abc import Iterator, Sequence

import numpy as np

from agent import rendering
from agent.config import EnvConfig
from agent.errors import UnknownKeyError
from agent.timestep import TimeStep

# Short names DrQ-v2 uses for suite domains; `cup_catch` is ball_in_cup's catch task.
_DOMAIN_ALIASES = {"ball_in_cup": "cup"}
# Tasks from dm_control's manipulation suite, loaded as DrQ-v2 does: name -> (env name, pixel key).
_MANIPULATION = {"reach_duplo": ("reach_duplo_vision", "front_close")}


@functools.cache
def _suite_tasks() -> dict[str, tuple[str, str]]:
    rendering.configure()
    from dm_control import suite

    return {f"{_DOMAIN_ALIASES.get(d, d)}_{t}": (d, t) for d, t in suite.ALL_TASKS}


@functools.cache
def task_table() -> dict[str, str]:
    """The one task vocabulary: every name a grid or command accepts -> the task's short name.

    Short names are the paper's and DrQ-v2's (``cup_catch``, ``reach_duplo``, ``walker_run``): what a run's
    config holds, what its id hashes and what every listing prints. The suite's own names resolve to them
    (``ball_in_cup_catch`` -> ``cup_catch``, the manipulation suite's ``reach_duplo_vision`` -> ``reach_duplo``);
    CARLA's weathers (agent.carla) are their own short names.
    """
    from agent.carla import WEATHERS  # here: agent.carla builds on this module

    table = {w: w for w in WEATHERS}
    for short, (domain, name) in _suite_tasks().items():
        table[f"{domain}_{name}"] = table[short] = short
    for short, (env_name, _) in _MANIPULATION.items():
        table[env_name] = table[short] = short
    return table


def task_names() -> list[str]:
    """Every task's short name (what :func:`make` runs and listings print): DMC's, and CARLA's weathers."""
    return sorted(set(task_table().values()))


def short_name(task: object) -> str:
    """``task`` (a short name or the suite's name) as its short name; an UnknownKeyError listing the short names
    otherwise."""
    table = task_table()
    if not isinstance(task, str) or task not in table:
        raise UnknownKeyError("task", task, task_names())
    return table[task]


def suite_task(task: str) -> tuple[str, str]:
    """``(domain, task)`` of a DMC suite task named by its short or suite name."""
    short = short_name(task)
    if short not in _suite_tasks():
        raise UnknownKeyError("DMC suite task", task, _suite_tasks())
    return _suite_tasks()[short]


class PixelEnv:
    """A DMC task seen through pixels; ``step`` takes actions in [-1, 1]."""

    views = 1
    """Square camera views side by side in a frame (agent.carla's have 3, sharing one augmentation draw per sample)."""
    lockstep_evaluation = True
    """Evaluation steps one environment per episode in lockstep (False: episodes one after another on one)."""

    def __init__(self, task: str, seed: int, config: EnvConfig = EnvConfig()):
        task = short_name(task)
        self.task, self.config = task, config
        if task in _MANIPULATION:
            rendering.configure()
            from dm_control import manipulation

            name, self._pixel_key = _MANIPULATION[task]
            self._env = manipulation.load(name, seed=seed)
            self._camera = None
        else:
            from dm_control import suite

            domain, name = _suite_tasks()[task]
            self._env = suite.load(domain, name, task_kwargs={"random": seed}, visualize_reward=False)
            self._pixel_key = None
            self._camera = 2 if domain == "quadruped" else 0
        spec = self._env.action_spec()
        self._low = spec.minimum.astype(np.float32)
        self._high = spec.maximum.astype(np.float32)
        self.action_shape: tuple[int, ...] = tuple(spec.shape)
        size = config.image_size
        self.frame_shape = (3, size, size)
        self.observation_shape = (3 * config.frame_stack, size, size)
        self._frames: deque[np.ndarray] = deque(maxlen=config.frame_stack)

    # -- the task's RNG (numpy RandomState), for exact checkpoint/resume -----------------------------
    def _random(self) -> np.random.RandomState:
        composer_state = getattr(self._env, "random_state", None)  # manipulation (composer) tasks
        return composer_state if composer_state is not None else self._env.task.random

    def random_state(self) -> tuple:
        """The task RNG's state now (``np.random.RandomState.get_state()``)."""
        return self._random().get_state()

    def set_random_state(self, state: tuple) -> None:
        self._random().set_state(state)

    def reset(self) -> TimeStep:
        # Remembered so that a checkpoint taken during this episode can replay its reset exactly.
        self.episode_random_state = self.random_state()
        ts = self._env.reset()
        frame = self._render(ts)
        self._frames.clear()
        self._frames.extend([frame] * self.config.frame_stack)
        return TimeStep(frame, self._stack(), 0.0, 1.0, first=True, last=False)

    def step(self, action: np.ndarray) -> TimeStep:
        action = np.asarray(action, dtype=np.float32)
        scaled = self._low + (action + 1.0) * 0.5 * (self._high - self._low)
        reward, discount = 0.0, 1.0
        for _ in range(self.config.action_repeat):
            ts = self._env.step(scaled)
            reward += (ts.reward or 0.0) * discount
            discount *= ts.discount if ts.discount is not None else 1.0
            if ts.last():
                break
        frame = self._render(ts)
        self._frames.append(frame)
        return TimeStep(frame, self._stack(), float(reward), float(discount), first=False, last=ts.last())

    def _render(self, ts) -> np.ndarray:
        size = self.config.image_size
        if self._pixel_key is not None:
            pixels = np.asarray(ts.observation[self._pixel_key])
            pixels = pixels.reshape(pixels.shape[-3:])
        else:
            pixels = self._env.physics.render(height=size, width=size, camera_id=self._camera)
        return np.ascontiguousarray(pixels.transpose(2, 0, 1))

    def _stack(self) -> np.ndarray:
        return np.concatenate(list(self._frames), axis=0)

    def close(self) -> None:
        """Free the MuJoCo data and GL contexts now: the suite's environments leave them to the garbage
        collector, which may reach them at any moment (a composer environment frees its own)."""
        self._env.close()
        if self._pixel_key is None:
            self._env.physics.free()


@functools.cache
def shapes(task: str, config: EnvConfig = EnvConfig()) -> tuple[tuple[int, int, int], tuple[int, ...]]:
    """``(frame_shape, action_shape)`` of ``task``'s environment without rendering or connecting (a resource plan
    needs them for every task of a grid): the task's physics is loaded for its action spec, CARLA's are fixed."""
    from agent import carla

    size = config.image_size
    if task in carla.WEATHERS:
        return (3, size, carla.VIEWS * size), carla.ACTION_SHAPE
    if task in _MANIPULATION:
        rendering.configure()
        from dm_control import manipulation

        env = manipulation.load(_MANIPULATION[task][0], seed=0)
    else:
        tasks = _suite_tasks()
        if task not in tasks:
            raise UnknownKeyError("task", task, task_names())
        from dm_control import suite

        env = suite.load(*tasks[task], task_kwargs={"random": 0})
    try:
        return (3, size, size), tuple(env.action_spec().shape)
    finally:
        env.close()


def make(task: str, seed: int, config: EnvConfig = EnvConfig(), evaluation: bool = False) -> PixelEnv:
    """The environment of ``task``; ``evaluation``: one for evaluation episodes (CARLA runs them on a server
    of their own)."""
    from agent import carla

    task = short_name(task)
    if task in carla.WEATHERS:
        from agent import carla_world

        return carla_world.connect(task, seed, config, evaluation=evaluation)
    return PixelEnv(task, seed, config)


@contextlib.contextmanager
def closing_all(environments: Sequence[PixelEnv]) -> Iterator[Sequence[PixelEnv]]:
    """Close every one of ``environments`` on leaving the block, however it is left.

    Why not leave it to the collector: it frees a GL context at whatever moment it reaches the
    physics' reference cycle, possibly while another environment's context is current, and EGL
    drivers are not all safe against that.
    """
    try:
        yield environments
    finally:
        for env in environments:
            env.close()
