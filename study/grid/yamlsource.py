"""Safe YAML loading that remembers the line of every key, for error messages."""

from __future__ import annotations

from typing import Any

import yaml


class Located:
    """Parsed YAML plus ``lines``: dotted key path -> 1-based line number."""

    def __init__(self, data: Any, lines: dict[str, int]):
        self.data, self.lines = data, lines

    def line(self, path: str) -> int | None:
        """The line of ``path`` (``a.b[2].c``), else of the deepest part of it the text writes (``a.b[2]``,
        ``a.b``, ``a``: one step, a key or an index, at a time); None if not even its first."""
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:max(path.rfind("."), path.rfind("["), 0)]
        return None


MAX_BYTES = 1 << 20
"""Largest grid file read (the paper's biggest is a few KB)."""


class SourceError(ValueError):
    """The text is YAML this loader refuses (an alias, a key given twice): ``line`` is 1-based, ``key``
    the dotted key path (``yaml`` for an alias)."""

    def __init__(self, line: int | None, key: str, message: str):
        self.line, self.key = line, key
        super().__init__(message)


def load(text: str, source: str) -> Located:
    """Parse with the safe loader; raise ``yaml.YAMLError`` on malformed input and :class:`SourceError` on
    an alias (grids never need one, and a few bytes of nested aliases expand to gigabytes) or a key given
    twice in one mapping (YAML keeps the last silently)."""
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent):
            raise SourceError(event.start_mark.line + 1, "yaml", f"YAML aliases (*{event.anchor}) are not allowed in a "
                                                         "grid: write the value out, or share settings with base:")
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    lines: dict[str, int] = {}
    if node is None:
        return Located(None, lines)
    _walk(node, "", lines)
    return Located(yaml.SafeLoader(text).construct_document(node), lines)


def _walk(node: yaml.Node, path: str, lines: dict[str, int]) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key_node, value_node in node.value:
            key = f"{path}.{key_node.value}" if path else str(key_node.value)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise SourceError(line, key, f"given twice (lines {seen[key]} and {line}); YAML would keep the "
                                             "last silently")
            seen[key] = lines[key] = line
            _walk(value_node, key, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            key = f"{path}[{i}]"
            lines[key] = item.start_mark.line + 1
            _walk(item, key, lines)
