"""The grid's settings: its tasks and seeds, the run settings every cell starts from, the launcher's
(``launcher:``, with its ``speed`` sub-section) and the hardness probe (``probe:``)."""

from __future__ import annotations

import typing
from collections.abc import Sequence
from typing import Any

from agent import envs
from agent.config import AgentConfig, EnvConfig, SpeedConfig, bound_problem
from agent.docs import field_docs
from agent.errors import ConfigError
from study.errors import LauncherSettingError
from study.grid import axes
from study.grid.augmentations import Specs, checked, is_augmentation, of_cell
from study.grid.axes import MAX_RUNS
from study.grid.launcher_settings import LauncherSettings
from study.grid.model import Probe, digest, label
from study.grid.syntax import Source, is_int

EVAL_KEYS = {"every_frames": "eval_every_frames", "episodes": "eval_episodes"}
PROBE_KEYS = {"episodes": "evaluation episodes per probe augmentation (integer > 0)",
              "axes": "as the grid's axes, over augmentation.* names", "zip": "as the grid's zip",
              "include": "as the grid's include", "exclude": "as the grid's exclude"}


def tasks(src: Source, value: Any) -> list[str]:
    if not isinstance(value, list) or not value:
        src.fail("tasks", "must be a non-empty list of task names")
    table = envs.task_table()  # short names and the suite's: a run holds the short one
    for i, task in enumerate(value):
        if not isinstance(task, str) or task not in table:
            src.fail(f"tasks[{i}]", f"unknown task {task!r}; valid: {', '.join(envs.task_names())} "
                                    "(or the suite's name, e.g. ball_in_cup_catch)")
    value = [table[task] for task in value]
    if len(set(value)) != len(value):
        src.fail("tasks", "lists a task twice (a short name and the suite's name are one task)")
    return value


def seeds(src: Source, value: Any) -> list[int]:
    """A count n (seeds 0..n-1) or a list of distinct seeds."""
    if is_int(value):
        if value < 1:
            src.fail("seeds", f"a seed count must be >= 1; got {value}")
        if value > MAX_RUNS:  # counted before a list of them is made
            src.fail("seeds", f"at most {MAX_RUNS:,} seeds (and runs) in a grid; got {value:,}")
        return list(range(value))
    if isinstance(value, list) and value and all(is_int(s) and s >= 0 for s in value):
        if len(set(value)) != len(value):
            src.fail("seeds", "lists a seed twice")
        for seed in value:
            problem = bound_problem("seed", seed)
            if problem:
                src.fail("seeds", f"each seed {problem}")
        return value
    src.fail("seeds", f"must be a count n (seeds 0..n-1) or a non-empty list of integers >= 0; got {value!r}")


def run_settings(src: Source, top: dict[str, Any]) -> dict[str, Any]:
    """The settings every run of the grid starts from (a RunConfig's, as a dict): its top-level budget,
    ``eval``, ``agent``, ``env`` and ``augmentation``, each checked where it is written."""
    base: dict[str, Any] = {}
    for key in ("train_frames", "stability_every_updates"):
        if key in top:
            base[key] = src.typed(top[key], int, key, key)
    ev = src.mapping(top.get("eval"), "eval", EVAL_KEYS)
    for k, field in EVAL_KEYS.items():
        if k in ev:
            base[field] = src.typed(ev[k], int, f"eval.{k}", field)
    base["agent"] = _section(src, top.get("agent"), "agent", AgentConfig)
    base["env"] = _section(src, top.get("env"), "env", EnvConfig)
    if "augmentation" in top:
        checked(src, top["augmentation"], "augmentation")  # validate where it is written
        base["augmentation"] = top["augmentation"]
    return base


def _section(src: Source, value: Any, section: str, cls: type) -> dict[str, Any]:
    """The ``agent`` or ``env`` section: each setting of ``cls`` checked for its type, bounds and rules."""
    values = src.mapping(value, section, field_docs(cls))
    hints = typing.get_type_hints(cls)
    out = {k: src.typed(v, hints[k], f"{section}.{k}", f"{section}.{k}") for k, v in values.items()}
    for k in out:
        try:
            cls(**{k: out[k]})
        except ConfigError as e:
            src.fail(f"{section}.{k}", str(e))
    return out


def launcher(src: Source, value: Any) -> LauncherSettings:
    """The ``launcher:`` section: each value's type checked here (with its line), its rules by
    :class:`LauncherSettings` itself."""
    values = src.mapping(value, "launcher", field_docs(LauncherSettings))
    hints = typing.get_type_hints(LauncherSettings)
    values = {k: src.typed(v, hints[k], f"launcher.{k}") for k, v in values.items()}
    if "speed" in values:
        values["speed"] = speed(src, values["speed"])
    try:
        return LauncherSettings(**values)
    except LauncherSettingError as e:
        src.fail(f"launcher.{e.field}", e.message)


def speed(src: Source, value: Any) -> dict[str, Any]:
    values = src.mapping(value, "launcher.speed", field_docs(SpeedConfig))
    hints = typing.get_type_hints(SpeedConfig)
    values = {k: src.typed(v, hints[k], f"launcher.speed.{k}") for k, v in values.items()}
    try:
        SpeedConfig(**values)
    except ConfigError as e:
        src.fail("launcher.speed", str(e))
    return values


def check_waves(waves: Sequence[int], seeds: int) -> str | None:
    """What is wrong with ``waves`` for a grid of ``seeds`` seeds, or None."""
    if not waves or not all(isinstance(w, int) and not isinstance(w, bool) for w in waves):
        return f"must be a non-empty list of seed counts; got {list(waves)!r}"
    if waves[0] < 2:
        return f"the first wave needs at least 2 seeds (an interval needs 2 runs per task); got {waves[0]}"
    if any(b <= a for a, b in zip(waves, waves[1:], strict=False)):
        return f"must increase; got {list(waves)}"
    if waves[-1] != seeds:
        return f"the last wave must be the grid's seed count ({seeds}); got {waves[-1]}"
    return None


def adaptive(src: Source, value: Any, seeds: list[int]) -> tuple[int, ...] | None:
    """The ``adaptive:`` section: its ``waves``, seed counts that increase up to the grid's (study.launch.adaptive)."""

    if value is None:
        return None
    waves = src.mapping(value, "adaptive", {"waves": "seed counts after which the claims are looked at"}).get("waves")
    if not isinstance(waves, list):
        src.fail("adaptive.waves", f"must be a list of seed counts, e.g. [3, 5, {len(seeds)}]; got {waves!r}")
    problem = check_waves(waves, len(seeds))
    if problem:
        src.fail("adaptive.waves", problem)
    return tuple(waves)


def probe(src: Source, value: Any) -> Probe | None:
    """The ``probe:`` section: its episodes, and its augmentations in the grid's own axis grammar."""
    if value is None:
        return None
    value = src.mapping(value, "probe", PROBE_KEYS)
    episodes = value.get("episodes")
    if not is_int(episodes) or episodes < 1:
        src.fail("probe.episodes", f"must be an integer > 0; got {episodes!r}")
    return Probe(episodes=episodes, augmentations=tuple(_probe_augmentations(src, value)))


def _probe_augmentations(src: Source, value: dict[str, Any]) -> list[dict[str, Any]]:
    """The probe's cells, each fully resolved augmentation once. Its keys are looked up under ``probe.``."""
    sub = src.within("probe", value)
    factors = axes.factors(sub, value.get("axes"), value.get("zip"))
    for n in axes.names_of(factors):
        if not is_augmentation(n):
            src.fail(f"probe.axes.{n}", "a probe varies only the augmentation (augmentation or augmentation.*)")
    product, included = axes.cell_params(sub, value, factors)
    specs, seen, built = [], set(), Specs(sub)
    for params in product + included:
        spec = built.build(of_cell(None, params, {}), label(params), "probe", "axes" if params else "augmentation")
        if digest(spec) in seen:
            src.fail("probe", f"evaluates {label(params)} twice")
        seen.add(digest(spec))
        specs.append(spec)
    if not specs:
        src.fail("probe", "evaluates no augmentation: give probe.axes or probe.include")
    return specs
