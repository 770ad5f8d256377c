"""Verdicts on claims: a pure, vectorised function of score matrices (no database, no files).

A claim is one or more *parts*; a part is a linear contrast of cells' IQMs, ``effect = sum_c w_c IQM(c)``, whose
sign the claim states (``effect > 0``): a difference (``{a: 1, b: -1}``), a slope over ordered levels, or the
mean of several differences. Its interval is the studentized (bootstrap-t) interval of the contrast over the
cells' stratified-bootstrap resamples (:func:`study.read.bootstrap.bootstrap_statistics`; cells resampled
independently, each task's runs among themselves), each IQM studentized by its own standard error
(:func:`study.read.bootstrap.iqm_variance`). The rule (docs/reports.md, "Claim verdicts"):

- a part HOLDS when its ``1 - level`` interval lies above 0, is CONTRADICTED when it lies below 0, else is
  UNDECIDED; so under no effect a part is wrongly decided at most at ``level`` (``level / 2`` each way);
- a claim HOLDS when each of its deciding parts HOLDS (an intersection-union test: its wrong-HOLDS rate is at
  most a part's), is CONTRADICTED when some deciding part lies below 0 at ``level / n`` (Bonferroni, the first
  step of Holm's procedure over the ``n`` parts: at least one rejection at family level ``level``), else is
  UNDECIDED; ``detail`` parts (e.g. per task) get verdicts of their own and are counted ("holds in k of n")
  but do not decide;
- a part without data is MISSING, and so is a claim with a missing deciding part.

Why studentized: with 3 to 10 seeds the percentile interval is too narrow (the bootstrap's spread is the
sample's ``(n - 1) / n`` and its tails are normal where the effect over its estimated standard error has
heavier ones); the bootstrap-t pivot cancels the first and draws the second from the data
(:func:`studentized_bounds`).
Cells are names into ``cells`` (``{name: (runs, tasks)}``, NaN-padded; cells of different task counts are
stacked apart). Many simulated studies are judged at once by naming their cells and parts apart (the
calibration does).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from study.read.bootstrap import bootstrap_statistics, iqm, iqm_variance, stack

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


def cell_iqms(cells: Mapping[str, np.ndarray], reps: int, seed: int) -> dict[str, np.ndarray]:
    """``{cell: (2, reps + 1)}``: row 0 the IQM, row 1 its variance (:func:`study.read.bootstrap.iqm_variance`),
    column 0 on the observed scores, then on each of ``reps`` stratified-bootstrap resamples; cells of equal
    task counts stacked together."""
    by_tasks: dict[int, dict[str, np.ndarray]] = {}
    for name, m in cells.items():
        by_tasks.setdefault(np.asarray(m).shape[1], {})[name] = m
    out = {}
    for group in by_tasks.values():
        stacked = stack(group)
        resampled = bootstrap_statistics(stacked, (iqm, iqm_variance), reps, seed)  # (2, cells, reps)
        observed = np.stack([iqm(stacked.data[:, :-1], stacked.counts),
                             iqm_variance(stacked.data[:, :-1], stacked.counts)])  # (2, cells)
        for c, name in enumerate(stacked.names):
            out[name] = np.concatenate([observed[:, c, None], resampled[:, c]], axis=1)
    return out


def studentized_bounds(effect: float, variance: float, resampled: np.ndarray, resampled_variance: np.ndarray,
                       tails: Sequence[float]) -> np.ndarray:
    """The bootstrap-t bounds ``effect - q_p(T*) se`` for each tail probability ``p`` of ``tails``: ``T* =
    (effect* - effect) / se*`` over the resamples, ``se`` the effect's standard error on the data. NaN where a
    variance is (a cell with one run of some task). A resample without spread (``se* = 0``, e.g. every
    score equal) is taken as having the data's smallest measurable one, so it widens, never narrows."""
    if np.isnan(variance) or np.isnan(resampled_variance).any():
        return np.full(len(tails), np.nan)
    se = np.sqrt(resampled_variance)
    floor = 1e-9 * max(1.0, abs(effect))
    t = (resampled - effect) / np.maximum(se, floor)
    # the (reps + 1) p-th ordered T* (Davison & Hinkley 1997, 5.2): numpy's default, the (reps - 1) p-th,
    # lies inside the tail and at 300 repetitions narrows a 95% interval to about 94.4%
    return effect - np.percentile(t, 100 * np.asarray(tails), method="weibull") * np.sqrt(variance)


def decide_parts(cells: Mapping[str, np.ndarray], parts: Sequence[Part], level: float = LEVEL, reps: int = 2000,
                 seed: int = 0) -> pd.DataFrame:
    """One row per part: claim, part, detail, effect, low, high (the ``1 - level`` interval), relative (a
    difference's effect over its baseline's IQM), verdict, and ``strict_high`` (the upper bound at ``level / n``
    for the claim's Bonferroni step, filled by :func:`decide`)."""
    wanted = {c for p in parts for c in p.weights if c in cells}
    got = cell_iqms({c: cells[c] for c in wanted}, reps, seed) if wanted else {}
    deciding = pd.Series([p.claim for p in parts if not p.detail]).value_counts().to_dict()
    rows = []
    for p in parts:
        row = {"claim": p.claim, "part": p.name, "detail": p.detail, "effect": np.nan, "low": np.nan,
               "high": np.nan, "relative": np.nan, "verdict": MISSING, "strict_high": np.nan}
        if p.weights and all(c in got for c in p.weights):
            value = sum(w * got[c][0] for c, w in p.weights.items())  # (reps + 1,): the data, then resamples
            variance = sum(w * w * got[c][1] for c, w in p.weights.items())  # cells are independent
            n = max(1, deciding.get(p.claim, 1))
            effect = float(value[0])
            low, high, strict = studentized_bounds(effect, variance[0], value[1:], variance[1:],
                                                   [1 - level / 2, level / 2, level / (2 * n)])
            base = p.baseline
            relative = effect / got[base][0, 0] if base is not None and got[base][0, 0] else np.nan
            verdict = HOLDS if low > 0 else CONTRADICTED if high < 0 else UNDECIDED  # NaN bounds: UNDECIDED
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
