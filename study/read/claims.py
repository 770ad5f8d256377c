"""The paper's claims, each answered from the data: HOLDS, CONTRADICTED or UNDECIDED (docs/reports.md, "Claim
verdicts"), beside the artifacts they rest on.

A claim has the paper's words (``paper_data/claims.csv``, copied from its LaTeX; a test holds the copy), the study
and the figure it rests on, the value it compares (a run's final score, its score at a frame, a training metric,
a probe's hardness) and its parts: linear contrasts of cells' IQMs whose sign the claim states
(:class:`study.read.verdicts.Part`). The parts are built from the study's *registered* units (runs, or probe
results), so a cell whose runs are not finished is still named and says how many runs it needs; only counted
units (data.POLICY) enter a score matrix. Verdicts use one run as one sample (its mean final return), never one
episode: episodes of one run are not independent, and resampling them as if they were would narrow every
interval (the calibration shows how much).

The verdicts themselves, on the data of a source (the database, or the plant of the simulate executor drawn
directly as arrays), are :mod:`study.read.claim_verdicts`'s.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd

from agent.augment.vocabulary import FUSION_OPS as PAPER_ORDER
from agent.augment.vocabulary import HD_OPS, abbreviation
from study.read import paper_cells
from study.read.cells import Cells
from study.read.paper_text import plain_text

# PAPER_ORDER: the fusion study's six ops, best first as the paper ranks them alone: Finding 4's "better" op of a
# pair is the one first there (fixed before the data, so that choosing it cannot favour the claim).


@dataclasses.dataclass(frozen=True)
class PartSpec:
    name: str
    cells: Mapping[str, tuple[str, np.ndarray]]
    """cell name -> (value, row positions into that value's units)."""
    weights: Mapping[str, float]
    detail: bool = False


@dataclasses.dataclass(frozen=True)
class Claim:
    key: str
    finding: int | None
    study: str
    figure: str
    """The artifact (LaTeX label) it rests on: the report site links its verdict there."""
    values: tuple[str, ...]
    """What it compares: ``final`` (the final score), ``frame:F`` (the score at frame F), a training metric's
    name (its mean over training), ``probe`` (hardness of probe augmentations on policies)."""
    parts: Callable[[Callable[[str], pd.DataFrame]], list[PartSpec]]
    draws: tuple[Cells, ...]
    """The cells it rests on: those its figure draws (:mod:`study.read.paper_cells`, the figure's ``draws``).
    Probe hardness rests on the figure's policies and probe augmentations, which its reader applies."""
    by: ClassVar[str] = "paper"
    """Whose claim it is: the paper's, or ``yours`` (a claim on a user's op, :mod:`study.read.user_claims`)."""

    @property
    def title(self) -> str:
        return _words()[self.key][0]

    @property
    def words(self) -> str:
        """The paper's words, as plain text."""
        text = re.sub(r"\\(Figure|Table|Section)~?\\ref\{([^}]*)\}", r"\1 \2", _words()[self.key][1])
        return plain_text(text).replace("\\%", "%")


WORDS = Path(__file__).resolve().parents[1] / "reports" / "paper_data" / "claims.csv"
"""claim, title (ours, in words), words (the paper's LaTeX, verbatim: a test holds the copy)."""


@functools.cache
def _words() -> dict[str, tuple[str, str]]:
    with open(WORDS, newline="", encoding="utf-8") as f:
        return {row["claim"]: (row["title"], row["words"]) for row in csv.DictReader(f)}


# -- building parts from a study's units -------------------------------------------------------------------

def _rows(units: pd.DataFrame, **where) -> np.ndarray:
    keep = pd.Series(True, index=units.index)
    for name, wanted in where.items():
        column = units[name]
        if isinstance(wanted, float) and math.isinf(wanted):
            keep &= np.isinf(column.astype(float))
        elif isinstance(wanted, float) and math.isnan(wanted):
            keep &= column.isna()
        else:
            keep &= column == wanted
    return units.index[keep].to_numpy()


def _slope(levels: Sequence[float], sign: int) -> np.ndarray:
    """Weights whose contrast is ``sign`` times the least-squares slope of IQM over ``levels``."""
    x = np.asarray(levels, dtype=float)
    d = x - x.mean()
    return sign * d / (d ** 2).sum()


def diversity_position(d: float, finite_max: float) -> float:
    """log2 D, unlimited one octave past the largest finite D (as the figures draw it)."""
    return math.log2(finite_max) + 1 if math.isinf(d) else math.log2(d)


def _name(*parts) -> str:
    return " ".join(str(p) for p in parts)


def d_label(d: float) -> str:
    return "∞" if math.isinf(d) else f"{d:g}"


def level_series(units: pd.DataFrame, level: str, fixed: Mapping[str, object]) -> list[tuple[float, np.ndarray]]:
    """``[(level value, rows)]`` of the cells of ``units`` where ``fixed`` holds, by increasing ``level``."""
    rows = _rows(units, **fixed)
    sub = units.loc[rows]
    return [(float(x), sub.index[sub[level] == x].to_numpy()) for x in sorted(sub[level].dropna().unique())]


def trend_parts(claim: str, value: str, series: list[tuple[float, np.ndarray]], label: str, sign: int,
                 positions: Sequence[float] | None = None, what: str = "level") -> list[PartSpec]:
    """Two parts of one series: its last vs first level and its slope over every level (sign: +1 rises)."""
    if len(series) < 2:
        return []
    cells = {f"{claim}: {label} {what} {x:g}": (value, rows) for x, rows in series}
    names = list(cells)
    ends = {names[-1]: float(sign), names[0]: float(-sign)}
    slope = dict(zip(names, _slope(positions or [x for x, _ in series], sign), strict=True))
    ends_name = f"{label}: {'highest' if sign > 0 else 'lowest'} vs {'lowest' if sign > 0 else 'highest'} {what}"
    return [PartSpec(ends_name, {n: cells[n] for n in ends}, ends),
            PartSpec(f"{label}: trend over {len(series)} levels", cells, slope)]


def _finding_1(get) -> list[PartSpec]:
    units = get("final")
    units = units[units.op.isin(HD_OPS) & (units.strength_range == 0)]
    out = []
    for op in HD_OPS:
        for d in sorted(units.loc[units.op == op, "diversity"].unique(), key=lambda x: -x):
            series = level_series(units, "strength", {"op": op, "diversity": float(d)})
            out += trend_parts("finding-1", "final", series, f"{op} D={d_label(d)}", -1, what="strength")
    return out


def _finding_2(get) -> list[PartSpec]:
    units = get("final")
    units = units[units.op.isin(HD_OPS)]
    out = []
    for d in sorted(units.diversity.unique(), key=lambda x: -x):
        cells, mod_narrow, mod_wide = {}, {}, {}
        ops = [op for op in HD_OPS if len(level_series(units, "strength_range", {"op": op, "diversity": float(d)})) >= 3]
        for op in ops:
            series = level_series(units, "strength_range", {"op": op, "diversity": float(d)})
            named = {f"finding-2: {op} D={d_label(d)} range {x:g}": ("final", rows) for x, rows in series}
            names = list(named)
            cells.update(named)
            narrow, moderate, wide = names[0], names[len(names) // 2], names[-1]
            for target, other in ((mod_narrow, narrow), (mod_wide, wide)):
                target[moderate] = target.get(moderate, 0.0) + 1 / len(ops)
                target[other] = target.get(other, 0.0) - 1 / len(ops)
        if ops:
            for label, w in (("moderate vs narrowest range", mod_narrow), ("moderate vs widest range", mod_wide)):
                out.append(PartSpec(f"D={d_label(d)}: {label} (mean over {len(ops)} ops)", {n: cells[n] for n in w}, w))
    return out


def _finding_3(get) -> list[PartSpec]:
    units = get("final")
    units = units[units.op.isin(HD_OPS)]
    out = []
    for op in HD_OPS:
        for s in sorted(units.loc[units.op == op, "strength"].dropna().unique()):
            series = level_series(units, "diversity", {"op": op, "strength": float(s)})
            finite = [x for x, _ in series if math.isfinite(x)] or [1.0]
            positions = [diversity_position(x, max(finite)) for x, _ in series]
            out += trend_parts("finding-3", "final", series, f"{op} strength {s:g}", 1, positions, what="D")
    return out


def _finding_4(get) -> list[PartSpec]:
    units = get("final")
    singles = units[units.scheme.isna()]
    single_rows = {op: singles.index[singles.op == op].to_numpy() for op in PAPER_ORDER if (singles.op == op).any()}
    by_abbreviation = {abbreviation(op): op for op in PAPER_ORDER}
    out = []
    for scheme in ("composing", "sampling", "mixing"):
        pairs = units[(units.scheme == scheme) & units.ops.map(lambda o: isinstance(o, str) and o.count("+") == 1)]
        cells, weights = {}, {}
        keys = [p for p in sorted(pairs.ops.unique())
                if all(by_abbreviation.get(a) in single_rows for a in p.split("+"))]
        for pair in keys:
            better = min((by_abbreviation[a] for a in pair.split("+")), key=PAPER_ORDER.index)
            single, fused = f"finding-4: {better} alone", f"finding-4: {scheme} {pair}"
            cells[single] = ("final", single_rows[better])
            cells[fused] = ("final", pairs.index[pairs.ops == pair].to_numpy())
            weights[single] = weights.get(single, 0.0) + 1 / len(keys)
            weights[fused] = -1 / len(keys)
        if keys:
            out.append(PartSpec(f"{scheme}: the better op alone vs its pair (mean over {len(keys)} pairs)", cells,
                                weights))
    return out


def versus(claim: str, value: str, units: pd.DataFrame, better: dict, worse: dict, label: str,
            detail: bool = False) -> PartSpec | None:
    a, b = _rows(units, **better), _rows(units, **worse)
    names = (f"{claim}: {label}: {_describe(better)}", f"{claim}: {label}: {_describe(worse)}")
    return PartSpec(label, {names[0]: (value, a), names[1]: (value, b)}, {names[0]: 1.0, names[1]: -1.0}, detail)


def _describe(where: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in where.items())


CYCAUG = {"scheme": "cycling", "ops": "PC+PR"}
DRQV2 = {"op": "pad_crop"}


def _table1(better: dict):
    def parts(get) -> list[PartSpec]:
        units = get("final")
        claim = "table1-cycaug" if better is CYCAUG else "table1-randpr"
        tasks = sorted(units.task.unique())
        out = [versus(claim, "final", units, better, DRQV2, f"IQM over the {len(tasks)} tasks")]
        for task in tasks:
            mine = units[units.task == task]
            out.append(versus(claim, "final", mine, better, DRQV2, task, detail=True))
        return out
    return parts


def _carla(get) -> list[PartSpec]:
    out = []
    for steps, value in (("100k", "frame:400000"), ("200k", "final")):
        out.append(versus("carla-cycaug", value, get(value), CYCAUG, DRQV2, f"{steps} steps"))
    return out


def _stability(get) -> list[PartSpec]:
    out = []
    for metric in ("q_variance", "q_target_variance"):
        units = get(metric)
        for scheme in ("composing", "sampling", "mixing"):
            out.append(versus("stability", metric, units, {"scheme": scheme}, {"scheme": "cycling"},
                               f"{metric}: {scheme} over CycAug"))
    return out


def _padresize(get) -> list[PartSpec]:
    units = get("probe")
    return [versus("padresize-hardness", "probe", units, {"op": "pad_crop", "strength": 4.0},
                    {"op": "rand_pr", "strength": 16.0}, "hardness of PadCrop (pad 4) over Rand PR (strength 16)")]


def _quantities(get) -> list[PartSpec]:
    units = get("final")
    return [versus("scalability-quantities", "final", units, {"scheme": "cycling", "ops": "PC+PR+CS"},
                    {"scheme": "cycling", "ops": "PC+PR"}, "CycAug PC+PR+CS over PC+PR")]


CLAIMS: dict[str, Claim] = {c.key: c for c in (
    Claim("finding-1", 1, "hardness", "Hardness", ("final",), _finding_1, paper_cells.HARDNESS),
    Claim("finding-2", 2, "strength", "Strength Diversity", ("final",), _finding_2, paper_cells.STRENGTH_DIVERSITY),
    Claim("finding-3", 3, "spatial", "Spatial Diversity", ("final",), _finding_3, paper_cells.SPATIAL_DIVERSITY),
    Claim("finding-4", 4, "fusion", "Results of Type Diversity", ("final",), _finding_4, paper_cells.TYPE_DIVERSITY),
    Claim("table1-cycaug", None, "dmc", "DM Control Results", ("final",), _table1(CYCAUG), paper_cells.METHODS),
    Claim("table1-randpr", None, "dmc", "DM Control Results", ("final",), _table1({"op": "rand_pr"}),
          paper_cells.METHODS),
    Claim("carla-cycaug", None, "carla", "CARLA Results", ("frame:400000", "final"), _carla, paper_cells.METHODS),
    Claim("stability", None, "stability", "Variance", ("q_variance", "q_target_variance"), _stability,
          paper_cells.VARIANCE),
    Claim("padresize-hardness", None, "hardness_probe", "PadResize", ("probe",), _padresize, paper_cells.PADRESIZE),
    Claim("scalability-quantities", None, "scalability", "scalability", ("final",), _quantities,
          paper_cells.SCALABILITY),
)}
"""Every claim, in the order the verdict table prints them."""


def select(finding: int | None = None, keys: Sequence[str] | None = None) -> list[Claim]:
    from agent.errors import ConfigError

    claims = list(CLAIMS.values())
    if finding is not None:
        claims = [c for c in claims if c.finding == finding]
    if keys:
        unknown = sorted(set(keys) - set(CLAIMS))
        if unknown:
            raise ConfigError(f"no claim {', '.join(unknown)}; valid: {', '.join(CLAIMS)}")
        claims = [c for c in claims if c.key in keys]
    return claims


