"""``plugins:``: the user's modules whose ops a grid uses, imported (their code runs) before any augmentation of
the grid is checked; and which of them each run's config records (those whose ops its augmentation uses)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agent.errors import PluginError
from agent.plugin_identity import check_module_name
from agent.plugins import Plugin, identity, load, locate, ops_of
from study.grid.syntax import Source


def plugins(src: Source, value: Any) -> tuple[Plugin, ...]:
    """The ``plugins:`` list, each module found beside the grid (then on ``sys.path``), hashed and imported."""
    if value is None:
        return ()
    if not isinstance(value, list) or not value:
        src.fail("plugins", f"must be a non-empty list of module names (e.g. [my_lab.ops]); got {value!r}")
    out: list[Plugin] = []
    for i, module in enumerate(value):
        key = f"plugins[{i}]"
        try:
            check_module_name(module, key)
            if module in (p.module for p in out):
                src.fail(key, f"lists plugin {module!r} twice")
            written = Path(src.where(key)[0]).resolve().parent  # the grid's folder, or its profile's
            out.append(load(locate(module, list(dict.fromkeys([written, Path(src.source).resolve().parent])))))
        except PluginError as e:
            message = str(e)
            src.fail(key, message[len(key) + 2:] if message.startswith(f"{key}: ") else message)
    return tuple(out)


def recorded(loaded: tuple[Plugin, ...], augmentation: Any) -> list[dict[str, Any]]:
    """What a run's config records of the plugins whose ops ``augmentation`` uses (none for the built-ins: a
    PadCrop run of a plugin's grid is the paper grids' PadCrop run)."""
    used = ops_of(augmentation)
    return [identity(p, used & set(p.ops)) for p in loaded if used & set(p.ops)]
