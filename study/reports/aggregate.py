"""rliable's standard figures for every cell of a study (``study report aggregate S``): the four
aggregate metrics (median, IQM, mean, optimality gap) with 95% stratified-bootstrap intervals, performance
profiles, and each cell's probability of improvement over the study's baseline (w/o DA where the study has
it, else its first cell).

Scores are ``(runs, tasks)`` matrices of normalised final scores (return / 1000), as every artifact reads
them (:func:`study.read.study_data.matrix`, the report's ``--protocol``). rliable's estimators need as many runs
on every task: with ``--bootstrap rliable`` a cell with unequal runs per task is left out, and the table says so;
the vectorised estimator (:mod:`study.read.bootstrap`, the default) resamples each task's runs on their own.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from agent.errors import ConfigError
from study.read import bootstrap
from study.read.stats import SCORE_SCALE, is_ragged, probability_of_improvement, seeded_global_numpy
from study.read.study_data import matrix
from study.reports import style
from study.reports.formats import FLOAT_FORMAT, to_markdown
from study.reports.render import SIMULATED, SIMULATED_COLOR, Context, lay_out, save_checked

METRICS = bootstrap.METRICS
LEGEND_CELLS = 10
"""Up to this many cells, the performance profiles have a legend of their own."""


def _rliable_aggregates(scores: np.ndarray) -> np.ndarray:
    """The four metrics of one ``(runs, tasks)`` matrix through rliable's own functions (gap below a score of 1)."""
    from rliable import metrics

    return np.array([metrics.aggregate_median(scores), metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores),
                     metrics.aggregate_optimality_gap(scores)])


def _rows(est: dict[str, np.ndarray]) -> pd.DataFrame:
    rows = [{"cell": cell, "metric": name, "value": float(e[0, i]), "low": float(e[1, i]), "high": float(e[2, i])}
            for cell, e in sorted(est.items()) for i, name in enumerate(METRICS)]
    return pd.DataFrame(rows, columns=["cell", "metric", "value", "low", "high"])


def estimates(score_dict: dict[str, np.ndarray], reps: int, seed: int, method: str = "vectorised") -> pd.DataFrame:
    """Per cell and metric: the point estimate and its 95% stratified-bootstrap interval. Columns: cell, metric,
    value, low, high. ``vectorised``: every cell and metric in one pass (:mod:`study.read.bootstrap`);
    ``rliable``: ``rliable.library.get_interval_estimates`` per cell (rectangular matrices only). Either way each
    cell is drawn with its own seeded RNG, so adding a cell moves no other's interval."""
    if method == "vectorised":
        return _rows(bootstrap.aggregate_intervals(score_dict, reps, seed))
    if method != "rliable":
        raise ValueError(f"unknown bootstrap method {method!r}; valid: vectorised, rliable")
    # imported where used: rliable's library imports arch, a second of every report's start
    from rliable import library as rly

    est = {}
    for cell in sorted(score_dict):
        with seeded_global_numpy(seed), warnings.catch_warnings():  # rliable draws from numpy's global RNG
            warnings.simplefilter("ignore", FutureWarning)
            points, intervals = rly.get_interval_estimates({cell: score_dict[cell]}, _rliable_aggregates, reps=reps,
                                                           random_state=np.random.RandomState(seed))
        est[cell] = np.vstack([points[cell][None], intervals[cell]])
    return _rows(est)


def improvements(scores: dict[str, np.ndarray], base: str | None, reps: int, seed: int,
                 method: str = "vectorised") -> pd.DataFrame:
    """Each cell's probability of improvement over ``base`` (same tasks), with its 95% interval. Columns as
    :func:`estimates`."""
    pairs = {cell: (scores[cell], scores[base]) for cell in sorted(scores)
             if base is not None and cell != base and scores[cell].shape[1] == scores[base].shape[1]}
    if method == "vectorised":
        est = bootstrap.improvement_intervals(pairs, reps, seed)
    else:
        est = {cell: probability_of_improvement(x, y, reps=reps, seed=seed, method=method)
               for cell, (x, y) in pairs.items()}
    rows = [{"cell": cell, "metric": f"P(cell > {base})", "value": p, "low": lo, "high": hi}
            for cell, (p, lo, hi) in est.items()]
    return pd.DataFrame(rows, columns=["cell", "metric", "value", "low", "high"])


def score_matrices(ctx: Context, study: str) -> tuple[dict[str, np.ndarray], dict[str, str], list[str]]:
    """Score matrices of the study's cells the estimator takes, each cell's method key, and the cells left out:
    with ``--bootstrap rliable``, those with unequal runs per task (rliable cannot resample them); the
    vectorised estimator takes every cell (NaN-padded, each task's runs resampled on their own)."""
    data = ctx.data(study)
    if data.runs.empty:
        known = ctx.store.studies()
        raise ConfigError(f"no study {study!r} in {ctx.store.url}; studies there: {', '.join(known) or '(none)'}")
    scores, ragged = {}, []
    for cell, finals in data.finals.groupby("cell"):
        m = matrix(finals, ctx.protocol) / SCORE_SCALE["dmc"]
        if m.size == 0:
            continue
        if ctx.bootstrap == "rliable" and is_ragged(m):
            ragged.append(cell)
        else:
            scores[cell] = m
    runs = data.runs.drop_duplicates("cell").set_index("cell")
    keys = {cell: style.key(runs.op.get(cell), runs.scheme.get(cell), runs.published.get(cell)) for cell in scores}
    return scores, keys, ragged


def baseline(keys: dict[str, str]) -> str | None:
    without = [cell for cell, k in keys.items() if k == "none"]
    return (without or sorted(keys) or [None])[0]


def write(ctx: Context, study: str, out: Path) -> list[Path]:
    """``aggregate.png/.pdf`` (metrics, profiles, improvement) and ``aggregate.csv/.md`` of ``study``."""
    scores, keys, ragged = score_matrices(ctx, study)
    out.mkdir(parents=True, exist_ok=True)
    est = estimates(scores, ctx.reps, ctx.seed, ctx.bootstrap)
    base = baseline(keys)
    improvement = improvements(scores, base, ctx.reps, ctx.seed, ctx.bootstrap)
    table = pd.concat([est, improvement], ignore_index=True) if len(improvement) else est
    table.to_csv(out / "aggregate.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    note = (f"rliable's aggregate metrics of normalised final scores (return / 1000) over runs x tasks, protocol "
            f"{ctx.protocol}, 95% stratified-bootstrap intervals ({ctx.bootstrap}, {ctx.reps} repetitions, seed {ctx.seed}); "
            f"a task with fewer runs is resampled on its own; lower "
            f"optimality gap is better. Probability of improvement over {base}, averaged over tasks.")
    if ragged:
        note += f" Left out (unequal runs per task, which rliable cannot resample): {', '.join(ragged)}."
    (out / "aggregate.md").write_text(f"# {study}: aggregate metrics\n\n{note}\n\n"
                                      + (to_markdown(table) if len(table) else "no runs yet\n"))
    fig = _figure(scores, keys, est, improvement, base)
    notes = [(SIMULATED, SIMULATED_COLOR)] if ctx.data(study).simulated else []
    lay_out(fig, f"{study}: aggregate metrics with 95% intervals (rliable)", notes=notes)
    return [out / "aggregate.csv", out / "aggregate.md", *save_checked(ctx, fig, out / "aggregate")]


def _figure(scores, keys, est: pd.DataFrame, improvement: pd.DataFrame, base):
    """The four metrics' intervals in a row (a row per cell), below them the performance profiles and the
    probability of improvement (not laid out: :func:`study.reports.render.lay_out`)."""
    cells = sorted(scores, key=lambda c: (style.rank(keys[c]), c))
    names = [style.short_label(c) for c in cells]
    height = max(1.6, 0.12 * len(cells) + 0.9)  # inches at print size: a row per cell in the interval plots
    lower = max(2.4, height)
    # Two grids of panels (tight_layout lays out one): the metrics share their cells' labels, the probability of
    # improvement has its own
    fig = plt.figure(figsize=(style.TEXT_WIDTH_IN, height + lower), layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=(height, lower))
    colours = _colours(cells, keys)
    for i, (ax, name) in enumerate(zip(top.subplots(1, 4, sharey=True), METRICS, strict=True)):
        rows = est[est.metric == name].set_index("cell")  # rliable's interval plot: a row per cell
        for y, cell in enumerate(cells):
            if cell in rows.index:
                r = rows.loc[cell]
                ax.barh(y, max(r.high - r.low, 1e-3), left=r.low, height=0.6, color=colours[cell], alpha=0.75)
                ax.plot([r.value, r.value], [y - 0.3, y + 0.3], color="black", lw=1.2)
        if i == 0:
            ax.set_yticks(range(len(cells)), names, fontsize=5.5)
            ax.invert_yaxis()
        ax.set_title(name)
        ax.set_xlabel("normalised score" + ("\n(lower is better)" if name == "Optimality gap" else ""))
        ax.grid(alpha=0.3, axis="x")
    profile, poi = bottom.subplots(1, 2)
    taus = np.linspace(0, 1, 101)
    profiles = bootstrap.performance_profiles(scores, taus)
    for cell, label in zip(cells, names, strict=True):
        profile.plot(taus, profiles[cell], color=colours[cell], lw=1.3, label=label)
    profile.set_xlabel("normalised score τ (return / 1000)")
    profile.set_ylabel("fraction of runs with score > τ")
    profile.grid(alpha=0.3)
    if len(cells) <= LEGEND_CELLS:
        profile.set_title("Performance profiles")
        style.legend(profile)
    else:  # a legend of dozens of cells would crowd out the curves; the intervals above name each colour
        profile.set_title("Performance profiles (colours as above)")
    if len(improvement):
        imp = improvement.set_index("cell").reindex([c for c in cells if c in set(improvement.cell)])
        for y, (cell, r) in enumerate(imp.iterrows()):
            poi.barh(y, max(r.high - r.low, 1e-3), left=r.low, height=0.6, color=colours[cell], alpha=0.75)
            poi.plot([r.value, r.value], [y - 0.3, y + 0.3], color="black", lw=1.2)
        poi.set_yticks(range(len(imp)), [style.short_label(c) for c in imp.index], fontsize=5.5)
        poi.axvline(0.5, color=style.WITHOUT_DA_GREY, ls="--", lw=1)
        poi.invert_yaxis()
    poi.set_xlabel(f"P(cell > {style.short_label(base)})" if base else "probability of improvement")
    poi.set_title("Probability of improvement")
    poi.grid(alpha=0.3, axis="x")
    return fig


def _colours(cells: list[str], keys: dict[str, str]) -> dict[str, str]:
    """The method's colour where a study's cells are distinct methods, else one colour per cell."""
    if len({keys[c] for c in cells}) == len(cells):
        return {c: style.color(keys[c]) for c in cells}
    return {c: look["color"] for c, look in style.cell_looks(cells).items()}
