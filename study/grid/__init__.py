"""Grids: a YAML file naming a study, its tasks, seeds, budget and axes; the axes' product is the cells.

Every (cell, task, seed) is a run whose id is a hash of the run's fully resolved
:class:`agent.config.RunConfig` alone, so registering a grid twice never duplicates a run, and a run two
studies describe alike is one run. Everything is
validated before anything is written; errors name the file, the line, the key and what is allowed.

The package, in the order a grid is read: ``syntax`` (the file, its YAML with each key's line, the checks
that name them), ``profiles`` (``base:`` and merging), ``axes`` (axes, zip, exclude, include, per_task),
``augmentations`` (each cell's augmentation), ``settings`` (tasks, seeds, run settings, launcher, probe),
``assemble`` (the grid and each run's config) and ``model`` (what a grid resolves to).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from study.grid.launcher_settings import EXECUTORS, LauncherSettings

if TYPE_CHECKING:
    from study.grid.model import Grid

__all__ = ["AUG_PREFIX", "EXECUTORS", "MAX_RUNS", "TOP_KEYS", "Cell", "Grid", "LauncherSettings", "Probe",
           "RunSpec", "axis_names", "load_grid", "parse_grid", "run_id"]

_HEAVY = {"AUG_PREFIX": "augmentations", "MAX_RUNS": "axes", "axis_names": "axes", "TOP_KEYS": "syntax",
          "Cell": "model", "Grid": "model", "Probe": "model", "RunSpec": "model", "run_id": "model"}
"""Names imported when first asked for: reading a grid imports the augmentations (torch), which the launcher's
settings, ``study --help`` and ``study status`` do not need."""


def __getattr__(name: str) -> Any:
    if name not in _HEAVY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HEAVY[name]}"), name)


def load_grid(path: str | Path, overrides: dict[str, Any] | None = None, assignments: Sequence[str] = ()) -> Grid:
    """The grid in ``path``; ``overrides`` replace top-level keys after its profiles are merged (sections
    such as ``eval`` key by key), e.g. ``{"seeds": 2, "eval": {"every_frames": 250000}}`` for a rehearsal
    at fewer seeds and evaluations; ``assignments`` are command-line overrides (``KEY=VALUE``:
    :mod:`study.grid.overrides`), recorded in the grid's text. Overridden values are validated like the file's."""
    from study.grid.syntax import read_text

    path = Path(path)
    return parse_grid(read_text(path), str(path), overrides, assignments)


def parse_grid(text: str, source: str, overrides: dict[str, Any] | None = None,
               assignments: Sequence[str] = (), *, import_plugins: bool = True) -> Grid:
    """The grid of ``text`` (read from ``source``) with the overrides its first line records
    (:func:`study.grid.overrides.recorded`), then ``overrides`` and ``assignments``. ``import_plugins=False``
    for a grid's text read back from a database: one that names plugins is refused without importing them
    (importing a plugin runs its code)."""
    from study.grid import assemble
    from study.grid import overrides as cli_overrides

    text = cli_overrides.record(text, assignments)
    src, every = _source(text, source)
    return assemble.grid(src, text, overrides, every, import_plugins)


def registered_keep(text: str, source: str) -> tuple[str, bool]:
    """``(launcher.keep, whether it probes)`` of a grid's text as a database registered it, its recorded overrides
    applied (:func:`parse_grid`), read without building its cells: a grid that names plugins is read all the same,
    and none is imported (a grid read back from a database never imports one)."""
    from study.grid import assemble

    src, every = _source(text, source)
    return assemble.keep_setting(src, None, every)


def _source(text: str, source: str):
    """``(the parsed grid, the overrides its first line records)`` of ``text``, the recorded keys marked as
    overridden (their errors name the override, not a line of the file)."""
    from study.grid import overrides as cli_overrides
    from study.grid.syntax import Source, parse_yaml

    every, _body = cli_overrides.recorded(text, source)
    src = Source(parse_yaml(text, source), source)
    src.overridden = cli_overrides.keys(every)
    return src, every
