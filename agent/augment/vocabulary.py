"""The paper's vocabulary of the augmentations, as the ops declare it: titles, abbreviations, strength units,
the study axes a run's augmentation spec stands for, and the paper's own orders of ops.

A built-in or imported op answers for itself (its class attributes, :class:`agent.augment.base.Augmentation`);
a plugin op that is not imported answers with what its runs' configs recorded (:func:`remember_vocabulary`),
so that what reads runs (reports, probes, the simulator) runs no user code.
"""

from __future__ import annotations

import math
from typing import Any

from agent.augment.base import AUGMENTATIONS

VOCABULARY: dict[str, type] = {"title": str, "abbreviation": str, "strength_param": str, "strength_unit": str,
                               "is_fusion": bool}
"""The class attributes of an op that a run records for it (what reports title, colour and plot it by), each
with the type its value must have."""
HD_OPS = ("pad_resize_hd", "crop_shift_hd", "translate_hd")
"""The three -HD ops of Findings 1-3 (controllable hardness and spatial diversity), in the paper's order."""
FUSION_OPS = ("pad_crop", "rand_pr", "crop_shift_hd", "translate_hd", "rotate", "cutout")
"""The fusion study's six ops, best first as the paper ranks them alone: Finding 4's "better" op of a pair is
the one first here (fixed before the data, so that choosing it cannot favour the claim)."""


_RECORDED: dict[str, dict[str, Any]] = {}
"""Plugin ops' vocabulary as their runs' configs recorded it (``agent.plugins.identity``): op -> {title, ...}.
Read as data from the database, never by importing the plugin (a report runs no user code)."""


def remember_vocabulary(configs) -> None:
    """Keep the vocabulary of every plugin op that ``configs`` (runs' resolved configs) record, each value of
    the type it must have (anything else is left out: the op's name stands in)."""
    for config in configs:
        for plugin in config.get("plugins", ()) if isinstance(config, dict) else ():
            ops = plugin.get("ops") if isinstance(plugin, dict) else None
            for op, words in (ops.items() if isinstance(ops, dict) else ()):
                if isinstance(op, str) and isinstance(words, dict) and op not in AUGMENTATIONS:
                    _RECORDED[op] = {k: v for k, v in words.items()
                                    if k in VOCABULARY and isinstance(v, VOCABULARY[k])}


def declared(name: Any, attribute: str, default: Any = None) -> Any:
    """What the op ``name`` declares as ``attribute`` (title, abbreviation, strength_param, strength_unit,
    is_fusion): the registered class's, else what its runs recorded, else ``default``."""
    if isinstance(name, str) and name in AUGMENTATIONS:
        return getattr(AUGMENTATIONS[name], attribute)
    return _RECORDED.get(name, {}).get(attribute, default) if isinstance(name, str) else default


def title(name: str) -> str:
    """An op's or scheme's name as the paper prints it (the op declares it)."""
    return declared(name, "title") or name


def abbreviation(spec: Any) -> str:
    """The paper's abbreviation of an op spec (its name when the paper has none)."""
    name = spec if isinstance(spec, str) else spec["name"]
    return declared(name, "abbreviation") or name


def cell_attributes(aug: Any) -> dict[str, Any]:
    """The study axes an artifact plots against, read from a run's resolved augmentation spec.

    op (name), strength (the op's strength parameter; a range's midpoint), strength_lo/hi,
    strength_range (hi - lo), diversity (spatial D; inf for unlimited), scheme (fusion scheme), ops
    (member abbreviations in order, '+'-joined), interval_steps (CycAug, agent steps).
    """
    aug = {"name": aug} if isinstance(aug, str) else dict(aug or {"name": "none"})
    name = aug.get("name", "none")
    strength_param = declared(name, "strength_param")
    out: dict[str, Any] = {"op": name, "strength": math.nan, "strength_lo": math.nan, "strength_hi": math.nan,
                           "strength_range": math.nan, "diversity": math.nan, "scheme": None, "ops": None,
                           "interval_steps": math.nan, "published": None}
    if declared(name, "is_fusion", False):
        out.update(scheme=name, ops="+".join(abbreviation(m) for m in aug.get("ops", [])),
                   interval_steps=float(aug.get("interval_steps", math.nan)))
        return out
    value = aug.get(strength_param) if strength_param else None
    if isinstance(value, (list, tuple)) and len(value) == 2:
        lo, hi = float(value[0]), float(value[1])
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        lo = hi = float(value)
    else:
        lo = hi = math.nan
    out.update(strength=(lo + hi) / 2, strength_lo=lo, strength_hi=hi, strength_range=hi - lo)
    if "diversity" in aug:
        out["diversity"] = math.inf if aug["diversity"] is None else float(aug["diversity"])
    return out


def strength_unit(op: str) -> str:
    """The unit of ``op``'s strength in words (the op declares it: pixels, degrees, fraction)."""
    return declared(op, "strength_unit", "") or "strength units"
