"""The rethinking part: Motivation and Findings 1-4 (hardness, strength, spatial and type diversity),
with their appendix figures, PadResize's hardness and the hardness-strength relation."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

from agent.augment.vocabulary import FUSION_OPS, HD_OPS, abbreviation, cell_attributes, strength_unit, title
from study.reports import common as c
from study.reports import style
from study.reports.registry import Cells, artifact
from study.reports.render import Table, no_runs
from study.store import reading

FIXED_STRENGTH = 0.0
"""strength_range of a cell whose strength is one value (no strength diversity)."""
WITHOUT_DA = Cells("w/o DA (the gray line)", {"op": "none"})


def _fixed_hd(tasks: tuple[str, ...] = ()) -> Cells:
    return Cells("the three -HD ops, each at two fixed diversities (six operations), at 2+ strengths",
                 {"op": HD_OPS, "strength_range": FIXED_STRENGTH}, tasks=tasks, per=("op", "diversity"),
                 groups=6, levels=2)


@artifact("Motivation", "figure", "motivation", "done runs with and without augmentation (any tasks)",
          panel=(4.6, 3.4), draws=(WITHOUT_DA, Cells("PadCrop (DrQ-v2's DA)", {"op": "pad_crop"})))
def motivation(ctx, axes):
    sd = ctx.data(ctx.study_name(ctx.current))
    curves = c.curves_by(sd, ["op"], c.drawn(ctx, sd), normalise=True)
    ax = axes[0, 0]
    for op, g in curves.groupby("op"):
        c.plot_curve(ax, g, f"{title(op)} (n={g.runs.max()})", key=op)
    c.frames_axis(ax, "mean normalised return (return / 1000)")
    style.legend(ax)
    return set(sd.counted.run_id[c.drawn(ctx, sd).reindex(sd.counted.index, fill_value=False)])


def _diversity_label(d: float) -> str:
    return "∞" if math.isinf(d) else f"{d:g}"


def _fixed_groups(sd, where) -> list[tuple[str, float]]:
    """(op, diversity) of the fixed-diversity -HD cells, ops in the paper's order, unlimited D first."""
    groups = sd.runs.loc[where, ["op", "diversity"]].drop_duplicates()
    order = {op: i for i, op in enumerate(HD_OPS)}
    return sorted(((r.op, float(r.diversity)) for r in groups.itertuples()),
                  key=lambda g: (order.get(g[0], len(order)), -g[1] if not math.isnan(g[1]) else 0))


def _operation_title(op: str, diversity: float) -> str:
    """One of the Hardness figure's six operations: an op at fixed strength diversity and spatial D."""
    return f"{title(op)} (Strength D 0, Spatial D {_diversity_label(diversity)})"


@artifact("Hardness", "figure", "hardness", "done runs per -HD op, fixed diversity and strength, plus w/o DA runs",
          finding=1, grid=(2, 3), draws=(WITHOUT_DA, _fixed_hd()))
def hardness(ctx, axes):
    sd = ctx.data(ctx.study_name(ctx.current))
    baseline = c.iqm_by(ctx, sd, ["op"], c.drawn(ctx, sd, 0))
    where = c.drawn(ctx, sd, 1)
    groups = _fixed_groups(sd, where)
    results = [baseline]
    for ax, (op, d) in zip(axes.T.flat, groups, strict=False):  # columns: ops; rows: diversities
        res = c.iqm_by(ctx, sd, ["strength"], where & (sd.runs.op == op) & (sd.runs.diversity == d))
        results.append(res)
        ax.plot(res.strength, res.iqm, marker=style.marker(op), color=style.color(op), label=title(op),
                gid=op)
        ax.fill_between(res.strength.astype(float), res.low.astype(float), res.high.astype(float), alpha=0.2,
                        color=style.color(op))
        if len(baseline):
            ax.axhline(baseline.iqm.iloc[0], color=style.WITHOUT_DA_GREY, lw=1.5, label="w/o DA", gid="none")
        ax.set_title(_operation_title(op, d))
        ax.set_xlabel(f"strength (hardness), {strength_unit(op)}")
        ax.set_xticks(sorted(res.strength.astype(float).unique()))
        ax.set_ylabel(c.IQM_LABEL)
        ax.grid(alpha=0.3)
    for ax in list(axes.T.flat)[len(groups):]:
        no_runs(ax, "an -HD op at fixed diversity")
    style.share_y(axes.flat)
    style.figure_legend(axes.flat)
    return c.used(*results)


def _appendix_hardness(ctx, axes):
    """One row per operation (op x fixed diversity): training curves per strength, final return vs strength,
    on the task the artifact declares (its ``draws``)."""
    sd = ctx.data(ctx.study_name(ctx.current))
    where = c.drawn(ctx, sd)
    scores = sd.run_scores()
    used = set()
    groups = _fixed_groups(sd, where)
    for row, (op, d) in enumerate(groups[:axes.shape[0]]):
        left, right = axes[row, 0], axes[row, 1]
        sel = where & (sd.runs.op == op) & (sd.runs.diversity == d)
        curves = c.curves_by(sd, ["strength"], sel)
        shades = style.level_colors(list(curves.strength.unique()))
        for level, g in curves.groupby("strength"):
            c.plot_curve(left, g, f"strength {level:g}", color=shades.get(level))
        c.frames_axis(left)
        short = f"{title(op)}, Spatial D {_diversity_label(d)}"  # (the task is the figure's; Strength D is 0)
        left.set_title(f"{short}: training curves")
        mine = scores.merge(sd.runs.loc[sel, ["run_id", "strength"]], on="run_id")
        if mine.empty:
            no_runs(left)
            no_runs(right)
            continue
        agg = mine.groupby("strength")["score"].agg(["mean", "std"]).reset_index()
        right.errorbar(agg["strength"], agg["mean"], yerr=agg["std"].fillna(0), marker=style.marker(op),
                       color=style.color(op), capsize=3)
        right.set_xticks(sorted(agg["strength"].astype(float)))  # the grid's strength levels
        right.set_xlabel(f"strength (hardness), {strength_unit(op)}")
        right.set_ylabel("final return (mean ± std over seeds)")
        right.set_title(f"{short}: final performance")
        right.grid(alpha=0.3)
        used |= set(mine.run_id)
    for row in range(len(groups), axes.shape[0]):
        no_runs(axes[row, 0])
        no_runs(axes[row, 1])
    style.share_y(axes[:, 0])  # every row's curves on one return scale, every row's finals on another
    style.share_y(axes[:, 1])
    style.figure_legend(axes[:, 0], ncol=6)  # the strength levels, the same in every row
    return used


for _key, _task in c.PAPER_TASKS.items():
    artifact(f"fig:hardness_{_key}", "figure", "hardness", f"done runs of the HD ops on {_task}",
             finding=1, grid=(6, 2), panel=(5.0, 2.6), draws=(_fixed_hd((_task,)),))(_appendix_hardness)


def _ranges(tasks: tuple[str, ...] = ()) -> Cells:
    return Cells("the three -HD ops, each at two fixed spatial diversities (six operations), at 2+ strength ranges",
                 {"op": HD_OPS}, tasks=tasks, per=("op", "diversity"), groups=6, levels=2)


RANGE_LABEL = "strength range hi - lo (strength diversity)"
D_STYLES = ("-", "--", "-.", ":")
"""Line styles of the spatial diversities in one panel (unlimited first, then the limited D in decreasing order)."""


@artifact("Strength Diversity", "figure", "strength",
          "done runs per op, spatial diversity and strength range (constant mean), plus w/o DA runs",
          finding=2, grid=(1, 3), draws=(WITHOUT_DA, _ranges()))
def strength_diversity(ctx, axes):
    """One panel per -HD op: IQM vs strength range, one line per spatial diversity (Spatial D inf and 4: Finding 2's
    "particularly when the individual DA's spatial diversity is constrained"), the gray line w/o DA."""
    sd = ctx.data(ctx.study_name(ctx.current))
    baseline = c.iqm_by(ctx, sd, ["op"], c.drawn(ctx, sd, 0))
    where = c.drawn(ctx, sd, 1)
    groups = _fixed_groups(sd, where)
    results = [baseline]
    for ax, op in zip(axes.flat, HD_OPS, strict=True):
        levels = [d for o, d in groups if o == op]
        for d, ls in zip(levels, D_STYLES, strict=False):
            res = c.iqm_by(ctx, sd, ["strength_range"], where & (sd.runs.op == op) & (sd.runs.diversity == d))
            results.append(res)
            label = f"{title(op)}, Spatial D {_diversity_label(d)}"
            ax.plot(res.strength_range, res.iqm, marker=style.marker(op), color=style.color(op), ls=ls, label=label,
                    gid=f"{op} D={_diversity_label(d)}")
            ax.fill_between(res.strength_range.astype(float), res.low.astype(float), res.high.astype(float),
                            alpha=0.15, color=style.color(op))
            ax.set_xticks(sorted(res.strength_range.astype(float).unique()))
        if len(baseline):
            ax.axhline(baseline.iqm.iloc[0], color=style.WITHOUT_DA_GREY, lw=1.5, label="w/o DA", gid="none")
        ax.set_title(title(op))
        ax.set_xlabel(RANGE_LABEL)
        ax.set_ylabel(c.IQM_LABEL)
        ax.grid(alpha=0.3)
        if not levels:
            no_runs(ax, "an -HD op at a fixed spatial diversity")
    style.share_y(axes.flat)
    style.figure_legend(axes.flat, ncol=3)  # long entries (op, Spatial D): three fit the print width
    return c.used(*results)


def _iqm_panels(ctx, axes, by: list[str], xlabel: str):
    """One IQM panel per HD op of the current study, grouped ``by``: (every op's result, [(ax, result)] with data)."""
    sd = ctx.data(ctx.study_name(ctx.current))
    where = c.drawn(ctx, sd)
    results, drawn = [], []
    for ax, op in zip(axes.flat, HD_OPS, strict=True):
        res = c.iqm_by(ctx, sd, by, where & (sd.runs.op == op))
        res.attrs["op"] = op
        results.append(res)
        ax.set_title(title(op))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(c.IQM_LABEL)
        ax.grid(alpha=0.3)
        if res.empty:
            no_runs(ax)
        else:
            drawn.append((ax, res))
    return results, drawn


@artifact("fig:strength_diversity", "figure", "strength", "done runs per op, spatial diversity and strength range on "
          "the three tasks", finding=2, grid=(6, 2), panel=(5.0, 2.6), draws=(_ranges(tuple(c.PAPER_TASKS.values())),))
def strength_diversity_curves(ctx, axes):
    """One row per operation (op x Spatial D, as the hardness figures): the training curves per strength range
    (normalised return, over the three tasks), and the final IQM vs strength range."""
    sd = ctx.data(ctx.study_name(ctx.current))
    where = c.drawn(ctx, sd)
    groups = _fixed_groups(sd, where)
    results = []
    for row, (op, d) in enumerate(groups[:axes.shape[0]]):
        left, right = axes[row, 0], axes[row, 1]
        sel = where & (sd.runs.op == op) & (sd.runs.diversity == d)
        short = f"{title(op)}, Spatial D {_diversity_label(d)}"
        curves = c.curves_by(sd, ["strength_range", "strength_lo", "strength_hi"], sel, normalise=True)
        shades = style.level_colors(list(curves.strength_range.unique()))
        for (r, lo, hi), g in curves.groupby(["strength_range", "strength_lo", "strength_hi"]):
            c.plot_curve(left, g, f"[{lo:g}, {hi:g}]", color=shades.get(r))
        c.frames_axis(left, "mean normalised return (return / 1000)")
        left.set_title(f"{short}: training curves", gid=f"{op} D={_diversity_label(d)}")
        res = c.iqm_by(ctx, sd, ["strength_range"], sel)
        results.append(res)
        if res.empty:
            no_runs(left)
            no_runs(right)
            continue
        right.plot(res.strength_range, res.iqm, marker=style.marker(op), color=style.color(op))
        right.fill_between(res.strength_range.astype(float), res.low.astype(float), res.high.astype(float),
                           alpha=0.2, color=style.color(op))
        right.set_xticks(sorted(res.strength_range.astype(float).unique()))
        right.set_xlabel(RANGE_LABEL)
        right.set_ylabel(c.IQM_LABEL)
        right.set_title(f"{short}: final performance")
        right.grid(alpha=0.3)
    for row in range(len(groups), axes.shape[0]):
        no_runs(axes[row, 0])
        no_runs(axes[row, 1])
    style.share_y(axes[:, 0])
    style.share_y(axes[:, 1])
    style.figure_legend(axes[:, 0], ncol=5)  # the strength ranges, the same in every row
    return c.used(*results)


def _spatial(tasks: tuple[str, ...] = ()) -> Cells:
    return Cells("the three -HD ops at 2+ spatial diversities D, at each strength", {"op": HD_OPS}, tasks=tasks,
                 per=("op", "strength"), groups=3, levels=2)


@artifact("Spatial Diversity", "figure", "spatial", "done runs per op, strength (hardness) and D", finding=3,
          grid=(1, 3), draws=(_spatial(),))
def spatial_diversity(ctx, axes):
    results, drawn = _iqm_panels(ctx, axes, ["strength", "diversity"], "spatial diversity D (parameter sets)")
    for ax, res in drawn:
        shades = style.level_colors(list(res.strength.unique()))
        for strength, g in res.groupby("strength"):
            x = c.d_positions(g.diversity.astype(float))
            ax.plot(x, g.iqm, marker="o", label=f"hardness {strength:g}", color=shades.get(strength))
            ax.fill_between(x, g.low.astype(float), g.high.astype(float), alpha=0.15, color=shades.get(strength))
        c.d_ticks(ax, list(res.diversity.astype(float)))
    style.figure_legend(axes.flat, ncol=3)  # the strength levels, the same in every panel
    style.share_y(axes.flat)
    return c.used(*results)


def _spatial_task(ctx, axes, key):
    """Rows: three ops; columns: curves per D at each of up to three strengths, then final return vs D."""
    sd = ctx.data(ctx.study_name(ctx.current))
    task = c.PAPER_TASKS[key]
    drawn = c.drawn(ctx, sd)
    used = set()
    scores = sd.run_scores().merge(sd.runs.loc[drawn, ["run_id", "op", "strength", "diversity"]], on="run_id")
    for row, op in enumerate(HD_OPS):
        where = drawn & (sd.runs.task == task) & (sd.runs.op == op)
        strengths = sorted(sd.runs.loc[where, "strength"].dropna().unique())[:3]
        for col in range(3):
            ax = axes[row, col]
            c.frames_axis(ax)
            if col >= len(strengths):
                ax.set_title(f"{title(op)} on {task}")
                no_runs(ax)
                continue
            curves = c.curves_by(sd, ["diversity"], where & (sd.runs.strength == strengths[col]))
            shades = style.level_colors(list(curves.diversity.unique()))
            for d, g in curves.groupby("diversity"):
                c.plot_curve(ax, g, f"D={'∞' if math.isinf(d) else f'{d:g}'}", color=shades.get(d))
            ax.set_title(f"{title(op)}, hardness {strengths[col]:g}")
            if curves.empty:
                no_runs(ax)
        ax = axes[row, 3]
        s = scores[(scores.task == task) & (scores.op == op)]
        ax.set_title(f"{title(op)}: final return")
        ax.set_xlabel("spatial diversity D")
        ax.set_ylabel("mean ± std over seeds")
        ax.grid(alpha=0.3)
        if s.empty:
            no_runs(ax)
            continue
        shades = style.level_colors(list(s.strength.unique()))
        for strength, g in s.groupby("strength"):
            agg = g.groupby("diversity")["score"].agg(["mean", "std"]).reset_index()
            ax.errorbar(c.d_positions(agg.diversity), agg["mean"], yerr=agg["std"].fillna(0), marker="o", capsize=3,
                        label=f"hardness {strength:g}", color=shades.get(strength))
        c.d_ticks(ax, list(s.diversity))
        style.share_y(axes[row, :3])
        used |= set(s.run_id)
    # One legend: the D levels of the curves (a row), then the strengths of the right column (a row)
    levels = sd.runs.loc[drawn & (sd.runs.task == task), "diversity"].nunique()
    style.figure_legend(axes.flat, ncol=max(levels, 3))
    return used


for _key in c.PAPER_TASKS:
    artifact(f"fig:spatial_{_key}", "figure", "spatial", f"done runs per op, strength and D on {c.PAPER_TASKS[_key]}",
             finding=3, grid=(3, 4), panel=(4.0, 2.9), draws=(_spatial((c.PAPER_TASKS[_key],)),))(lambda ctx, axes, _key=_key: _spatial_task(ctx, axes, _key))


SINGLES = Cells("the six operations alone", {"scheme": None, "op": FUSION_OPS}, groups=6)
PAIRS = Cells("pairs of the six under composing, sampling and mixing",
              {"scheme": ("composing", "sampling", "mixing"), "ops": lambda v: isinstance(v, str) and v.count("+") == 1},
              per=("scheme",), groups=3, levels=2)


def _fusion_scores(ctx):
    sd = ctx.data(ctx.study_name(ctx.current))
    scores = sd.run_scores().merge(sd.runs[["run_id", "op", "scheme", "ops"]], on="run_id")
    singles = scores[scores.run_id.isin(sd.runs.run_id[c.drawn_by(sd, SINGLES)])]
    singles = singles.assign(pair=singles.op.map(abbreviation))
    pairs = scores[scores.run_id.isin(sd.runs.run_id[c.drawn_by(sd, PAIRS)])].assign(pair=lambda d: d.ops)
    return sd, singles, pairs


def _canonical(pair: str, order: list[str]) -> str:
    parts = pair.split("+")
    return "+".join(sorted(parts, key=lambda p: order.index(p) if p in order else len(order)))


@artifact("Results of Type Diversity", "figure", "fusion",
          "done runs of single ops and of every pair under composing, sampling and mixing fusion", finding=4,
          grid=(1, 3), panel=(4.4, 4.8), draws=(SINGLES, PAIRS))
def type_diversity(ctx, axes):
    sd, singles, pairs = _fusion_scores(ctx)
    order = [abbreviation(o) for o in FUSION_OPS]
    diag = singles.groupby("pair")["score"].mean()
    used = set(singles.run_id)
    grids = {}
    for scheme in ("composing", "sampling", "mixing"):
        grid = np.full((len(order), len(order)), np.nan)  # lower triangle: a pair once, singles on the diagonal
        mean = pairs[pairs.scheme == scheme].groupby("pair")["score"].mean()
        for i, a in enumerate(order):
            if a in diag:
                grid[i, i] = diag[a]
        for pair, v in mean.items():
            parts = pair.split("+")
            if len(parts) == 2 and all(p in order for p in parts):
                i, j = sorted((order.index(parts[0]), order.index(parts[1])), reverse=True)
                grid[i, j] = v
        grids[scheme] = grid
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
    sd, _, pairs = _fusion_scores(ctx)
    order = [abbreviation(o) for o in FUSION_OPS]
    paper = c.paper_csv("table_fusion_quadruped_run.csv")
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
                            "ours (mean ± std)": [c.pm(m, s, 1, 0) for m, s in
                                                  zip(frame["mean"], frame["std"], strict=True)],
                            "paper (mean ± std)": [c.pm(m, s, 1, 0) for m, s in
                                                   zip(frame.paper_mean, frame.paper_std, strict=True)]})
    budgets = ", ".join(style.frames(f) for f in sorted(set(pairs.frame)))
    note = ("Final return on the fusion study's task(s) (paper: Quadruped Run), mean ± std over seeds "
            "of each run's mean final evaluation return" + (f", at our runs' frame budget ({budgets} frames)."
                                                             if budgets else "."))
    return Table(frame, display, note=note), set(pairs.run_id)


def probe_hardness(ctx, study: str) -> pd.DataFrame:
    """Per probed policy run and probe augmentation: hardness = R(pi, M) / R(pi, M_aug).

    R(pi, M) is the run's probe return under ``none`` when probed, else its own final evaluation.
    Only the policies the current artifact draws (its ``draws``, e.g. w/o DA) and the probe augmentations
    it declares (its ``probes``) are kept. Columns: run_id, op, strength, hardness, and the probe
    augmentation's cell attributes.
    """
    sd = ctx.data(study)
    policies = sd.counted.run_id[c.drawn(ctx, sd).reindex(sd.counted.index, fill_value=False)]
    probes = reading.probes(ctx.store, study, list(policies))
    cols = ["run_id", "op", "strength", "hardness"]
    if probes.empty:
        return pd.DataFrame(columns=cols)
    probes["spec"] = probes.op_spec.map(lambda v: json.dumps(v, sort_keys=True))
    mean = probes.groupby(["run_id", "spec"], as_index=False)["return"].mean()
    specs = {k: json.loads(k) for k in mean.spec.unique()}
    attrs = pd.DataFrame([cell_attributes(specs[k]) for k in mean.spec], index=mean.index)
    mean = pd.concat([mean, attrs], axis=1)
    clean = mean[mean.op == "none"].groupby("run_id")["return"].mean()
    clean = clean.combine_first(sd.run_scores().set_index("run_id")["score"])
    declared = pd.Series(False, index=mean.index)
    for cells in ctx.current.probes:
        declared |= cells.mask(mean)
    aug = mean[declared & (mean.op != "none")].copy()
    aug["hardness"] = aug.run_id.map(clean) / aug["return"].replace(0, np.nan)
    return aug.dropna(subset=["hardness"]).drop(columns=["spec", "return"])


@artifact("PadResize", "figure", "hardness_probe",
          "left: the augmentation library; right: probe_results of no-DA policies under pad_crop and rand_pr",
          grid=(1, 2), panel=(5.0, 3.6), draws=(Cells("w/o DA policies (probed)", {"op": "none"}),),
          probes=(Cells("PadCrop, pad 4", {"op": "pad_crop", "strength": 4.0}),
                  Cells("PadResize, strength 16", {"op": ("rand_pr", "pad_resize_hd"), "strength": 16.0})))
def pad_resize(ctx, axes):
    from study.reports.illustrations import draw_op_samples

    draw_op_samples(axes[0, 0], {"name": "rand_pr", "strength": 16}, n=4,
                    title="Random PadResize (strength 16): the frame, then 4 samples")
    ax = axes[0, 1]
    sel = probe_hardness(ctx, ctx.study_name(ctx.current))
    ax.set_title("Hardness on Cartpole Balance (lower is better)")
    ax.set_ylabel("hardness R(π, M) / R(π, M_aug)")
    if sel.empty:
        no_runs(ax, "probe_results: pad_crop pad 4, rand_pr strength 16")
        return set()
    agg = sel.groupby("op")["hardness"].agg(["mean", "std", "count"]).reset_index()
    labels = [f"{title(o)}\n(n={n})" for o, n in zip(agg.op, agg["count"], strict=True)]
    ax.bar(labels, agg["mean"], yerr=agg["std"].fillna(0), capsize=4, color=[style.color(o) for o in agg.op])
    ax.axhline(1.0, color=style.WITHOUT_DA_GREY, lw=1, ls="--")
    return set(sel.run_id)


@artifact("Hardness and Strength", "figure", "hardness_probe",
          "probe_results of no-DA policies over a range of strengths per op", grid=(1, 3),
          draws=(Cells("w/o DA policies (probed)", {"op": "none"}),),
          probes=(Cells("the three -HD ops at 2+ strengths", {"op": HD_OPS}, per=("op",), groups=3, levels=2),))
def hardness_and_strength(ctx, axes):
    h = probe_hardness(ctx, ctx.study_name(ctx.current))
    for ax, op in zip(axes.flat, HD_OPS, strict=True):
        g = h[h.op == op]
        ax.set_title(title(op))
        ax.set_xlabel(f"strength, {strength_unit(op)}")
        ax.set_ylabel("hardness R(π, M) / R(π, M_aug)")
        ax.grid(alpha=0.3)
        if g.empty:
            no_runs(ax)
            continue
        agg = g.groupby("strength")["hardness"].agg(["mean", "std"]).reset_index()
        ax.errorbar(agg.strength, agg["mean"], yerr=agg["std"].fillna(0), fmt="o", capsize=3)
        if len(agg) >= 2:
            slope, intercept = np.polyfit(g.strength, g.hardness, 1)
            r = np.corrcoef(g.strength, g.hardness)[0, 1]
            xs = np.linspace(agg.strength.min(), agg.strength.max(), 20)
            ax.plot(xs, slope * xs + intercept, "--", color="C3", label=f"linear fit, r = {r:.3f}")
            ax.legend()
    return set(h.run_id)
