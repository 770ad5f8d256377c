"""Command-line overrides of a grid, as Hydra users type them: ``seeds=1 train_frames=400 agent.batch_size=64``.

Each ``KEY=VALUE`` sets one key of the grid's parsed mapping (after its profiles are merged, before any check),
a dotted key one key inside a section (``eval.episodes=2``, ``axes.augmentation=[none, pad_crop]``), the value
read as a YAML flow value (``1``, ``1e-4``, ``[1, 2]``, ``{name: pad_crop, pad: 4}``, ``none``). So every rule
of the grid holds for an override as for the file, and an error names the override instead of a file line.

A study launched with overrides records them in the grid text it registers, as its first line
``#! overrides: ["seeds=1", ...]`` (:func:`record`): every later reading of that text (``study retry``, the
keep setting, reports) is the grid as launched. A grid file may carry that line too.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import yaml

from study.errors import GridError

HEADER = "#! overrides: "
"""The first line of a grid text that records overrides (a YAML comment: the file reads as YAML either way)."""


def where(assignment: str) -> str:
    """How an error names an override (instead of a file and line)."""
    return f"command-line override {assignment!r}"


def parse(assignment: str, allowed: Sequence[str]) -> tuple[list[str], Any]:
    """``KEY=VALUE`` as ``(key path, value)``; a one-line GridError for any other form or a first key not in
    ``allowed`` (the grid's top-level keys)."""
    key, sep, text = assignment.partition("=")
    path = key.strip().split(".")
    if not sep or not all(part.strip() for part in path):
        raise GridError(where(assignment), None, key.strip() or "override",
                        "an override is KEY=VALUE, e.g. seeds=1, train_frames=400 or agent.batch_size=64")
    path = [p.strip() for p in path]
    if path[0] not in allowed:
        raise GridError(where(assignment), None, path[0], f"unknown key {path[0]!r}; valid: {', '.join(sorted(allowed))}")
    try:
        value = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError as e:
        problem = str(getattr(e, "problem", None) or e).splitlines()[0]
        raise GridError(where(assignment), None, ".".join(path), f"the value is not a YAML value: {problem}") from None
    return path, value


def apply(top: dict[str, Any], assignments: Sequence[str], allowed: Sequence[str]) -> dict[str, Any]:
    """``top`` (a grid's parsed top-level mapping) with ``assignments`` set, in order; ``top`` is not changed."""
    out = json.loads(json.dumps(top, default=str))  # a deep copy of plain YAML data
    for assignment in assignments:
        path, value = parse(assignment, allowed)
        node = out
        for i, part in enumerate(path[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise GridError(where(assignment), None, ".".join(path[:i + 1]),
                                f"is {child!r} in the grid, not a mapping: set it whole "
                                f"({'.'.join(path[:i + 1])}=...)")
            node = child
        node[path[-1]] = value
    return out


def keys(assignments: Sequence[str]) -> dict[str, str]:
    """``{dotted key: assignment}`` of ``assignments``: an error at or under a key names the assignment."""
    return {assignment.partition("=")[0].strip(): assignment for assignment in assignments}


def record(text: str, assignments: Sequence[str]) -> str:
    """``text`` with ``assignments`` recorded as its first line (after those it records already)."""
    earlier, body = recorded(text)
    every = [*earlier, *assignments]
    return f"{HEADER}{json.dumps(every)}\n{body}" if every else body


def recorded(text: str, source: str = "grid") -> tuple[list[str], str]:
    """The overrides ``text`` records on its first line (``[]`` when none), and the text without that line."""
    first, newline, rest = text.partition("\n")
    if not first.startswith(HEADER):
        return [], text
    try:
        found = json.loads(first[len(HEADER):])
    except json.JSONDecodeError:
        found = None
    if not isinstance(found, list) or not all(isinstance(a, str) for a in found):
        raise GridError(source, 1, "overrides", f"the first line must be {HEADER}[\"KEY=VALUE\", ...] (a JSON list "
                                                "of strings)")
    return found, rest if newline else ""


__all__ = ["HEADER", "apply", "keys", "parse", "record", "recorded", "where"]
