"""The one rule for names and paths that come from files (grids, exports, imports, database rows).

A study name becomes a folder (``runs/<study>/``, ``reports/<study>/``) and a run id a folder under it, so
both are checked wherever they enter, with this module's rule; a path read from a database row or an
export is followed only where it lies inside the run root.
"""

from __future__ import annotations

import re
from pathlib import Path

from study.errors import ConfigError

STUDY_NAME_MAX = 100  # characters (the studies.name column holds 200)
_STUDY_NAME = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_-]{{0,{STUDY_NAME_MAX - 1}}}")
_RUN_ID = re.compile(r"[0-9a-f]{16}")
STUDY_NAME_RULE = (f"1 to {STUDY_NAME_MAX} ASCII letters, digits, '_' and '-', starting with a letter or digit")


def study_name_problem(name: object) -> str | None:
    """Why ``name`` is not a valid study name, or None when it is."""
    if isinstance(name, str) and _STUDY_NAME.fullmatch(name):
        return None
    return f"a study name is {STUDY_NAME_RULE}; got {name!r}"


def check_study_name(name: object, where: str) -> str:
    """``name`` if it is a valid study name, else a ConfigError naming ``where`` it came from."""
    problem = study_name_problem(name)
    if problem:
        raise ConfigError(f"{where}: {problem}")
    return name  # type: ignore[return-value]


def check_run_id(run_id: object, where: str) -> str:
    """``run_id`` if it has the form of a run id (16 lowercase hex digits), else a ConfigError."""
    if isinstance(run_id, str) and _RUN_ID.fullmatch(run_id):
        return run_id
    raise ConfigError(f"{where}: a run id is 16 lowercase hex digits; got {run_id!r}")


PATH_PART_MAX = 100  # characters of a folder made by path_part, hash included
_UNSAFE = re.compile(r"[^A-Za-z0-9_.,=+()-]+")


def path_part(text: object) -> str:
    """``text`` (a cell label, a task name) as one folder name, safe on every filesystem: runs of characters
    other than ASCII letters, digits and ``_.,=+()-`` become ``_``, and a name that had to change (or be
    cut to :data:`PATH_PART_MAX`) ends in ``-`` and 8 hex digits of the original's hash, so that two texts
    never share a folder. Never empty, never ``.`` or ``..``, never a path."""
    import hashlib

    text = str(text)
    safe = _UNSAFE.sub("_", text).lstrip(".-")
    if safe == text and 0 < len(safe) <= PATH_PART_MAX:
        return safe
    digest = hashlib.sha256(text.encode()).hexdigest()[:8]
    return f"{safe[:PATH_PART_MAX - 9]}-{digest}" if safe else digest


def inside(root: str | Path, path: str | Path | None) -> Path | None:
    """``path`` resolved, if it lies inside ``root`` (symlinks resolved); None otherwise or when None."""
    if not path:
        return None
    resolved, base = Path(path).resolve(), Path(root).resolve()
    return resolved if resolved == base or base in resolved.parents else None
