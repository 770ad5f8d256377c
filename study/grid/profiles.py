"""Profiles: ``base:`` names files whose keys a grid extends; sections in MERGED merge key by key."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from study.errors import GridError
from study.grid.syntax import TOP_KEYS, Source, parse_yaml, read_text

PROFILE_DIR = "profiles"
MERGED = ("agent", "env", "eval", "launcher", "per_task")  # sections merged key by key with a base profile
PROFILE_KEYS = {k: v for k, v in TOP_KEYS.items() if k not in ("study", "base")}
"""What a profile may set: a grid's keys but its name and its own profiles."""


def overlay(under: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over``'s keys over ``under``'s; a section in MERGED that both give as mappings merges key by key."""
    out = dict(under)
    for k, v in over.items():
        out[k] = {**out[k], **v} if k in MERGED and isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def top_keys(src: Source, overrides: dict[str, Any] | None) -> dict[str, Any]:
    """The grid's top-level keys: its profiles' (in order), then its own, then ``overrides``, each over the
    ones before."""
    top = dict(src.mapping(src.doc.data, "", TOP_KEYS))
    if "base" in top:
        merged: dict[str, Any] = {}
        for name, key in _profile_names(src, top.pop("base")):
            merged = overlay(merged, profile(src, name, key))
        top = overlay(merged, top)
    return overlay(top, src.mapping(overrides, "", TOP_KEYS))


def _profile_names(src: Source, names: Any) -> list[tuple[str, str]]:
    """``base:``'s profile names, each with the key that names it (``base`` or ``base[i]``)."""
    single = isinstance(names, str)
    names = [names] if single else names
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        src.fail("base", f"must be a profile name or a list of them; got {names!r}")
    return [(name, "base" if single else f"base[{i}]") for i, name in enumerate(names)]


def profile(src: Source, name: str, key: str) -> dict[str, Any]:
    """The keys of the profile ``name`` (a name under profiles/ beside the grid, or a path from it)."""
    here = Path(src.source).parent
    path = here / name if name.endswith((".yaml", ".yml")) else here / PROFILE_DIR / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (here / PROFILE_DIR).glob("*.yaml"))
        src.fail(key, f"no profile {name!r} (looked for {path}); valid: {', '.join(known) or '(none)'}")
    doc = parse_yaml(read_text(path), str(path))
    src.docs.append((str(path), doc))
    if not isinstance(doc.data, dict):
        raise GridError(str(path), 1, "", "a profile must be a mapping of grid keys")
    for k in doc.data:
        if k not in PROFILE_KEYS:
            raise GridError(str(path), doc.line(str(k)), str(k),
                            f"unknown key {k!r} in a profile; valid: {', '.join(sorted(PROFILE_KEYS))}")
    return doc.data
