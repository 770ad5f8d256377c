"""Grids: a YAML file naming a study, its tasks, seeds, budget and axes; the axes' product is the cells.

Every (cell, task, seed) is a run whose id is a hash of the study name and the run's fully resolved
:class:`agent.config.RunConfig`, so registering a grid twice never duplicates a run. Everything is
validated before anything is written; errors name the file, the line, the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import typing
from pathlib import Path
from typing import Any

import yaml

from agent import augment, envs
from agent.config import AgentConfig, EnvConfig, RunConfig
from agent.docs import field_docs
from agent.errors import ConfigError
from study.errors import GridError
from study.yamlsource import Located, load

EXECUTORS = ("debug", "local", "slurm")


@dataclasses.dataclass(frozen=True)
class LauncherSettings:
    """How runs are executed; never part of a run's identity."""

    executor: str = "local"
    """Where runs execute: debug (in this process), local (child processes) or slurm (job arrays)."""
    max_parallel: int = 2
    """Runs executing at once (local executor)."""
    device: str = "auto"
    """Torch device of each run: auto (cuda when available), cpu, cuda or cuda:N."""
    timeout_min: int = 4320
    """Wall-clock limit of one run, in minutes."""


@dataclasses.dataclass(frozen=True)
class Cell:
    key: str
    """Stable hash of ``params``."""
    label: str
    """Human-readable name, e.g. ``augmentation=pad_crop``."""
    params: dict[str, Any]
    """Axis name -> value of this cell (augmentations fully resolved)."""


@dataclasses.dataclass(frozen=True)
class RunSpec:
    run_id: str
    cell_key: str
    config: RunConfig


@dataclasses.dataclass(frozen=True)
class Grid:
    name: str
    path: str
    text: str
    description: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    cells: tuple[Cell, ...]
    runs: tuple[RunSpec, ...]
    launcher: LauncherSettings

    @property
    def text_hash(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()


# Top-level keys of a grid file and what each must be.
TOP_KEYS = {
    "study": "the study's name (letters, digits, '_' and '-')",
    "description": "free text",
    "tasks": "a list of task names",
    "seeds": "a count n (seeds 0..n-1) or a list of integers",
    "train_frames": "training budget in environment frames (integer)",
    "eval": "a mapping with every_frames and episodes",
    "augmentation": "the augmentation when it is not an axis: a name or {name: ..., params}",
    "agent": "overrides of the agent's hyper-parameters",
    "env": "overrides of the pixel environment's settings",
    "stability_every_updates": "log Q variance every this many updates (0: off)",
    "axes": "a mapping axis -> list of values; their product gives the cells",
    "launcher": "executor settings (do not change run ids)",
}
EVAL_KEYS = {"every_frames": "eval_every_frames", "episodes": "eval_episodes"}
REQUIRED = ("study", "tasks", "seeds", "train_frames")


def axis_names() -> list[str]:
    names = ["augmentation", "train_frames", "stability_every_updates"]
    names += [f"agent.{f}" for f in field_docs(AgentConfig)]
    names += [f"env.{f}" for f in field_docs(EnvConfig)]
    return names


def load_grid(path: str | Path) -> Grid:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise GridError(str(path), None, "file", f"cannot read: {e.strerror}") from None
    return parse_grid(text, str(path))


def parse_grid(text: str, source: str) -> Grid:
    try:
        doc = load(text, source)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise GridError(source, mark.line + 1 if mark else None, "yaml", f"not valid YAML: {e}") from None
    return _Resolver(doc, source).grid(text)


class _Resolver:
    def __init__(self, doc: Located, source: str):
        self.doc, self.source = doc, source

    def fail(self, key: str, message: str) -> typing.NoReturn:
        raise GridError(self.source, self.doc.line(key), key, message)

    def mapping(self, value: Any, key: str, allowed: dict[str, str] | list[str]) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.fail(key, f"must be a mapping; got {type(value).__name__}")
        for k in value:
            if k not in allowed:
                name = f"{key}.{k}" if key else str(k)
                self.fail(name, f"unknown key {k!r}; valid: {', '.join(sorted(allowed))}")
        return value

    def grid(self, text: str) -> Grid:
        top = self.mapping(self.doc.data, "", TOP_KEYS)
        for k in REQUIRED:
            if k not in top:
                self.fail(k, f"missing required key; a grid needs: {', '.join(REQUIRED)}")
        name = top["study"]
        if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
            self.fail("study", f"must be a name of letters, digits, '_' and '-'; got {name!r}")
        tasks = self.tasks(top["tasks"])
        seeds = self.seeds(top["seeds"])
        base = self.base_config(top)
        axes = self.axes(top.get("axes"), has_default_aug="augmentation" in top)
        launcher = self.launcher(top.get("launcher"))
        cells, runs = [], []
        for combo in itertools.product(*axes.values()):
            params = dict(zip(axes, combo, strict=True))
            cell = Cell(key=_digest(params)[:12], label=_label(params), params=params)
            cells.append(cell)
            for task in tasks:
                for seed in seeds:
                    config = self.run_config(base, params, task, seed)
                    runs.append(RunSpec(run_id=run_id(name, config), cell_key=cell.key, config=config))
        return Grid(name=name, path=self.source, text=text, description=str(top.get("description", "")),
                    tasks=tuple(tasks), seeds=tuple(seeds), cells=tuple(cells), runs=tuple(runs),
                    launcher=launcher)

    def tasks(self, value: Any) -> list[str]:
        if not isinstance(value, list) or not value:
            self.fail("tasks", "must be a non-empty list of task names")
        valid = envs.task_names()
        for i, task in enumerate(value):
            if task not in valid:
                self.fail(f"tasks[{i}]", f"unknown task {task!r}; valid: {', '.join(valid)}")
        if len(set(value)) != len(value):
            self.fail("tasks", "lists a task twice")
        return value

    def seeds(self, value: Any) -> list[int]:
        if _is_int(value):
            if value < 1:
                self.fail("seeds", f"a seed count must be >= 1; got {value}")
            return list(range(value))
        if isinstance(value, list) and value and all(_is_int(s) and s >= 0 for s in value):
            if len(set(value)) != len(value):
                self.fail("seeds", "lists a seed twice")
            return value
        self.fail("seeds", f"must be a count n (seeds 0..n-1) or a non-empty list of integers >= 0; got {value!r}")

    def base_config(self, top: dict[str, Any]) -> dict[str, Any]:
        base: dict[str, Any] = {}
        for key in ("train_frames", "stability_every_updates"):
            if key in top:
                base[key] = self.typed(top[key], int, key)
        ev = self.mapping(top.get("eval"), "eval", EVAL_KEYS)
        for k, field in EVAL_KEYS.items():
            if k in ev:
                base[field] = self.typed(ev[k], int, f"eval.{k}")
        for section, cls in (("agent", AgentConfig), ("env", EnvConfig)):
            values = self.mapping(top.get(section), section, field_docs(cls))
            hints = typing.get_type_hints(cls)
            base[section] = {k: self.typed(v, hints[k], f"{section}.{k}") for k, v in values.items()}
        if "augmentation" in top:
            base["augmentation"] = self.augmentation(top["augmentation"], "augmentation")
        return base

    def axes(self, value: Any, has_default_aug: bool) -> dict[str, list[Any]]:
        valid = axis_names()
        axes = self.mapping(value, "axes", valid)
        resolved: dict[str, list[Any]] = {}
        for name, values in axes.items():
            key = f"axes.{name}"
            if not isinstance(values, list) or not values:
                self.fail(key, "must be a non-empty list of values")
            if name == "augmentation":
                out = [self.augmentation(v, f"{key}[{i}]") for i, v in enumerate(values)]
            else:
                out = [self.axis_value(name, v, f"{key}[{i}]") for i, v in enumerate(values)]
            if len({_digest(v) for v in out}) != len(out):
                self.fail(key, "lists the same value twice")
            resolved[name] = out
        if "augmentation" not in resolved and not has_default_aug:
            self.fail("axes", "no augmentation: give an 'augmentation' axis or a top-level 'augmentation'")
        return resolved

    def axis_value(self, name: str, value: Any, key: str) -> Any:
        if name in ("train_frames", "stability_every_updates"):
            return self.typed(value, int, key)
        section, field = name.split(".", 1)
        cls = AgentConfig if section == "agent" else EnvConfig
        return self.typed(value, typing.get_type_hints(cls)[field], key)

    def augmentation(self, spec: Any, key: str) -> dict[str, Any]:
        try:
            return augment.build(spec, where=key).spec()
        except ConfigError as e:
            # build() names the key path first; keep it as the key and add the file and line.
            where, message = key, str(e)
            if message.startswith(key):
                where, _, message = message.partition(": ")
            raise GridError(self.source, self.doc.line(key), where, message) from None

    def typed(self, value: Any, kind: Any, key: str) -> Any:
        ok = {int: _is_int(value), float: _is_int(value) or isinstance(value, float),
              str: isinstance(value, str), bool: isinstance(value, bool)}.get(kind, True)
        if not ok:
            self.fail(key, f"must be {getattr(kind, '__name__', kind)}; got {value!r}")
        if kind is float:
            value = float(value)
        if kind in (int, float) and value < 0:
            self.fail(key, f"must be >= 0; got {value!r}")
        return value

    def launcher(self, value: Any) -> LauncherSettings:
        values = self.mapping(value, "launcher", field_docs(LauncherSettings))
        hints = typing.get_type_hints(LauncherSettings)
        values = {k: self.typed(v, hints[k], f"launcher.{k}") for k, v in values.items()}
        if values.get("executor", "local") not in EXECUTORS:
            self.fail("launcher.executor", f"unknown executor {values['executor']!r}; valid: {', '.join(EXECUTORS)}")
        return LauncherSettings(**values)

    def run_config(self, base: dict[str, Any], params: dict[str, Any], task: str, seed: int) -> RunConfig:
        data = json.loads(json.dumps(base))  # deep copy
        for name, value in params.items():
            if "." in name:
                section, field = name.split(".", 1)
                data.setdefault(section, {})[field] = value
            else:
                data[name] = value
        try:
            return RunConfig.from_dict({"task": task, "seed": seed, **data})
        except (ConfigError, TypeError, ValueError) as e:
            self.fail("axes" if params else "agent", str(e))


def run_id(study: str, config: RunConfig) -> str:
    return _digest({"study": study, "config": config.to_dict()})[:16]


def _digest(value: Any) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _label(params: dict[str, Any]) -> str:
    def short(v: Any) -> str:
        if isinstance(v, dict) and "name" in v:
            defaults = augment.build(v["name"]).spec()
            extra = [f"{k}={w}" for k, w in v.items() if k != "name" and defaults.get(k) != w]
            return v["name"] + (f"({', '.join(extra)})" if extra else "")
        return str(v)

    return ", ".join(f"{k}={short(v)}" for k, v in params.items()) or "base"
