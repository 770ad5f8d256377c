"""What a grid resolves to: its cells, its runs (each a fully resolved :class:`agent.config.RunConfig` and
the id hashed from it) and its probe."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

from agent import augment
from agent.config import RunConfig
from agent.plugins import Plugin
from study.grid.launcher_settings import LauncherSettings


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
    plugins: tuple[Plugin, ...] = ()
    """The user's modules the grid names (``plugins:``), imported; a job imports those its run's config records."""
    waves: tuple[int, ...] | None = None
    """An adaptive study's seed counts per wave (``adaptive: {waves: ...}``, study.launch.adaptive); None: every seed."""

    @property
    def text_hash(self) -> str:
        return text_hash(self.text)


def text_hash(text: str) -> str:
    """The hash a study's grid text is registered with (``studies.grid_hash``)."""
    return hashlib.sha256(text.encode()).hexdigest()


def run_id(config: RunConfig) -> str:
    """A run's identity is its resolved configuration alone (not the study that asks for it): a run two
    studies describe alike is one run, trained once and read by both."""
    return digest({"config": config.to_dict()})[:16]


def digest(value: Any) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def label(params: dict[str, Any]) -> str:
    """A cell's name: its axis values, an augmentation shown by the parameters it sets off their defaults."""
    def short(v: Any) -> str:
        if isinstance(v, dict) and "name" in v:
            defaults = augment.build(v["name"]).spec()
            extra = [f"{k}={w}" for k, w in v.items() if k != "name" and defaults.get(k) != w]
            return v["name"] + (f"({', '.join(extra)})" if extra else "")
        return str(v)

    return ", ".join(f"{k}={short(v)}" for k, v in params.items()) or "base"
