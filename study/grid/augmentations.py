"""Augmentations in a grid: a spec checked where it is written, and each cell's augmentation resolved from
the grid's, the cell's axis values and a task's overrides, then built once per distinct spec."""

from __future__ import annotations

import dataclasses
from typing import Any

from agent import augment
from agent.errors import ConfigError
from study.errors import GridError
from study.grid.model import digest
from study.grid.syntax import Source

AUG_PREFIX = "augmentation."


def is_augmentation(name: str) -> bool:
    """Whether the axis ``name`` sets the augmentation (``augmentation``) or one of its parameters."""
    return name == "augmentation" or name.startswith(AUG_PREFIX)


def checked(src: Source, spec: Any, key: str) -> dict[str, Any]:
    """The augmentation ``spec`` (a name or {name: ..., params}) written at ``key``, fully resolved."""
    try:
        return augment.build(spec, where=key).spec()
    except ConfigError as e:
        # build() names the key path first; keep it as the key and add the file and line.
        where, message = key, str(e)
        if message.startswith(key):
            where, _, message = message.partition(": ")
            where, _, op = where.partition(" (")  # "key (op_name)" -> key, and the op into the message
            message = f"{op[:-1]}: {message}" if op else message
        source, line = src.where(key)
        raise GridError(source, line, where, message) from None


def has_param(name: Any, field: str) -> bool:
    if not isinstance(name, str) or name not in augment.AUGMENTATIONS:
        return False
    return any(f.name == field for f in dataclasses.fields(augment.AUGMENTATIONS[name]))


def of_cell(base: Any, params: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A cell's augmentation, not yet built: ``base`` (the grid's: a name or a spec), replaced by the cell's
    ``augmentation`` value, then its ``augmentation.<param>`` values (another ``augmentation.name`` drops the
    old operation's parameters), then a task's overrides of the parameters its operation has."""
    aug = {"name": base} if isinstance(base, str) else dict(base or {})
    aug_params: dict[str, Any] = {}
    for name, value in params.items():
        if name == "augmentation":
            aug = dict(value)
        elif name.startswith(AUG_PREFIX):
            aug_params[name[len(AUG_PREFIX):]] = value
    if "name" in aug_params and aug_params["name"] != aug.get("name"):
        aug = {}  # another operation: the base's parameters belonged to the old one
    aug.update(aug_params)
    for name, value in overrides.items():
        if name.startswith(AUG_PREFIX):
            field = name[len(AUG_PREFIX):]
            if has_param(aug.get("name"), field):
                aug[field] = value  # only cells whose operation has this parameter (documented)
    return aug


class Specs:
    """The augmentations of one grid's cells, each distinct one built once (a grid has many runs per cell)."""

    def __init__(self, src: Source):
        self.src = src
        self._built: dict[str, dict[str, Any]] = {}  # augmentation specs resolved so far, by digest

    def build(self, aug: dict[str, Any], label: str, task: str, key: str) -> dict[str, Any]:
        """``aug`` (from :func:`of_cell`) fully resolved; an error names ``key`` and the cell."""
        if not aug:
            self.src.fail("axes", f"cell {label}: no augmentation name; give augmentation.name or augmentation")
        found = digest(aug)
        if found not in self._built:
            try:
                self._built[found] = augment.build(aug, where=f"cell {label} ({task})").spec()
            except ConfigError as e:
                self.src.fail(key, str(e))
        return self._built[found]
