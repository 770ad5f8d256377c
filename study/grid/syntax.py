"""The grid language's syntax: reading a file, YAML that remembers each key's line, and the checks every
section uses. :meth:`Source.fail` names the file, the line, the key and what is allowed."""

from __future__ import annotations

import re
import typing
from pathlib import Path
from typing import Any

import yaml

from agent.config import bound_problem
from study.errors import GridError
from study.grid.overrides import where as override_where
from study.grid.yamlsource import MAX_BYTES, Located, SourceError, load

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
    "plugins": "a list of the user's modules (beside the grid or on sys.path) whose ops the grid uses; importing runs their code",
    "adaptive": "seeds in waves: {waves: [3, 5, 10]}, a cell gets the next only while a claim on it is undecided",
}
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def read_text(path: Path) -> str:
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


def parse_yaml(text: str, source: str) -> Located:
    if len(text.encode()) > MAX_BYTES:
        raise GridError(source, None, "file", f"larger than {MAX_BYTES:,} bytes: not a grid")
    try:
        return load(text, source)
    except SourceError as e:
        raise GridError(source, e.line, e.key, str(e)) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise GridError(source, mark.line + 1 if mark else None, "yaml", f"not valid YAML: {_problem(e)}") from None
    except RecursionError:
        raise GridError(source, None, "yaml", "nested too deeply") from None


def _problem(e: yaml.YAMLError) -> str:
    """PyYAML's complaint in one line: its problem with the column (the line is the error's own), and what it
    was reading, from where. Its own text spans lines: each place quoted, with a caret under it."""
    problem, mark = getattr(e, "problem", None), getattr(e, "problem_mark", None)
    if not problem or mark is None:  # e.g. a character YAML does not accept: one line, then where
        return str(e).strip().splitlines()[0]
    said = f"{problem} (column {mark.column + 1})"
    context, since = getattr(e, "context", None), getattr(e, "context_mark", None)
    if context and since is not None:
        said += f" {context} that starts at line {since.line + 1}, column {since.column + 1}"
    return said


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


class Source:
    """A grid file and the profiles it extends, parsed: where each key is written, and the checks that name it."""

    def __init__(self, doc: Located, source: str):
        self.doc, self.source = doc, source
        self.docs: list[tuple[str, Located]] = [(source, doc)]  # this grid first, then its profiles
        self.overridden: dict[str, str] = {}
        """``{dotted key: KEY=VALUE}`` of the command-line overrides (study.grid.overrides): an error at or
        under such a key names the override, not a line of the file."""

    def within(self, section: str, data: Any) -> Source:
        """``data``, the grid's own ``section``, as a source of its own: keys without the ``section.`` prefix
        (the probe's axes use the grid's grammar, and its messages name the keys as written under it)."""
        prefix = f"{section}."
        inner = Source(Located(data, {k[len(prefix):]: v for k, v in self.doc.lines.items()
                                      if k.startswith(prefix)}), self.source)
        inner.overridden = {k[len(prefix):]: a for k, a in self.overridden.items() if k.startswith(prefix)}
        return inner

    def where(self, key: str) -> tuple[str, int | None]:
        """The file and line that define ``key``: a command-line override's, else the grid's own, else the
        profile's that set it."""
        for at, assignment in self.overridden.items():
            if key == at or key.startswith((f"{at}.", f"{at}[")) or at.startswith(f"{key}."):  # at, under, above
                return override_where(assignment), None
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

    def typed(self, value: Any, kind: Any, key: str, field: str | None = None) -> Any:
        """``value`` checked as ``kind`` and, for a run setting ``field``, against its bounds
        (``agent.config.BOUNDS``). A float may be written as YAML 1.1 reads ``1e-4``: a string."""
        if kind is float and isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
            value = float(value)
        ok = {int: is_int(value), float: is_int(value) or isinstance(value, float),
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
