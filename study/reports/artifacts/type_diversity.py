"""The rethinking part's Finding 4: type diversity, single ops against their pairs under composing, sampling
and mixing fusion (the figure and the paper's fusion table)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from agent.augment.vocabulary import FUSION_OPS, abbreviation, title
from study.read import paper_cells
from study.read.paper_cells import PAIRS, SINGLES
from study.reports import style
from study.reports.artifact import artifact
from study.reports.paper import paper_csv, pm
from study.reports.render import Table, no_runs
from study.reports.selection import drawn_by


def _fusion_scores(ctx):
    data = ctx.data(ctx.study_name(ctx.current))
    scores = data.run_scores().merge(data.runs[["run_id", "op", "scheme", "ops"]], on="run_id")
    singles = scores[scores.run_id.isin(data.runs.run_id[drawn_by(data, SINGLES)])]
    singles = singles.assign(pair=singles.op.map(abbreviation))
    pairs = scores[scores.run_id.isin(data.runs.run_id[drawn_by(data, PAIRS)])].assign(pair=lambda d: d.ops)
    return data, singles, pairs


def _canonical(pair: str, order: list[str]) -> str:
    parts = pair.split("+")
    return "+".join(sorted(parts, key=lambda p: order.index(p) if p in order else len(order)))


def _pair_grid(pairs: pd.DataFrame, singles: pd.Series, order: list[str]) -> np.ndarray:
    """One scheme's mean final return per pair (``pairs``) in the lower triangle, a pair once, and the ops
    alone (``singles``, by abbreviation) on the diagonal; rows and columns in ``order``."""
    grid = np.full((len(order), len(order)), np.nan)
    for i, a in enumerate(order):
        if a in singles:
            grid[i, i] = singles[a]
    for pair, v in pairs.groupby("pair")["score"].mean().items():
        parts = pair.split("+")
        if len(parts) == 2 and all(p in order for p in parts):
            i, j = sorted((order.index(parts[0]), order.index(parts[1])), reverse=True)
            grid[i, j] = v
    return grid


@artifact("Results of Type Diversity", "figure", "fusion",
          "done runs of single ops and of every pair under composing, sampling and mixing fusion", finding=4,
          grid=(1, 3), panel=(4.4, 4.8), draws=paper_cells.TYPE_DIVERSITY)
def type_diversity(ctx, axes):
    data, singles, pairs = _fusion_scores(ctx)
    order = [abbreviation(o) for o in FUSION_OPS]
    diag = singles.groupby("pair")["score"].mean()
    used = set(singles.run_id)
    grids = {}
    for scheme in ("composing", "sampling", "mixing"):
        grids[scheme] = _pair_grid(pairs[pairs.scheme == scheme], diag, order)
        used |= set(pairs.loc[pairs.scheme == scheme, "run_id"])
    finite = [g[np.isfinite(g)] for g in grids.values()]
    values = np.concatenate(finite) if finite else np.array([])
    low, high = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    for ax, (scheme, grid) in zip(axes.flat, grids.items(), strict=True):
        im = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis", vmin=low, vmax=max(high, low + 1))
        ax.set_xticks(range(len(order)), order)
        ax.set_yticks(range(len(order)), order)
        ax.set_aspect("auto")  # an equal aspect would move the panel after tight_layout placed its ticks
        ax.tick_params(length=0)
        ax.spines[:].set_visible(False)
        for i in range(len(order)):
            for j in range(i + 1):
                if np.isfinite(grid[i, j]):
                    dark = (grid[i, j] - low) / max(high - low, 1e-9) < 0.6
                    ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center", fontsize=4.5,
                            color="white" if dark else "black")
        ax.set_title(f"{title(scheme)}-based fusion")
        if not np.isfinite(grid).any():
            no_runs(ax)
    # one colour scale for the three panels, so its bar is drawn once, beside the last
    # (in an inset of the last panel: tight_layout then keeps room for it and for every panel's ticks)
    axes[0, -1].figure.colorbar(im, cax=axes[0, -1].inset_axes([1.05, 0.0, 0.06, 1.0]),
                                 label="final return\n(mean over seeds)")
    return used


@artifact("table:fusion", "table", "fusion", "done runs of every pair under each fusion scheme", finding=4,
          draws=(PAIRS,))
def fusion_table(ctx):
    data, _, pairs = _fusion_scores(ctx)
    order = [abbreviation(o) for o in FUSION_OPS]
    paper = paper_csv("table_fusion_quadruped_run.csv")
    ours = (pairs.assign(pair=pairs.pair.map(lambda p: _canonical(p, order)))
            .groupby(["scheme", "pair"])["score"].agg(runs="count", mean="mean", std="std").reset_index())
    frame = paper.rename(columns={"mean": "paper_mean", "std": "paper_std"}).merge(ours, on=["scheme", "pair"],
                                                                                   how="left")
    extra = ours.merge(paper[["scheme", "pair"]], on=["scheme", "pair"], how="left", indicator=True)
    frame = pd.concat([frame, extra[extra._merge == "left_only"].drop(columns="_merge")], ignore_index=True)
    # (the paper's order first, then pairs or schemes it does not report)
    frame["runs"] = frame["runs"].fillna(0).astype(int)
    frame = frame[["scheme", "pair", "runs", "mean", "std", "paper_mean", "paper_std"]]
    display = pd.DataFrame({"scheme": frame.scheme, "pair": frame.pair, "runs": frame.runs,
                            "ours (mean ± std)": [pm(m, s, 1, 0) for m, s in
                                                  zip(frame["mean"], frame["std"], strict=True)],
                            "paper (mean ± std)": [pm(m, s, 1, 0) for m, s in
                                                   zip(frame.paper_mean, frame.paper_std, strict=True)]})
    budgets = ", ".join(style.frames(f) for f in sorted(set(pairs.frame)))
    note = ("Final return on the fusion study's task(s) (paper: Quadruped Run), mean ± std over seeds "
            "of each run's mean final evaluation return" + (f", at our runs' frame budget ({budgets} frames)."
                                                             if budgets else "."))
    return Table(frame, display, note=note), set(pairs.run_id)
