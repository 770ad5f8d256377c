"""The axis algebra: the product of independent axes and zipped groups, minus excludes, plus includes; each
axis value checked as the setting it sets; and ``per_task``, axis values that override one task's runs."""

from __future__ import annotations

import itertools
import math
import typing
from typing import Any

from agent import envs
from agent.config import AgentConfig, EnvConfig
from agent.docs import field_docs
from study.grid.augmentations import AUG_PREFIX, checked
from study.grid.model import digest
from study.grid.syntax import Source

MAX_RUNS = 100_000
"""Most runs (and cells) one grid may list (the paper's biggest has 1,260), counted before any is built."""

Factor = tuple[list[str], list[tuple[Any, ...]]]
"""One factor of the product: its axis names (one, or a zipped group's) and its rows of values."""


def axis_names() -> list[str]:
    """Names an axis may have; ``augmentation.<param>`` (e.g. ``augmentation.strength``) sets one
    parameter of the cell's augmentation, whose name comes from ``augmentation.name``, an
    ``augmentation`` axis or the top-level ``augmentation``."""
    names = ["augmentation", "augmentation.<param>", "train_frames", "stability_every_updates"]
    names += [f"agent.{f}" for f in field_docs(AgentConfig)]
    names += [f"env.{f}" for f in field_docs(EnvConfig)]
    return names


def check_name(src: Source, name: Any, key: str) -> None:
    if not isinstance(name, str) or not (name in axis_names() or
                                         (name.startswith(AUG_PREFIX) and len(name) > len(AUG_PREFIX))):
        src.fail(key, f"unknown axis {name!r}; valid: {', '.join(axis_names())}")


def axis_value(src: Source, name: str, value: Any, key: str) -> Any:
    """``value`` of the axis ``name``, written at ``key``, checked as the setting it sets."""
    if name == "augmentation":
        return checked(src, value, key)
    if name.startswith(AUG_PREFIX):
        if name == "augmentation.name" and not isinstance(value, str):
            src.fail(key, f"must be an augmentation name; got {value!r}")
        return value  # validated when the cell's augmentation is built
    if name in ("train_frames", "stability_every_updates"):
        return src.typed(value, int, key, name)
    section, field = name.split(".", 1)
    cls = AgentConfig if section == "agent" else EnvConfig
    return src.typed(value, typing.get_type_hints(cls)[field], key, name)


def _column(src: Source, name: str, values: Any, key: str) -> list[Any]:
    """The list of values of the axis ``name`` written at ``key``, each checked."""
    if not isinstance(values, list) or not values:
        src.fail(key, "must be a non-empty list of values")
    return [axis_value(src, name, v, f"{key}[{i}]") for i, v in enumerate(values)]


def factors(src: Source, axes: Any, zips: Any) -> list[Factor]:
    """Each factor of the product: an axis of ``axes``, or a group of ``zips``."""
    out: list[Factor] = []
    seen: set[str] = set()
    for name, values in src.mapping(axes, "axes", None).items():
        key = f"axes.{name}"
        _claim(src, seen, name, key)
        column = _column(src, name, values, key)
        if len({digest(v) for v in column}) != len(column):
            src.fail(key, "lists the same value twice")
        out.append(([name], [(v,) for v in column]))
    if zips is not None and (not isinstance(zips, list) or not zips):
        src.fail("zip", "must be a non-empty list of groups, each a mapping axis -> list of values")
    for g, group in enumerate(zips or []):
        out.append(_zipped(src, group, f"zip[{g}]", seen))
    return out


def _claim(src: Source, seen: set[str], name: Any, key: str) -> None:
    """``name`` checked as an axis that no other factor varies."""
    check_name(src, name, key)
    if name in seen:
        src.fail(key, f"axis {name!r} is given twice (in axes and zip)")
    seen.add(name)


def _zipped(src: Source, group: Any, key: str, seen: set[str]) -> Factor:
    """The zipped group written at ``key``: its lists, of equal length, taken together."""
    group = src.mapping(group, key, None)
    if len(group) < 2:
        src.fail(key, "a zipped group needs at least two axes (a single axis belongs under axes)")
    columns = []
    for name, values in group.items():
        _claim(src, seen, name, f"{key}.{name}")
        columns.append(_column(src, name, values, f"{key}.{name}"))
    lengths = {n: len(c) for n, c in zip(group, columns, strict=True)}
    if len(set(lengths.values())) != 1:
        src.fail(key, "the lists of a zipped group must have equal lengths; got "
                      + ", ".join(f"{n}: {k}" for n, k in lengths.items()))
    rows = list(zip(*columns, strict=True))
    if len({digest(list(r)) for r in rows}) != len(rows):
        src.fail(key, "lists the same combination twice")
    return list(group), rows


def names_of(factors: list[Factor]) -> list[str]:
    return [n for names, _ in factors for n in names]


def cell_params(src: Source, section: dict[str, Any], factors: list[Factor]) -> tuple[list[dict], list[dict]]:
    """The cells of ``section`` (the grid's top level, or its probe) as axis -> value: the product of
    ``factors`` less its ``exclude``, and its ``include``. No factors but includes: the includes alone."""
    names = names_of(factors)
    included = includes(src, section.get("include"), names)
    product = excluded(src, section.get("exclude"), names, factors) if factors or not included else []
    return product, included


def excluded(src: Source, excludes: Any, names: list[str], factors: list[Factor]) -> list[dict[str, Any]]:
    """The product of ``factors``, less the cells that a rule of ``excludes`` matches."""
    cells = math.prod(len(rows) for _, rows in factors)
    if cells > MAX_RUNS:
        src.fail("axes", f"the axes make {cells:,} cells; a grid holds at most {MAX_RUNS:,} runs")
    combos = [dict(zip(names, [v for part in combo for v in part], strict=True))
              for combo in itertools.product(*(rows for _, rows in factors))]
    if excludes is None:
        return combos
    if not isinstance(excludes, list) or not excludes:
        src.fail("exclude", "must be a non-empty list of mappings axis -> value")
    for i, rule in enumerate(excludes):
        combos = _exclude(src, combos, rule, f"exclude[{i}]", names)
    return combos


def _exclude(src: Source, combos: list[dict[str, Any]], rule: Any, key: str, names: list[str]) -> list[dict]:
    """``combos`` less those the exclude ``rule`` written at ``key`` matches (it must match one)."""
    rule = src.mapping(rule, key, None)
    if not rule:
        src.fail(key, "an empty exclude would drop every cell")
    for name, value in rule.items():
        if name not in names:
            src.fail(f"{key}.{name}", f"not an axis of this grid; axes: {', '.join(names) or '(none)'}")
        rule[name] = axis_value(src, name, value, f"{key}.{name}")
    kept = [c for c in combos if not all(digest(c[n]) == digest(v) for n, v in rule.items())]
    if len(kept) == len(combos):
        src.fail(key, f"matches no cell of the product: {rule!r}")
    return kept


def includes(src: Source, includes: Any, names: list[str]) -> list[dict[str, Any]]:
    """The extra cells of ``includes``, each a mapping axis -> value."""
    if includes is None:
        return []
    if not isinstance(includes, list) or not includes:
        src.fail("include", "must be a non-empty list of cells, each a mapping axis -> value")
    return [_assignments(src, cell, f"include[{i}]", "an included cell needs at least one axis value")
            for i, cell in enumerate(includes)]


def _assignments(src: Source, values: Any, key: str, empty: str, for_task: bool = False) -> dict[str, Any]:
    """The mapping axis -> value written at ``key``, each checked; ``empty``: the message if it is empty.
    ``for_task``: a task's overrides, which may set the augmentation's parameters but not replace it."""
    values = src.mapping(values, key, None)
    if not values:
        src.fail(key, empty)
    out = {}
    for name, value in values.items():
        check_name(src, name, f"{key}.{name}")
        if for_task and name == "augmentation":
            src.fail(f"{key}.{name}", "a task cannot replace the whole augmentation (it is the cell's); "
                                      "override one parameter: augmentation.<param>")
        out[name] = axis_value(src, name, value, f"{key}.{name}")
    return out


def per_task(src: Source, value: Any, tasks: list[str]) -> dict[str, dict[str, Any]]:
    """Task -> the axis values that override the settings of that task's runs."""
    out: dict[str, dict[str, Any]] = {}
    for written, overrides in src.mapping(value, "per_task", None).items():
        key = f"per_task.{written}"
        task = envs.task_table().get(written, written)  # a suite name is its short name's task
        if task not in tasks:
            src.fail(key, f"task {written!r} is not in this grid's tasks; valid: {', '.join(tasks)}")
        if task in out:
            src.fail(key, f"overrides task {task} twice (a short name and the suite's name are one task)")
        out[task] = _assignments(src, overrides, key, "must override at least one setting", for_task=True)
    return out
