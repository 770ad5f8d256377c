"""Verdicts on claims: a pure, vectorised function of score matrices (no database, no files).

A claim is one or more *parts*; a part is a linear contrast of cells' IQMs, ``effect = sum_c w_c IQM(c)``, whose
sign the claim states (``effect > 0``): a difference (``{a: 1, b: -1}``), a slope over ordered levels, or the
mean of several differences. Its interval is the percentile interval of the same contrast over the cells'
stratified-bootstrap IQMs (:func:`study.read.bootstrap.bootstrap_statistics`; cells resampled
independently, each task's runs among themselves). The rule (docs/reports.md, "Claim verdicts"):

- a part HOLDS when its ``1 - level`` interval lies above 0, is CONTRADICTED when it lies below 0, else is
  UNDECIDED; so under no effect a part is wrongly decided at most at ``level`` (``level / 2`` each way);
- a claim HOLDS when each of its deciding parts HOLDS (an intersection-union test: its wrong-HOLDS rate is at
  most a part's), is CONTRADICTED when some deciding part lies below 0 at ``level / n`` (Bonferroni, the first
  step of Holm's procedure over the ``n`` parts: at least one rejection at family level ``level``), else is
  UNDECIDED; ``detail`` parts (e.g. per task) get verdicts of their own and are counted ("holds in k of n")
  but do not decide;
- a part without data is MISSING, and so is a claim with a missing deciding part.

Each cell's bootstrap IQMs are spread for its few seeds (:func:`small_sample_factor`) before the contrast.
Cells are names into ``cells`` (``{name: (runs, tasks)}``, NaN-padded; cells of different task counts are
stacked apart). Many simulated studies are judged at once by naming their cells and parts apart (the
calibration does).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from study.read.bootstrap import bootstrap_statistics, iqm, stack

LEVEL = 0.05
"""The default level: a part's interval is 95%; under no effect at most 5% of parts are wrongly decided."""
HOLDS, CONTRADICTED, UNDECIDED, MISSING = "HOLDS", "CONTRADICTED", "UNDECIDED", "MISSING"
PART_COLUMNS = ["claim", "part", "detail", "effect", "low", "high", "relative", "verdict"]
CLAIM_COLUMNS = ["claim", "verdict", "parts", "holds", "contradicted", "undecided", "missing", "effect", "low",
                 "high"]


@dataclasses.dataclass(frozen=True)
class Part:
    claim: str
    name: str
    weights: Mapping[str, float]
    """cell name -> weight; the claim states ``sum w IQM > 0``."""
    detail: bool = False
    """Reported, counted in "holds in k of n", but not deciding the claim."""

    @property
    def baseline(self) -> str | None:
        """The cell a difference ``{a: 1, b: -1}`` is relative to (None for other contrasts)."""
        w = dict(self.weights)
        if len(w) == 2 and sorted(w.values()) == [-1.0, 1.0]:
            return next(c for c, v in w.items() if v < 0)
        return None


def small_sample_factor(counts: np.ndarray, level: float) -> np.ndarray:
    """``(cells,)`` how much wider than the plain percentile bootstrap a cell's deviations are drawn.

    The bootstrap resamples a spread of ``(n - 1) / n`` of the sample's (``n`` runs per task) and its tails
    are normal, not Student's: with 3 to 10 seeds its 95% interval covers less than 95% (the calibration
    measures it). So each cell's bootstrap IQMs are spread about its observed IQM by
    ``sqrt(n / (n - 1)) * t(1 - level / 2, runs - tasks) / z(1 - level / 2)``, ``n`` the harmonic mean of
    its runs per task; a cell with one run of some task cannot be judged (NaN)."""
    from scipy import stats

    present = np.where(counts > 0, counts, np.nan)
    n = np.nanmin(present, axis=-1)
    harmonic = (counts > 0).sum(axis=-1) / np.nansum(1.0 / present, axis=-1)
    df = np.maximum(counts.sum(axis=-1) - (counts > 0).sum(axis=-1), 1)
    ratio = stats.t.ppf(1 - level / 2, df) / stats.norm.ppf(1 - level / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n >= 2, np.sqrt(harmonic / (harmonic - 1)) * ratio, np.nan)


def cell_iqms(cells: Mapping[str, np.ndarray], reps: int, seed: int, level: float = LEVEL
              ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Point IQM and ``(reps,)`` bootstrap IQMs of every cell (spread by :func:`small_sample_factor`; NaN
    where a cell cannot be judged), cells of equal task counts stacked together."""
    by_tasks: dict[int, dict[str, np.ndarray]] = {}
    for name, m in cells.items():
        by_tasks.setdefault(np.asarray(m).shape[1], {})[name] = m
    points, samples = {}, {}
    for group in by_tasks.values():
        stacked = stack(group)
        stats = bootstrap_statistics(stacked, (iqm,), reps, seed)[0]
        observed = iqm(stacked.data[:, :-1], stacked.counts)
        factor = small_sample_factor(stacked.counts, level)
        stats = observed[:, None] + (stats - observed[:, None]) * factor[:, None]
        for c, name in enumerate(stacked.names):
            points[name], samples[name] = float(observed[c]), stats[c]
    return points, samples


def decide_parts(cells: Mapping[str, np.ndarray], parts: Sequence[Part], level: float = LEVEL, reps: int = 2000,
                 seed: int = 0) -> pd.DataFrame:
    """One row per part: claim, part, detail, effect, low, high (the ``1 - level`` interval), relative (a
    difference's effect over its baseline's IQM), verdict, and ``strict_high`` (the upper bound at ``level / n``
    for the claim's Bonferroni step, filled by :func:`decide`)."""
    wanted = {c for p in parts for c in p.weights if c in cells}
    points, samples = cell_iqms({c: cells[c] for c in wanted}, reps, seed, level) if wanted else ({}, {})
    deciding = pd.Series([p.claim for p in parts if not p.detail]).value_counts().to_dict()
    rows = []
    for p in parts:
        row = {"claim": p.claim, "part": p.name, "detail": p.detail, "effect": np.nan, "low": np.nan,
               "high": np.nan, "relative": np.nan, "verdict": MISSING, "strict_high": np.nan}
        if p.weights and all(c in points for c in p.weights):
            effect = sum(w * points[c] for c, w in p.weights.items())
            stats = sum(w * samples[c] for c, w in p.weights.items())
            n = max(1, deciding.get(p.claim, 1))
            low, high, strict = np.percentile(stats, [50 * level, 100 - 50 * level, 100 - 50 * level / n])
            base = p.baseline
            relative = effect / points[base] if base is not None and points[base] else np.nan
            verdict = UNDECIDED if np.isnan(stats).any() else HOLDS if low > 0 else CONTRADICTED if high < 0 \
                else UNDECIDED  # NaN: a cell with one run of some task (no interval can be drawn from it)
            row.update(effect=effect, low=low, high=high, relative=relative, verdict=verdict, strict_high=strict)
        rows.append(row)
    return pd.DataFrame(rows, columns=[*PART_COLUMNS, "strict_high"])


def combine(parts: pd.DataFrame) -> pd.DataFrame:
    """One row per claim (in the order of ``parts``) from :func:`decide_parts`'s rows, by the rule above;
    effect, low and high are the claim's first deciding part's."""
    if parts.empty:
        return pd.DataFrame(columns=CLAIM_COLUMNS)
    t = parts.assign(deciding=~parts.detail.astype(bool))
    d = t[t.deciding]
    g = t.groupby("claim", sort=False)
    out = pd.DataFrame({"parts": g.size()})
    for name, verdict in (("holds", HOLDS), ("contradicted", CONTRADICTED), ("undecided", UNDECIDED),
                          ("missing", MISSING)):
        out[name] = g.verdict.agg(lambda x, w=verdict: int((x == w).sum()))
    dg = d.groupby("claim", sort=False)
    every_holds = dg.verdict.agg(lambda x: bool((x == HOLDS).all())).reindex(out.index, fill_value=False)
    any_missing = dg.verdict.agg(lambda x: bool((x == MISSING).any())).reindex(out.index, fill_value=True)
    contradicted = dg.strict_high.agg(lambda x: bool((x < 0).any())).reindex(out.index, fill_value=False)
    out["verdict"] = np.select([any_missing, every_holds, contradicted], [MISSING, HOLDS, CONTRADICTED], UNDECIDED)
    first = d.drop_duplicates("claim").set_index("claim").reindex(out.index)
    out["effect"], out["low"], out["high"] = first.effect, first.low, first.high
    return out.reset_index()[CLAIM_COLUMNS]


def decide(cells: Mapping[str, np.ndarray], parts: Sequence[Part], level: float = LEVEL, reps: int = 2000,
           seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(claims, parts)`` verdict tables of ``parts`` on the score matrices ``cells`` at ``level``."""
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1); got {level}")
    table = decide_parts(cells, parts, level, reps, seed)
    return combine(table), table.drop(columns="strict_high")


def look_level(level: float, waves: Sequence[int]) -> float:
    """The level of each look: ``level`` shared equally by the planned looks (Bonferroni)."""
    return level / len(waves)
