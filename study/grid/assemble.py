"""The grid put together: its keys resolved (profiles, overrides), its cells checked, and every (cell, task,
seed) made a run whose id is its resolved configuration's hash."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from agent import envs
from agent.carla import WEATHERS
from agent.config import RunConfig, task_defaults
from agent.errors import ConfigError
from agent.plugins import Plugin
from study.grid import axes, plugins, settings
from study.grid import overrides as cli_overrides
from study.grid.augmentations import Specs, is_augmentation, of_cell
from study.grid.axes import MAX_RUNS
from study.grid.model import Cell, Grid, RunSpec, digest, label, run_id
from study.grid.profiles import top_keys
from study.grid.syntax import TOP_KEYS, Source
from study.names import study_name_problem

REQUIRED = ("study", "tasks", "seeds", "train_frames")


def grid(src: Source, text: str, overrides: dict[str, Any] | None = None, assignments: Sequence[str] = (),
         import_plugins: bool = True) -> Grid:
    """The grid ``src`` holds (``text``, its file's text), with ``overrides`` over its top-level keys, then the
    command-line ``assignments`` (:mod:`study.grid.overrides`); ``import_plugins=False``: one that names
    plugins is refused without importing them."""
    top = _top(src, overrides, assignments)
    if top.get("plugins") is not None and not import_plugins:
        src.fail("plugins", "a grid read back from a database imports no plugin (importing one runs its code): "
                            "launch it from its file, study launch GRID")
    for k in REQUIRED:
        if k not in top:
            src.fail(k, f"missing required key; a grid needs: {', '.join(REQUIRED)}")
    problem = study_name_problem(top["study"])
    if problem:
        src.fail("study", problem)
    loaded = plugins.plugins(src, top.get("plugins"))  # before any augmentation is checked: they register ops
    tasks = settings.tasks(src, top["tasks"])
    seeds = settings.seeds(src, top["seeds"])
    base = settings.run_settings(src, top)
    product, included = axes.cell_params(src, top, axes.factors(src, top.get("axes"), top.get("zip")))
    _check_cells(src, product + included, "augmentation" in base, tasks, seeds)
    runs = _Runs(src, base, axes.per_task(src, top.get("per_task"), tasks), loaded)
    launcher = settings.launcher(src, top.get("launcher"))
    probe = settings.probe(src, top.get("probe"))
    waves = settings.adaptive(src, top.get("adaptive"), seeds)
    if probe is not None and launcher.keep == "nothing":
        src.fail("launcher.keep", "nothing deletes the policy files that this grid's probe: evaluates; "
                                  "valid here: auto, policy, resume")
    for i, params in enumerate(product + included):
        runs.add(params, tasks, seeds, f"include[{i - len(product)}]")
    return Grid(name=top["study"], path=src.source, text=text, description=str(top.get("description", "")),
                tasks=tuple(tasks), seeds=tuple(seeds), cells=tuple(runs.cells), runs=tuple(runs.runs),
                launcher=launcher, probe=probe, plugins=loaded, waves=waves)


def keep_setting(src: Source, overrides: dict[str, Any] | None = None, assignments: Sequence[str] = ()
                 ) -> tuple[str, bool]:
    """The grid's ``launcher.keep`` and whether it probes, read from its launcher and probe keys alone: its cells
    are not built, so the ops of its plugins need not be registered and no plugin is imported."""
    top = _top(src, overrides, assignments)
    return settings.launcher(src, top.get("launcher")).keep, top.get("probe") is not None


def _top(src: Source, overrides: dict[str, Any] | None, assignments: Sequence[str]) -> dict[str, Any]:
    """The grid's top-level keys, its profiles merged, then ``overrides`` and the command-line ``assignments``."""
    top = top_keys(src, overrides)
    return cli_overrides.apply(top, assignments, list(TOP_KEYS)) if assignments else top


def _check_cells(src: Source, cells: list[dict[str, Any]], base_augmentation: bool, tasks: list[str],
                 seeds: list[int]) -> None:
    """The grid has cells, an augmentation for each, and no more runs than MAX_RUNS."""
    if not cells:
        src.fail("exclude", "excludes every cell of the grid")
    if not base_augmentation and not any(is_augmentation(name) for params in cells for name in params):
        src.fail("axes", "no augmentation: give an 'augmentation' axis or a top-level 'augmentation'")
    if len(cells) * len(tasks) * len(seeds) > MAX_RUNS:
        src.fail("seeds", f"{len(cells):,} cells x {len(tasks)} tasks x {len(seeds):,} seeds is more "
                          f"than the {MAX_RUNS:,} runs a grid may hold")


class _Runs:
    """The cells and runs of a grid, added a cell at a time; a cell or run given twice is an error."""

    def __init__(self, src: Source, base: dict[str, Any], per_task: dict[str, dict[str, Any]],
                 loaded: tuple[Plugin, ...] = ()):
        self.src, self.base, self.per_task, self.loaded = src, base, per_task, loaded
        self.specs = Specs(src)
        self.cells: list[Cell] = []
        self.runs: list[RunSpec] = []
        self._keys: set[str] = set()
        self._cell_of_run: dict[str, str] = {}  # run id -> the label of the cell that asked for it

    def add(self, params: dict[str, Any], tasks: list[str], seeds: list[int], key: str) -> None:
        """The cell of ``params`` (listed at ``key`` if it is an include) and its runs."""
        cell = Cell(key=digest(params)[:12], label=label(params), params=params)
        if cell.key in self._keys:
            self.src.fail("include", f"cell {cell.label} is listed twice ({key})")
        self._keys.add(cell.key)
        self.cells.append(cell)
        for task in tasks:
            resolved = self.resolve(params, task, cell.label)
            for seed in seeds:
                config = self.config(resolved, task, seed, cell.label)
                rid = run_id(config)
                if rid in self._cell_of_run:
                    self.src.fail("axes", f"cells {self._cell_of_run[rid]} and {cell.label} resolve to the same run "
                                          f"({task}, seed {seed}); drop one of them")
                self._cell_of_run[rid] = cell.label
                self.runs.append(RunSpec(run_id=rid, cell_key=cell.key, config=config))

    def resolve(self, params: dict[str, Any], task: str, label: str) -> dict[str, Any]:
        """The run's settings: DrQ-v2's settings for the task, then the grid's, the cell's axis values and the
        task's overrides (``per_task``), each over the one before."""
        data = json.loads(json.dumps(self.base))  # deep copy
        if task in envs.task_names() and task not in WEATHERS:
            data["agent"] = {**task_defaults(task), **data.get("agent", {})}  # DrQ-v2's, for DMC tasks only
        overrides = self.per_task.get(task, {})
        aug = of_cell(data.pop("augmentation", None), params, overrides)
        for name, value in [*params.items(), *overrides.items()]:
            if is_augmentation(name):
                continue
            if "." in name:
                section, field = name.split(".", 1)
                data.setdefault(section, {})[field] = value
            else:
                data[name] = value
        data["augmentation"] = self.specs.build(aug, label, task, "axes" if params else "augmentation")
        if self.loaded:
            data["plugins"] = plugins.recorded(self.loaded, data["augmentation"])
        return data

    def config(self, resolved: dict[str, Any], task: str, seed: int, label: str) -> RunConfig:
        try:
            config = RunConfig.from_dict({"task": task, "seed": seed, **resolved})
        except (ConfigError, TypeError, ValueError) as e:
            self.src.fail("axes", f"cell {label} ({task}): {e}")
        if config.train_frames <= config.agent.seed_frames:  # no update would happen: a run reported as trained
            self.src.fail("train_frames", f"{config.train_frames:,} is at or below agent.seed_frames "
                                          f"{config.agent.seed_frames:,} (cell {label}, {task}): no update would "
                                          "happen; raise train_frames or lower agent.seed_frames")
        return config
