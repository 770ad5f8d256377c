"""Claims on a user's own op (a plugin's, docs/your-augmentation.md): the paper's rules, applied to the cells of
a study whose runs use one, answered like the paper's claims (:mod:`study.read.claim_verdicts`) and labelled as
the user's (keys ``yours:STUDY:OP:...``, ``by`` = ``yours``), never as the paper's.

They are built from what the database registered: which ops are the user's (the plugins its runs' configs
record, with their vocabulary), and the study's registered runs and cells (its units: a cell whose runs are not
finished is named and says what it needs). Nothing is imported: a claim runs no user code. For each user op
(not a fusion scheme) of a study, where its cells allow:

- ``over-none`` / ``over-padcrop`` (Table 1's rule): each setting of the op the grid runs beats w/o DA, or
  PadCrop, in IQM over the tasks (one deciding part per setting), each task a detail part;
- ``hardness`` (Finding 1's rule): where the op runs at 2 or more fixed strengths (per D where D varies), its
  IQM falls as its strength rises (highest vs lowest strength, and the slope over every level);
- ``diversity`` (Finding 3's rule): where it runs at 2 or more spatial-D levels at one strength, its IQM rises
  with D (log2 D, unlimited one octave past the largest finite D, as the paper's figure draws it);
- ``cycaug`` (Table 1's CycAug rule): a CycAug cell cycling PadCrop and the op beats PadCrop.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import ClassVar

import pandas as pd

from agent.augment.vocabulary import abbreviation, strength_unit, title
from agent.errors import ConfigError
from study.read.claims import (
    CLAIMS,
    DRQV2,
    Claim,
    PartSpec,
    d_label,
    diversity_position,
    level_series,
    select,
    trend_parts,
    versus,
)

WITHOUT_DA = {"op": "none"}
FIGURE = "hardness"
"""The figure the user's claims rest on: the per-study report's ``hardness.png`` (study report study NAME)."""


@dataclasses.dataclass(frozen=True)
class UserClaim(Claim):
    """A claim on a user's op: its title and words are ours (the paper made no claim on it)."""

    claim_title: str = ""
    claim_words: str = ""
    by: ClassVar[str] = "yours"

    @property
    def title(self) -> str:
        return self.claim_title

    @property
    def words(self) -> str:
        return self.claim_words


def user_ops(configs: Sequence) -> list[str]:
    """The ops (not fusion schemes) that runs' configs record as a plugin's, sorted."""
    ops = set()
    for config in configs:
        plugins = config.get("plugins") if isinstance(config, dict) else None
        for plugin in plugins or ():
            recorded = (plugin.get("ops") if isinstance(plugin, dict) else None) or {}
            ops |= {op for op, words in recorded.items()
                    if isinstance(op, str) and isinstance(words, dict) and not words.get("is_fusion")}
    return sorted(ops)


def user_claims(source) -> list[UserClaim]:
    """The user's claims on every study of ``source`` (a :class:`study.read.claim_verdicts.StoreSource`) whose
    runs use a plugin's op, in the order of the studies and ops."""
    out: list[UserClaim] = []
    for study in source.store.studies():
        ops = user_ops(source.data(study).runs.config)
        got = source.units(study, "final") if ops else None
        for op in ops if got is not None else ():
            out += _claims_of(study, op, got[0])
    return out


def every_claim(source, finding: int | None = None, keys: Sequence[str] | None = None) -> list[Claim]:
    """The paper's claims (:func:`study.read.claims.select`) and, unless one finding is asked for, the user's
    claims of ``source``'s studies; ``keys`` select among both."""
    mine = user_claims(source) if finding is None else []
    theirs = [k for k in keys or () if k not in {c.key for c in mine}]
    unknown = [k for k in theirs if k not in CLAIMS]
    if unknown:
        raise ConfigError(f"no claim {', '.join(unknown)}; valid: {', '.join([*CLAIMS, *(c.key for c in mine)])}")
    paper = select(finding, theirs) if not keys or theirs else []
    return [*paper, *(c for c in mine if not keys or c.key in keys)]


def _claims_of(study: str, op: str, units: pd.DataFrame) -> list[UserClaim]:
    alone = units[(units.op == op) & units.scheme.isna()]
    if alone.empty:
        return []
    name = title(op)
    settings = list(alone.sort_values(["strength", "diversity", "cell"]).cell.drop_duplicates())
    out = []
    for key, baseline, against, words in (("over-none", WITHOUT_DA, "w/o DA", "no augmentation"),
                                          ("over-padcrop", DRQV2, "PadCrop", "PadCrop, DrQ-v2's augmentation")):
        if (units.op == baseline["op"]).any():
            out.append(_claim(study, op, key, f"{name} over {against}", _settings_over(settings, baseline),
                              f"Table 1's rule on study {study}: {name} at each of its {len(settings)} settings "
                              f"in the grid beats {words} in the IQM of normalised final scores over the tasks "
                              "(each setting one deciding part, each task a detail part)."))
    if _hardness(op)(lambda _: units):
        out.append(_claim(study, op, "hardness", f"{name}: harder is worse", lambda key: _hardness(op, key),
                          f"Finding 1's rule on study {study}: the IQM of {name} falls as its strength "
                          f"({strength_unit(op)}) rises, highest vs lowest strength and the slope over every "
                          "level, at each D."))
    if _diversity(op)(lambda _: units):
        out.append(_claim(study, op, "diversity", f"{name}: more spatial diversity is better",
                          lambda key: _diversity(op, key),
                          f"Finding 3's rule on study {study}: the IQM of {name} rises with its spatial "
                          "diversity D at each strength, highest vs lowest D and the slope over log2 D."))
    cycaug = {"scheme": "cycling", "ops": f"{abbreviation('pad_crop')}+{abbreviation(op)}"}
    if ((units.scheme == "cycling") & (units.ops == cycaug["ops"])).any() and (units.op == "pad_crop").any():
        out.append(_claim(study, op, "cycaug", f"CycAug of PadCrop and {name} over PadCrop", _over(cycaug),
                          f"Table 1's CycAug rule on study {study}: CycAug cycling PadCrop and {name} beats "
                          "PadCrop in the IQM of normalised final scores over the tasks; each task a detail part."))
    return out


def _claim(study: str, op: str, key: str, claim_title: str, parts, words: str) -> UserClaim:
    """``parts(key)`` builds the parts, each cell named after the claim's key (cells are named apart across
    claims: two studies' cells of one op are not the same cell)."""
    name = f"yours:{study}:{op}:{key}"
    return UserClaim(name, None, study, FIGURE, ("final",), parts(name), (), claim_title=claim_title,
                     claim_words=words)


def _with_tasks(claim: str, units: pd.DataFrame, better: dict, worse: dict, label: str) -> list[PartSpec]:
    """A difference over every task (deciding), then one per task (detail), as Table 1's claims."""
    out = [versus(claim, "final", units, better, worse, label)]
    out += [versus(claim, "final", units[units.task == t], better, worse, f"{label}: {t}", detail=True)
            for t in sorted(units.task.unique())]
    return out


def _settings_over(settings: Sequence[str], baseline: dict):
    return lambda key: lambda get: [p for cell in settings
                                    for p in _with_tasks(key, get("final"), {"cell": cell}, baseline, cell)]


def _over(better: dict):
    return lambda key: lambda get: _with_tasks(key, get("final"), better, DRQV2, "CycAug over PadCrop")


def _hardness(op: str, key: str = "hardness"):
    def parts(get) -> list[PartSpec]:
        units = get("final")
        units = units[(units.op == op) & units.scheme.isna() & (units.strength_range == 0)]
        out = []
        for d in sorted(units.diversity.unique(), key=lambda x: -x if not math.isnan(x) else math.inf):
            fixed = {"op": op, "diversity": float(d)}
            label = op if math.isnan(d) else f"{op} D={d_label(d)}"
            out += trend_parts(key, "final", level_series(units, "strength", fixed), label, -1, what="strength")
        return out
    return parts


def _diversity(op: str, key: str = "diversity"):
    def parts(get) -> list[PartSpec]:
        units = get("final")
        units = units[(units.op == op) & units.scheme.isna()]
        out = []
        for s in sorted(units.strength.dropna().unique()):
            series = level_series(units, "diversity", {"op": op, "strength": float(s)})
            finite = [x for x, _ in series if math.isfinite(x)] or [1.0]
            positions = [diversity_position(x, max(finite)) for x, _ in series]
            out += trend_parts(key, "final", series, f"{op} strength {s:g}", 1, positions, what="D")
        return out
    return parts
