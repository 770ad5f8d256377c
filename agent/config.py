"""Typed configuration of one run. Defaults equal the paper's appendix table "A default set of
hyper-parameters used in DMC evaluation" (table:DMC), which are DrQ-v2's.

Units: ``*_frames`` are environment frames, ``*_steps`` are agent steps; frames = steps x action_repeat.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from agent.errors import ConfigError
from agent.plugin_identity import check_identity

# The bounds of every numeric setting of a run, in one place: each config checks its own fields when built,
# and a grid checks every value where it is written (top level, axes, per task) with the same table.
BOUNDS: dict[str, tuple[float, float]] = {
    "seed": (0, 2**31 - 1),  # every RNG of the run takes it; databases store 32-bit integers
    "train_frames": (1, 10**9),  # environment frames
    "eval_every_frames": (1, 10**9),  # environment frames
    "eval_episodes": (1, 100),  # each evaluation builds its episodes' environments
    "stability_every_updates": (0, 10**9),
    "env.image_size": (16, 512),  # pixels; DrQ-v2's encoder needs 16 or more
    "env.frame_stack": (1, 16),
    "env.action_repeat": (1, 100),
    "agent.replay_capacity": (1, 10**8),  # transitions
    "agent.seed_frames": (0, 10**9),
    "agent.num_expl_steps": (0, 10**9),
    "agent.nstep": (1, 100),
    "agent.batch_size": (1, 65_536),
    "agent.discount": (0, 1),
    "agent.lr": (0, 1),
    "agent.update_every_steps": (1, 10**6),  # agent steps
    "agent.critic_target_tau": (0, 1),
    "agent.feature_dim": (1, 65_536),
    "agent.hidden_dim": (1, 65_536),
    "agent.stddev_clip": (0, 10),
}
"""``field -> (lowest, highest)`` allowed, both included; dotted names for the env and agent sections."""


def bound_problem(field: str, value: Any) -> str | None:
    """Why ``value`` is out of ``field``'s bounds (see :data:`BOUNDS`), or None."""
    if field not in BOUNDS or isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    low, high = BOUNDS[field]
    return None if low <= value <= high else f"must be in [{low}, {high}]; got {value!r}"


def _check_bounds(config: Any, prefix: str) -> None:
    for f in dataclasses.fields(config):
        problem = bound_problem(prefix + f.name, getattr(config, f.name))
        if problem:
            raise ConfigError(f"{prefix}{f.name}: {problem}")


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """How a DMC task becomes a pixel MDP."""

    image_size: int = 84
    """Height and width of each rendered frame, in pixels."""
    frame_stack: int = 3
    """Consecutive frames stacked along channels to form one observation."""
    action_repeat: int = 2
    """Environment frames per agent step (the action is repeated, rewards summed)."""

    def __post_init__(self):
        _check_bounds(self, "env.")


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """DrQ-v2's hyper-parameters (paper table:DMC)."""

    replay_capacity: int = 1_000_000
    """Replay buffer capacity, in transitions (agent steps)."""
    seed_frames: int = 4000
    """Frames of uniform-random actions before the first update."""
    num_expl_steps: int = 2000
    """Agent steps whose actions are uniform in [-1, 1] (DrQ-v2's exploration steps)."""
    nstep: int = 3
    """n of the n-step returns."""
    batch_size: int = 256
    """Mini-batch size of each update."""
    discount: float = 0.99
    """Discount gamma per agent step."""
    lr: float = 1e-4
    """Adam learning rate for encoder, actor and critic."""
    update_every_steps: int = 2
    """Agent update frequency: one update every this many agent steps."""
    critic_target_tau: float = 0.01
    """Soft-update rate of the critic's target network."""
    feature_dim: int = 50
    """Width of the actor's and critic's trunk (LayerNorm + Tanh) output."""
    hidden_dim: int = 1024
    """Width of the hidden layers of the actor and critic MLPs."""
    stddev_clip: float = 0.3
    """Clip of the exploration noise when sampling target and actor-update actions."""
    stddev_schedule: str = "linear(1.0,0.1,500000)"
    """Exploration stddev schedule over agent steps: a constant, or linear(init,final,duration_steps)."""

    def __post_init__(self):
        _check_bounds(self, "agent.")
        stddev_at(self.stddev_schedule, 0)  # validate early, with the field's name in the message


# DrQ-v2's per-task settings (its cfgs/task/*.yaml; the CycAug code sets the same), which the paper keeps
# ("we keep all environment-specific hyperparameters from DrQ-V2 unchanged"). AgentConfig's defaults
# are DrQ-v2's medium tasks (table:DMC). The budgets are the paper's own, not DrQ-v2's per-difficulty ones.
EXPLORATION_BY_DIFFICULTY = {"easy": "linear(1.0,0.1,100000)", "medium": "linear(1.0,0.1,500000)",
                             "hard": "linear(1.0,0.1,2000000)"}
"""Exploration stddev schedule (agent steps) by DrQ-v2's task difficulty."""
EASY_TASKS = frozenset({"cartpole_balance", "cartpole_balance_sparse", "cartpole_swingup", "cup_catch", "finger_spin",
                        "hopper_stand", "pendulum_swingup", "walker_stand", "walker_walk"})
HARD_TASKS = frozenset({"humanoid_stand", "humanoid_walk", "humanoid_run"})
TASK_OVERRIDES: dict[str, dict[str, Any]] = {
    **{t: {"nstep": 1, "batch_size": 512} for t in ("walker_stand", "walker_walk", "walker_run")},
    "quadruped_run": {"replay_capacity": 100_000},
    **{t: {"lr": 8e-5, "feature_dim": 100} for t in HARD_TASKS},
}
"""DrQ-v2's settings of single tasks, beyond the difficulty's schedule."""


def difficulty(task: str) -> str:
    """DrQ-v2's difficulty of a task: easy, hard, or medium (every other task, reach_duplo included)."""
    return "easy" if task in EASY_TASKS else "hard" if task in HARD_TASKS else "medium"


def task_defaults(task: str) -> dict[str, Any]:
    """DrQ-v2's agent settings for ``task`` (AgentConfig fields): its difficulty's exploration schedule and
    the task's own overrides. A grid applies them under whatever it sets itself."""
    return {"stddev_schedule": EXPLORATION_BY_DIFFICULTY[difficulty(task)], **TASK_OVERRIDES.get(task, {})}


@dataclasses.dataclass(frozen=True)
class SpeedConfig:
    """How fast a run computes, never what: not part of :class:`RunConfig`, so not of the run id.

    The defaults are exact (the same maths as DrQ-v2 up to the float reordering that
    ``tests/agent/test_drqv2.py`` bounds). ``amp`` is the one switch that changes floating-point
    results (bf16 matmuls and convolutions); a run records its SpeedConfig with its device info.
    See docs/performance.md for measured effects.
    """

    channels_last: bool = True
    """Run the encoder's convolutions in channels-last (NHWC) memory format (faster on CPU and GPU)."""
    fused_optim: bool = True
    """Adam as one fused (CUDA, CPU) or multi-tensor kernel instead of one loop per parameter."""
    compile: bool = False
    """``torch.compile`` the encoder, actor and critic (first updates are slow while it compiles)."""
    cuda_graphs: bool = False
    """With ``compile`` on CUDA: capture the networks as CUDA graphs (``mode='reduce-overhead'``)."""
    amp: str = "off"
    """Mixed precision of the network forwards: off or bf16 (autocast; changes floating-point results)."""
    replay_on_device: bool = False
    """Keep the replay's frames on the run's device and gather batches there (GPU runs with memory to spare)."""
    reuse_cpu_memory: bool = True
    """On a CPU run (Linux, glibc): keep freed memory for reuse instead of mapping big blocks anew each update (agent.memory): about 1.3x faster updates; the process keeps its peak heap."""
    native_augment: bool = True
    """On CPU, resample the geometric augmentations in C kernels compiled once per machine with its C compiler (agent/augment/native.py; torch's kernels where none works): 2-4x faster, the same values up to float rounding."""

    def __post_init__(self):
        if self.amp not in AMP_MODES:
            raise ConfigError(f"SpeedConfig.amp: unknown mode {self.amp!r}; valid: {', '.join(AMP_MODES)}")


AMP_MODES = ("off", "bf16")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything that determines one run's results. Its hash is the run id."""

    task: str
    """DMC task name, e.g. cartpole_balance, cup_catch, reach_duplo."""
    seed: int
    """Seed of every RNG of the run (environment, networks, replay, augmentation, exploration)."""
    augmentation: dict[str, Any]
    """Fully resolved augmentation spec, e.g. {'name': 'pad_crop', 'pad': 4}."""
    train_frames: int = 1_500_000
    """Training budget, in environment frames."""
    eval_every_frames: int = 10_000
    """Evaluate every this many environment frames (and at frame 0 and at the end)."""
    eval_episodes: int = 10
    """Evaluation episodes, with the mean policy, at each evaluation."""
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    """Pixel-environment settings."""
    agent: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    """Agent hyper-parameters."""
    stability_every_updates: int = 0
    """Log Q variance and Q-target variance every this many updates (0: off)."""
    plugins: tuple[dict[str, Any], ...] = ()
    """The user's plugin modules whose ops the augmentation uses: module, sha256 of its code, version and each op's vocabulary (agent.plugins.identity); none for the built-in ops."""

    def __post_init__(self):
        _check_bounds(self, "")
        if not isinstance(self.plugins, (list, tuple)):
            raise ConfigError(f"plugins: must be a list; got {self.plugins!r}")
        object.__setattr__(self, "plugins", tuple(check_identity(p, f"plugins[{i}]")
                                                  for i, p in enumerate(self.plugins)))

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        if not self.plugins:  # the built-in ops' runs keep the ids they had before plugins existed
            del out["plugins"]
        else:
            out["plugins"] = [dict(p) for p in self.plugins]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunConfig:
        data = dict(data)
        env = EnvConfig(**data.pop("env", {}))
        agent = AgentConfig(**data.pop("agent", {}))
        return cls(env=env, agent=agent, **data)

    @property
    def train_steps(self) -> int:
        """Training budget in agent steps."""
        return self.train_frames // self.env.action_repeat

    @property
    def final_frame(self) -> int:
        """The frame of the run's last evaluation: its budget, in whole agent steps (environment frames)."""
        return self.train_steps * self.env.action_repeat

    def eval_frames(self) -> list[int]:
        """Every frame the run evaluates at (environment frames): 0, each multiple of ``eval_every_frames``
        reached at an agent step, and :attr:`final_frame`. The training loop and the simulator both use it."""
        repeat = self.env.action_repeat
        frames = [f for f in range(0, self.final_frame, self.eval_every_frames) if f % repeat == 0]
        return frames + [self.final_frame] if not frames or frames[-1] != self.final_frame else frames


_LINEAR = re.compile(r"^linear\(\s*([-+\d.eE]+)\s*,\s*([-+\d.eE]+)\s*,\s*([-+\d.eE]+)\s*\)$")


def stddev_at(schedule: str | float, step: int) -> float:
    """Value of a stddev schedule at agent step ``step``: a float, or ``linear(init,final,duration)``."""
    if isinstance(schedule, (int, float)):
        return float(schedule)
    try:
        return float(schedule)
    except ValueError:
        pass
    m = _LINEAR.match(schedule)
    if not m:
        raise ConfigError(f"stddev_schedule: cannot parse {schedule!r}; valid: a number or "
                          "'linear(init,final,duration_steps)'")
    init, final, duration = (float(g) for g in m.groups())
    mix = min(max(step / duration, 0.0), 1.0)
    return (1.0 - mix) * init + mix * final
