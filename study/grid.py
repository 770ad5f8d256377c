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
import math
import re
import typing
from pathlib import Path
from typing import Any

import yaml

from agent import augment, envs
from agent.carla import WEATHERS
from agent.config import AgentConfig, EnvConfig, RunConfig, SpeedConfig, bound_problem, task_defaults
from agent.docs import field_docs
from agent.errors import ConfigError
from study.errors import GridError
from study.names import study_name_problem
from study.settings import EXECUTORS, LauncherSettings
from study.yamlsource import MAX_BYTES, Located, SourceError, load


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
class Probe:
    """The hardness probe: every run's final policy evaluated under each augmentation (a second kind of job)."""

    episodes: int
    """Evaluation episodes per augmentation (and for the clean reference)."""
    augmentations: tuple[dict[str, Any], ...]
    """Fully resolved augmentation specs to evaluate under."""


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
    probe: Probe | None = None
    """Evaluations of each run's final policy under augmentations (hardness probe), if the grid asks."""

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
    "zip": "a list of grouped axes: mappings axis -> list, lists of one group of equal length, taken together",
    "include": "a list of extra cells: mappings axis -> value",
    "exclude": "a list of cell filters: mappings axis -> value; matching cells of the product are dropped",
    "per_task": "a mapping task -> {axis: value} overriding those settings for that task's runs",
    "probe": "evaluate each run's final policy under augmentations: {episodes, axes, zip, include, exclude}",
    "base": "a profile (or a list of them) whose keys this grid extends: a name under profiles/ or a path",
    "launcher": "executor settings (do not change run ids)",
}
PROFILE_DIR = "profiles"
MERGED = ("agent", "env", "eval", "launcher", "per_task")  # sections merged key by key with a base profile
EVAL_KEYS = {"every_frames": "eval_every_frames", "episodes": "eval_episodes"}
REQUIRED = ("study", "tasks", "seeds", "train_frames")
PROBE_KEYS = {"episodes": "evaluation episodes per probe augmentation (integer > 0)",
              "axes": "as the grid's axes, over augmentation.* names", "zip": "as the grid's zip",
              "include": "as the grid's include", "exclude": "as the grid's exclude"}


AUG_PREFIX = "augmentation."
MAX_RUNS = 100_000
"""Most runs (and cells) one grid may list (the paper's biggest has 1,260), counted before any is built."""
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def axis_names() -> list[str]:
    """Names an axis may have; ``augmentation.<param>`` (e.g. ``augmentation.strength``) sets one
    parameter of the cell's augmentation, whose name comes from ``augmentation.name``, an
    ``augmentation`` axis or the top-level ``augmentation``."""
    names = ["augmentation", "augmentation.<param>", "train_frames", "stability_every_updates"]
    names += [f"agent.{f}" for f in field_docs(AgentConfig)]
    names += [f"env.{f}" for f in field_docs(EnvConfig)]
    return names


def load_grid(path: str | Path, overrides: dict[str, Any] | None = None) -> Grid:
    """The grid in ``path``; ``overrides`` replace top-level keys after its profiles are merged (sections
    such as ``eval`` key by key), e.g. ``{"seeds": 2, "eval": {"every_frames": 250000}}`` for a rehearsal
    at fewer seeds and evaluations. Overridden values are validated like the file's."""
    path = Path(path)
    return parse_grid(_read_text(path), str(path), overrides)


def _read_text(path: Path) -> str:
    """A grid or profile file's text: a regular file of at most MAX_BYTES, in UTF-8."""
    try:
        if not path.is_file():
            raise GridError(str(path), None, "file", "not a regular file" if path.exists() else "no such file")
        if path.stat().st_size > MAX_BYTES:
            raise GridError(str(path), None, "file", f"larger than {MAX_BYTES:,} bytes: not a grid")
        return path.read_bytes().decode("utf-8")
    except OSError as e:
        raise GridError(str(path), None, "file", f"cannot read: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise GridError(str(path), None, "file", f"not UTF-8 text (byte {e.start}): a grid is a YAML text file") from None


def _parse_yaml(text: str, source: str) -> Located:
    if len(text.encode()) > MAX_BYTES:
        raise GridError(source, None, "file", f"larger than {MAX_BYTES:,} bytes: not a grid")
    try:
        return load(text, source)
    except SourceError as e:
        raise GridError(source, e.line, e.key, str(e)) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise GridError(source, mark.line + 1 if mark else None, "yaml", f"not valid YAML: {e}") from None
    except RecursionError:
        raise GridError(source, None, "yaml", "nested too deeply") from None


def parse_grid(text: str, source: str, overrides: dict[str, Any] | None = None) -> Grid:
    return _Resolver(_parse_yaml(text, source), source).grid(text, overrides)


class _Resolver:
    def __init__(self, doc: Located, source: str):
        self.doc, self.source = doc, source
        self.docs: list[tuple[str, Located]] = [(source, doc)]  # this grid first, then its profiles
        self._built: dict[str, dict[str, Any]] = {}  # augmentation specs resolved so far, by digest

    def where(self, key: str) -> tuple[str, int | None]:
        """The file and line that define ``key``: the grid's own, else the profile's that set it."""
        for source, doc in self.docs:
            if key and key in doc.lines:
                return source, doc.lines[key]
        return self.source, self.doc.line(key)

    def fail(self, key: str, message: str) -> typing.NoReturn:
        source, line = self.where(key)
        raise GridError(source, line, key, message)

    def mapping(self, value: Any, key: str, allowed: dict[str, str] | list[str] | None) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.fail(key, f"must be a mapping; got {type(value).__name__}")
        for k in value:
            if allowed is not None and k not in allowed:
                name = f"{key}.{k}" if key else str(k)
                self.fail(name, f"unknown key {k!r}; valid: {', '.join(sorted(allowed))}")
        return value

    # -- the file and its base profiles -------------------------------------------------------------
    def merged_top(self) -> dict[str, Any]:
        top = dict(self.mapping(self.doc.data, "", TOP_KEYS))
        if "base" not in top:
            return top
        names = top.pop("base")
        single = isinstance(names, str)
        names = [names] if single else names
        if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
            self.fail("base", f"must be a profile name or a list of them; got {names!r}")
        merged: dict[str, Any] = {}
        for i, name in enumerate(names):
            key = "base" if single else f"base[{i}]"
            profile = self.profile(name, key)
            for k, v in profile.items():
                merged[k] = {**merged[k], **v} if k in MERGED and isinstance(v, dict) and k in merged else v
        for k, v in top.items():
            if k in MERGED and isinstance(v, dict) and isinstance(merged.get(k), dict):
                merged[k] = {**merged[k], **v}
            else:
                merged[k] = v
        return merged

    def profile(self, name: str, key: str) -> dict[str, Any]:
        here = Path(self.source).parent
        path = here / name if name.endswith((".yaml", ".yml")) else here / PROFILE_DIR / f"{name}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in (here / PROFILE_DIR).glob("*.yaml"))
            self.fail(key, f"no profile {name!r} (looked for {path}); valid: {', '.join(known) or '(none)'}")
        text = _read_text(path)
        doc = _parse_yaml(text, str(path))
        self.docs.append((str(path), doc))
        allowed = {k: v for k, v in TOP_KEYS.items() if k not in ("study", "base")}
        if not isinstance(doc.data, dict):
            raise GridError(str(path), 1, "", "a profile must be a mapping of grid keys")
        for k in doc.data:
            if k not in allowed:
                raise GridError(str(path), doc.line(str(k)), str(k),
                                f"unknown key {k!r} in a profile; valid: {', '.join(sorted(allowed))}")
        return doc.data

    # -- the grid -------------------------------------------------------------------------------------
    def grid(self, text: str, overrides: dict[str, Any] | None = None) -> Grid:
        top = self.merged_top()
        for k, v in self.mapping(overrides, "", TOP_KEYS).items():
            top[k] = {**top[k], **v} if k in MERGED and isinstance(v, dict) and isinstance(top.get(k), dict) else v
        for k in REQUIRED:
            if k not in top:
                self.fail(k, f"missing required key; a grid needs: {', '.join(REQUIRED)}")
        name = top["study"]
        problem = study_name_problem(name)
        if problem:
            self.fail("study", problem)
        tasks = self.tasks(top["tasks"])
        seeds = self.seeds(top["seeds"])
        base = self.base_config(top)
        factors = self.factors(top.get("axes"), top.get("zip"))
        names = [n for factor in factors for n in factor[0]]
        included = self.includes(top.get("include"), names)
        product = self.excluded_filter(top.get("exclude"), names, factors) if factors or not included else []
        cell_params = product + included
        if not cell_params:
            self.fail("exclude", "excludes every cell of the grid")
        if all(not p.get("augmentation") and not any(k.startswith(AUG_PREFIX) for k in p) for p in cell_params) \
                and "augmentation" not in base:
            self.fail("axes", "no augmentation: give an 'augmentation' axis or a top-level 'augmentation'")
        if len(cell_params) * len(tasks) * len(seeds) > MAX_RUNS:
            self.fail("seeds", f"{len(cell_params):,} cells x {len(tasks)} tasks x {len(seeds):,} seeds is more "
                               f"than the {MAX_RUNS:,} runs a grid may hold")
        overrides = self.per_task(top.get("per_task"), tasks)
        launcher = self.launcher(top.get("launcher"))
        probe = self.probe(top.get("probe"))
        cells, runs, seen, cell_of_run = [], [], {}, {}
        for i, params in enumerate(cell_params):
            cell = Cell(key=_digest(params)[:12], label=_label(params), params=params)
            if cell.key in seen:
                self.fail("include", f"cell {cell.label} is listed twice (include[{i - len(product)}])")
            seen[cell.key] = cell
            cells.append(cell)
            for task in tasks:
                config_base = self.run_base(base, params, overrides.get(task, {}), task, cell.label)
                for seed in seeds:
                    config = self.run_config(config_base, task, seed, cell.label)
                    rid = run_id(config)
                    if rid in cell_of_run:
                        self.fail("axes", f"cells {cell_of_run[rid]} and {cell.label} resolve to the same run "
                                          f"({task}, seed {seed}); drop one of them")
                    cell_of_run[rid] = cell.label
                    runs.append(RunSpec(run_id=rid, cell_key=cell.key, config=config))
        return Grid(name=name, path=self.source, text=text, description=str(top.get("description", "")),
                    tasks=tuple(tasks), seeds=tuple(seeds), cells=tuple(cells), runs=tuple(runs),
                    launcher=launcher, probe=probe)

    def probe(self, value: Any) -> Probe | None:
        if value is None:
            return None
        value = self.mapping(value, "probe", PROBE_KEYS)
        episodes = value.get("episodes")
        if not _is_int(episodes) or episodes < 1:
            self.fail("probe.episodes", f"must be an integer > 0; got {episodes!r}")
        # The probe's own axes use the grid's grammar; keys get a 'probe.' prefix for the messages.
        sub = _Resolver(Located(value, {k[len("probe."):]: v for k, v in self.doc.lines.items()
                                        if k.startswith("probe.")}), self.source)
        factors = sub.factors(value.get("axes"), value.get("zip"))
        names = [n for factor in factors for n in factor[0]]
        for n in names:
            if not (n == "augmentation" or n.startswith(AUG_PREFIX)):
                self.fail(f"probe.axes.{n}", "a probe varies only the augmentation (augmentation or augmentation.*)")
        included = sub.includes(value.get("include"), names)
        cells = (sub.excluded_filter(value.get("exclude"), names, factors) if factors or not included else [])
        specs, seen = [], set()
        for params in cells + included:
            spec = sub.run_base({}, params, {}, "probe", _label(params))["augmentation"]
            if _digest(spec) in seen:
                self.fail("probe", f"evaluates {_label(params)} twice")
            seen.add(_digest(spec))
            specs.append(spec)
        if not specs:
            self.fail("probe", "evaluates no augmentation: give probe.axes or probe.include")
        return Probe(episodes=episodes, augmentations=tuple(specs))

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
            if value > MAX_RUNS:  # counted before a list of them is made
                self.fail("seeds", f"at most {MAX_RUNS:,} seeds (and runs) in a grid; got {value:,}")
            return list(range(value))
        if isinstance(value, list) and value and all(_is_int(s) and s >= 0 for s in value):
            if len(set(value)) != len(value):
                self.fail("seeds", "lists a seed twice")
            for seed in value:
                problem = bound_problem("seed", seed)
                if problem:
                    self.fail("seeds", f"each seed {problem}")
            return value
        self.fail("seeds", f"must be a count n (seeds 0..n-1) or a non-empty list of integers >= 0; got {value!r}")

    def base_config(self, top: dict[str, Any]) -> dict[str, Any]:
        base: dict[str, Any] = {}
        for key in ("train_frames", "stability_every_updates"):
            if key in top:
                base[key] = self.typed(top[key], int, key, key)
        ev = self.mapping(top.get("eval"), "eval", EVAL_KEYS)
        for k, field in EVAL_KEYS.items():
            if k in ev:
                base[field] = self.typed(ev[k], int, f"eval.{k}", field)
        for section, cls in (("agent", AgentConfig), ("env", EnvConfig)):
            values = self.mapping(top.get(section), section, field_docs(cls))
            hints = typing.get_type_hints(cls)
            base[section] = {k: self.typed(v, hints[k], f"{section}.{k}", f"{section}.{k}")
                             for k, v in values.items()}
            for k in base[section]:
                try:
                    cls(**{k: base[section][k]})
                except ConfigError as e:
                    self.fail(f"{section}.{k}", str(e))
        if "augmentation" in top:
            self.augmentation(top["augmentation"], "augmentation")  # validate where it is written
            base["augmentation"] = top["augmentation"]
        return base

    # -- axes: the product of independent axes and zipped groups, minus excludes, plus includes ------
    def axis_name(self, name: Any, key: str) -> None:
        if not isinstance(name, str) or not (name in axis_names() or
                                             (name.startswith(AUG_PREFIX) and len(name) > len(AUG_PREFIX))):
            self.fail(key, f"unknown axis {name!r}; valid: {', '.join(axis_names())}")

    def values(self, name: str, values: Any, key: str) -> list[Any]:
        if not isinstance(values, list) or not values:
            self.fail(key, "must be a non-empty list of values")
        out = [self.axis_value(name, v, f"{key}[{i}]") for i, v in enumerate(values)]
        if len({_digest(v) for v in out}) != len(out):
            self.fail(key, "lists the same value twice")
        return out

    def factors(self, axes: Any, zips: Any) -> list[tuple[list[str], list[tuple[Any, ...]]]]:
        """Each factor of the product: (axis names, list of value tuples)."""
        factors: list[tuple[list[str], list[tuple[Any, ...]]]] = []
        seen: set[str] = set()

        def claim(name: str, key: str) -> None:
            self.axis_name(name, key)
            if name in seen:
                self.fail(key, f"axis {name!r} is given twice (in axes and zip)")
            seen.add(name)

        for name, values in self.mapping(axes, "axes", None).items():
            claim(name, f"axes.{name}")
            factors.append(([name], [(v,) for v in self.values(name, values, f"axes.{name}")]))
        if zips is not None and (not isinstance(zips, list) or not zips):
            self.fail("zip", "must be a non-empty list of groups, each a mapping axis -> list of values")
        for g, group in enumerate(zips or []):
            key = f"zip[{g}]"
            group = self.mapping(group, key, None)
            if len(group) < 2:
                self.fail(key, "a zipped group needs at least two axes (a single axis belongs under axes)")
            columns = []
            for name, values in group.items():
                claim(name, f"{key}.{name}")
                if not isinstance(values, list) or not values:
                    self.fail(f"{key}.{name}", "must be a non-empty list of values")
                columns.append([self.axis_value(name, v, f"{key}.{name}[{i}]") for i, v in enumerate(values)])
            lengths = {n: len(c) for n, c in zip(group, columns, strict=True)}
            if len(set(lengths.values())) != 1:
                self.fail(key, "the lists of a zipped group must have equal lengths; got "
                               + ", ".join(f"{n}: {k}" for n, k in lengths.items()))
            rows = list(zip(*columns, strict=True))
            if len({_digest(list(r)) for r in rows}) != len(rows):
                self.fail(key, "lists the same combination twice")
            factors.append((list(group), rows))
        return factors

    def excluded_filter(self, excludes: Any, names: list[str], factors) -> list[dict[str, Any]]:
        cells = math.prod(len(rows) for _, rows in factors)
        if cells > MAX_RUNS:
            self.fail("axes", f"the axes make {cells:,} cells; a grid holds at most {MAX_RUNS:,} runs")
        combos = [dict(zip(names, [v for part in combo for v in part], strict=True))
                  for combo in itertools.product(*(rows for _, rows in factors))]
        if excludes is None:
            return combos
        if not isinstance(excludes, list) or not excludes:
            self.fail("exclude", "must be a non-empty list of mappings axis -> value")
        for i, rule in enumerate(excludes):
            key = f"exclude[{i}]"
            rule = self.mapping(rule, key, None)
            if not rule:
                self.fail(key, "an empty exclude would drop every cell")
            for name, value in rule.items():
                if name not in names:
                    self.fail(f"{key}.{name}", f"not an axis of this grid; axes: {', '.join(names) or '(none)'}")
                rule[name] = self.axis_value(name, value, f"{key}.{name}")
            kept = [c for c in combos if not all(_digest(c[n]) == _digest(v) for n, v in rule.items())]
            if len(kept) == len(combos):
                self.fail(key, f"matches no cell of the product: {rule!r}")
            combos = kept
        return combos

    def includes(self, includes: Any, names: list[str]) -> list[dict[str, Any]]:
        if includes is None:
            return []
        if not isinstance(includes, list) or not includes:
            self.fail("include", "must be a non-empty list of cells, each a mapping axis -> value")
        cells = []
        for i, cell in enumerate(includes):
            key = f"include[{i}]"
            cell = self.mapping(cell, key, None)
            if not cell:
                self.fail(key, "an included cell needs at least one axis value")
            out = {}
            for name, value in cell.items():
                self.axis_name(name, f"{key}.{name}")
                out[name] = self.axis_value(name, value, f"{key}.{name}")
            cells.append(out)
        return cells

    def axis_value(self, name: str, value: Any, key: str) -> Any:
        if name == "augmentation":
            return self.augmentation(value, key)
        if name.startswith(AUG_PREFIX):
            if name == "augmentation.name" and not isinstance(value, str):
                self.fail(key, f"must be an augmentation name; got {value!r}")
            return value  # validated when the cell's augmentation is built
        if name in ("train_frames", "stability_every_updates"):
            return self.typed(value, int, key, name)
        section, field = name.split(".", 1)
        cls = AgentConfig if section == "agent" else EnvConfig
        return self.typed(value, typing.get_type_hints(cls)[field], key, name)

    def per_task(self, value: Any, tasks: list[str]) -> dict[str, dict[str, Any]]:
        value = self.mapping(value, "per_task", None)
        out: dict[str, dict[str, Any]] = {}
        for task, overrides in value.items():
            key = f"per_task.{task}"
            if task not in tasks:
                self.fail(key, f"task {task!r} is not in this grid's tasks; valid: {', '.join(tasks)}")
            overrides = self.mapping(overrides, key, None)
            if not overrides:
                self.fail(key, "must override at least one setting")
            out[task] = {}
            for name, v in overrides.items():
                self.axis_name(name, f"{key}.{name}")
                if name == "augmentation":
                    self.fail(f"{key}.{name}", "a task cannot replace the whole augmentation (it is the cell's); "
                                               "override one parameter: augmentation.<param>")
                out[task][name] = self.axis_value(name, v, f"{key}.{name}")
        return out

    def augmentation(self, spec: Any, key: str) -> dict[str, Any]:
        try:
            return augment.build(spec, where=key).spec()
        except ConfigError as e:
            # build() names the key path first; keep it as the key and add the file and line.
            where, message = key, str(e)
            if message.startswith(key):
                where, _, message = message.partition(": ")
                where, _, op = where.partition(" (")  # "key (op_name)" -> key, and the op into the message
                message = f"{op[:-1]}: {message}" if op else message
            source, line = self.where(key)
            raise GridError(source, line, where, message) from None

    def typed(self, value: Any, kind: Any, key: str, field: str | None = None) -> Any:
        """``value`` checked as ``kind`` and, for a run setting ``field``, against its bounds
        (``agent.config.BOUNDS``). A float may be written as YAML 1.1 reads ``1e-4``: a string."""
        if kind is float and isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
            value = float(value)
        ok = {int: _is_int(value), float: _is_int(value) or isinstance(value, float),
              str: isinstance(value, str), bool: isinstance(value, bool)}.get(kind, True)
        if not ok:
            self.fail(key, f"must be {getattr(kind, '__name__', kind)}; got {value!r}")
        if kind is float:
            value = float(value)
        if kind in (int, float) and value < 0:
            self.fail(key, f"must be >= 0; got {value!r}")
        problem = bound_problem(field, value) if field else None
        if problem:
            self.fail(key, problem)
        return value

    def launcher(self, value: Any) -> LauncherSettings:
        values = self.mapping(value, "launcher", field_docs(LauncherSettings))
        hints = typing.get_type_hints(LauncherSettings)
        values = {k: self.typed(v, hints[k], f"launcher.{k}") for k, v in values.items()}
        if values.get("executor", "local") not in EXECUTORS:
            self.fail("launcher.executor", f"unknown executor {values['executor']!r}; valid: {', '.join(EXECUTORS)}")
        for k in ("max_parallel", "timeout_min", "array_parallelism", "runs_per_job"):
            if values.get(k, 1) < 1:
                self.fail(f"launcher.{k}", f"must be >= 1; got {values[k]}")
        if "speed" in values:
            values["speed"] = self.speed(values["speed"])
        sbatch = values.get("sbatch", {})
        if not isinstance(sbatch, dict) or not all(isinstance(k, str) and isinstance(v, (str, int, float, bool))
                                                   for k, v in sbatch.items()):
            self.fail("launcher.sbatch", f"must be a mapping option -> value (e.g. account: rl); got {sbatch!r}")
        return LauncherSettings(**values)

    def speed(self, value: Any) -> dict[str, Any]:
        values = self.mapping(value, "launcher.speed", field_docs(SpeedConfig))
        hints = typing.get_type_hints(SpeedConfig)
        values = {k: self.typed(v, hints[k], f"launcher.speed.{k}") for k, v in values.items()}
        try:
            SpeedConfig(**values)
        except ConfigError as e:
            self.fail("launcher.speed", str(e))
        return values

    # -- one run --------------------------------------------------------------------------------------
    def run_base(self, base: dict[str, Any], params: dict[str, Any], overrides: dict[str, Any], task: str,
                 label: str) -> dict[str, Any]:
        """The run's settings: DrQ-v2's settings for the task, then base, the cell's axis values and the task's
        overrides (``per_task``), each over the one before."""
        data = json.loads(json.dumps(base))  # deep copy
        if task in envs.task_names() and task not in WEATHERS:  # (the probe's sub-grid: augmentations only)
            data["agent"] = {**task_defaults(task), **data.get("agent", {})}  # DrQ-v2's, for DMC tasks only
        aug = data.pop("augmentation", None)
        aug = {"name": aug} if isinstance(aug, str) else dict(aug or {})
        aug_params: dict[str, Any] = {}
        for name, value in params.items():
            if name == "augmentation":
                aug = dict(value)
            elif name.startswith(AUG_PREFIX):
                aug_params[name[len(AUG_PREFIX):]] = value
            elif "." in name:
                section, field = name.split(".", 1)
                data.setdefault(section, {})[field] = value
            else:
                data[name] = value
        if "name" in aug_params and aug_params["name"] != aug.get("name"):
            aug = {}  # another operation: the base's parameters belonged to the old one
        aug.update(aug_params)
        for name, value in overrides.items():
            if name.startswith(AUG_PREFIX):
                field = name[len(AUG_PREFIX):]
                if _has_param(aug.get("name"), field):
                    aug[field] = value  # only cells whose operation has this parameter (documented)
            elif "." in name:
                section, field = name.split(".", 1)
                data.setdefault(section, {})[field] = value
            else:
                data[name] = value
        if not aug:
            self.fail("axes", f"cell {label}: no augmentation name; give augmentation.name or augmentation")
        key = "axes" if params else "augmentation"
        digest = _digest(aug)
        if digest not in self._built:
            try:
                self._built[digest] = augment.build(aug, where=f"cell {label} ({task})").spec()
            except ConfigError as e:
                self.fail(key, str(e))
        data["augmentation"] = self._built[digest]
        return data

    def run_config(self, data: dict[str, Any], task: str, seed: int, label: str) -> RunConfig:
        try:
            return RunConfig.from_dict({"task": task, "seed": seed, **data})
        except (ConfigError, TypeError, ValueError) as e:
            self.fail("axes", f"cell {label} ({task}): {e}")


def _has_param(name: Any, field: str) -> bool:
    if not isinstance(name, str) or name not in augment.AUGMENTATIONS:
        return False
    return any(f.name == field for f in dataclasses.fields(augment.AUGMENTATIONS[name]))


def run_id(config: RunConfig) -> str:
    """A run's identity is its resolved configuration alone (not the study that asks for it): a run two
    studies describe alike is one run, trained once and read by both."""
    return _digest({"config": config.to_dict()})[:16]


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
