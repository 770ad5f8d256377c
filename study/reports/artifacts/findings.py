"""The rethinking part: Motivation and Findings 1-3 (hardness, strength and spatial diversity), with their
appendix figures. Finding 4 (type diversity): :mod:`study.reports.artifacts.type_diversity`; the hardness
probes: :mod:`study.reports.artifacts.hardness_probes`."""

from __future__ import annotations

import math

from agent.augment.vocabulary import HD_OPS, strength_unit, title
from study.read import paper_cells
from study.read.cells import Cells
from study.read.paper_cells import WITHOUT_DA
from study.reports import style
from study.reports.artifact import artifact
from study.reports.curves import curves_by, frames_axis, plot_curve
from study.reports.diversity_axis import d_positions, d_ticks
from study.reports.iqm import IQM_LABEL, iqm_by
from study.reports.paper import PAPER_TASKS
from study.reports.render import no_runs
from study.reports.selection import drawn, used


@artifact("Motivation", "figure", "motivation", "done runs with and without augmentation (any tasks)",
          panel=(4.6, 3.4), draws=(WITHOUT_DA, Cells("PadCrop (DrQ-v2's DA)", {"op": "pad_crop"})))
def motivation(ctx, axes):
    data = ctx.data(ctx.study_name(ctx.current))
    curves = curves_by(data, ["op"], drawn(ctx, data), normalise=True)
    ax = axes[0, 0]
    for op, g in curves.groupby("op"):
        plot_curve(ax, g, f"{title(op)} (n={g.runs.max()})", key=op)
    frames_axis(ax, "mean normalised return (return / 1000)")
    style.legend(ax)
    return set(data.counted.run_id[drawn(ctx, data).reindex(data.counted.index, fill_value=False)])


def _diversity_label(d: float) -> str:
    return "∞" if math.isinf(d) else f"{d:g}"


def _fixed_groups(data, where) -> list[tuple[str, float]]:
    """(op, diversity) of the fixed-diversity -HD cells, ops in the paper's order, unlimited D first."""
    groups = data.runs.loc[where, ["op", "diversity"]].drop_duplicates()
    order = {op: i for i, op in enumerate(HD_OPS)}
    return sorted(((r.op, float(r.diversity)) for r in groups.itertuples()),
                  key=lambda g: (order.get(g[0], len(order)), -g[1] if not math.isnan(g[1]) else 0))


def _operation_title(op: str, diversity: float) -> str:
    """One of the Hardness figure's six operations: an op at fixed strength diversity and spatial D."""
    return f"{title(op)} (Strength D 0, Spatial D {_diversity_label(diversity)})"


@artifact("Hardness", "figure", "hardness", "done runs per -HD op, fixed diversity and strength, plus w/o DA runs",
          finding=1, grid=(2, 3), draws=paper_cells.HARDNESS)
def hardness(ctx, axes):
    data = ctx.data(ctx.study_name(ctx.current))
    baseline = iqm_by(ctx, data, ["op"], drawn(ctx, data, 0))
    where = drawn(ctx, data, 1)
    groups = _fixed_groups(data, where)
    results = [baseline]
    for ax, (op, d) in zip(axes.T.flat, groups, strict=False):  # columns: ops; rows: diversities
        res = iqm_by(ctx, data, ["strength"], where & (data.runs.op == op) & (data.runs.diversity == d))
        results.append(res)
        ax.plot(res.strength, res.iqm, marker=style.marker(op), color=style.color(op), label=title(op), gid=op)
        ax.fill_between(res.strength.astype(float), res.low.astype(float), res.high.astype(float), alpha=0.2,
                        color=style.color(op))
        if len(baseline):
            ax.axhline(baseline.iqm.iloc[0], color=style.WITHOUT_DA_GREY, lw=1.5, label="w/o DA", gid="none")
        ax.set_title(_operation_title(op, d))
        ax.set_xlabel(f"strength (hardness), {strength_unit(op)}")
        ax.set_xticks(sorted(res.strength.astype(float).unique()))
        ax.set_ylabel(IQM_LABEL)
        ax.grid(alpha=0.3)
    for ax in list(axes.T.flat)[len(groups):]:
        no_runs(ax, "an -HD op at fixed diversity")
    style.share_y(axes.flat)
    style.figure_legend(axes.flat)
    return used(*results)


def _appendix_hardness(ctx, axes):
    """One row per operation (op x fixed diversity): training curves per strength, final return vs strength,
    on the task the artifact declares (its ``draws``)."""
    data = ctx.data(ctx.study_name(ctx.current))
    where = drawn(ctx, data)
    scores = data.run_scores()
    used = set()
    groups = _fixed_groups(data, where)
    for row, (op, d) in enumerate(groups[:axes.shape[0]]):
        left, right = axes[row, 0], axes[row, 1]
        sel = where & (data.runs.op == op) & (data.runs.diversity == d)
        curves = curves_by(data, ["strength"], sel)
        shades = style.level_colors(list(curves.strength.unique()))
        for level, g in curves.groupby("strength"):
            plot_curve(left, g, f"strength {level:g}", color=shades.get(level))
        frames_axis(left)
        short = f"{title(op)}, Spatial D {_diversity_label(d)}"  # (the task is the figure's; Strength D is 0)
        left.set_title(f"{short}: training curves")
        mine = scores.merge(data.runs.loc[sel, ["run_id", "strength"]], on="run_id")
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


for _key, _task in PAPER_TASKS.items():
    artifact(f"fig:hardness_{_key}", "figure", "hardness", f"done runs of the HD ops on {_task}",
             finding=1, grid=(6, 2), panel=(5.0, 2.6), draws=(paper_cells.fixed_hd((_task,)),))(_appendix_hardness)


RANGE_LABEL = "strength range hi - lo (strength diversity)"
D_STYLES = ("-", "--", "-.", ":")
"""Line styles of the spatial diversities in one panel (unlimited first, then the limited D in decreasing order)."""


@artifact("Strength Diversity", "figure", "strength",
          "done runs per op, spatial diversity and strength range (constant mean), plus w/o DA runs",
          finding=2, grid=(1, 3), draws=paper_cells.STRENGTH_DIVERSITY)
def strength_diversity(ctx, axes):
    """One panel per -HD op: IQM vs strength range, one line per spatial diversity (Spatial D inf and 4: Finding 2's
    "particularly when the individual DA's spatial diversity is constrained"), the gray line w/o DA."""
    data = ctx.data(ctx.study_name(ctx.current))
    baseline = iqm_by(ctx, data, ["op"], drawn(ctx, data, 0))
    where = drawn(ctx, data, 1)
    groups = _fixed_groups(data, where)
    results = [baseline]
    for ax, op in zip(axes.flat, HD_OPS, strict=True):
        levels = [d for o, d in groups if o == op]
        for d, ls in zip(levels, D_STYLES, strict=False):
            res = iqm_by(ctx, data, ["strength_range"], where & (data.runs.op == op) & (data.runs.diversity == d))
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
        ax.set_ylabel(IQM_LABEL)
        ax.grid(alpha=0.3)
        if not levels:
            no_runs(ax, "an -HD op at a fixed spatial diversity")
    style.share_y(axes.flat)
    style.figure_legend(axes.flat, ncol=3)  # long entries (op, Spatial D): three fit the print width
    return used(*results)


def _iqm_panels(ctx, axes, by: list[str], xlabel: str):
    """One IQM panel per HD op of the current study, grouped ``by``: (every op's result, [(ax, result)] with data)."""
    data = ctx.data(ctx.study_name(ctx.current))
    where = drawn(ctx, data)
    results, with_data = [], []
    for ax, op in zip(axes.flat, HD_OPS, strict=True):
        res = iqm_by(ctx, data, by, where & (data.runs.op == op))
        res.attrs["op"] = op
        results.append(res)
        ax.set_title(title(op))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(IQM_LABEL)
        ax.grid(alpha=0.3)
        if res.empty:
            no_runs(ax)
        else:
            with_data.append((ax, res))
    return results, with_data


@artifact("fig:strength_diversity", "figure", "strength", "done runs per op, spatial diversity and strength range on "
          "the three tasks", finding=2, grid=(6, 2), panel=(5.0, 2.6), draws=(paper_cells.strength_ranges(tuple(PAPER_TASKS.values())),))
def strength_diversity_curves(ctx, axes):
    """One row per operation (op x Spatial D, as the hardness figures): the training curves per strength range
    (normalised return, over the three tasks), and the final IQM vs strength range."""
    data = ctx.data(ctx.study_name(ctx.current))
    where = drawn(ctx, data)
    groups = _fixed_groups(data, where)
    results = []
    for row, (op, d) in enumerate(groups[:axes.shape[0]]):
        left, right = axes[row, 0], axes[row, 1]
        sel = where & (data.runs.op == op) & (data.runs.diversity == d)
        short = f"{title(op)}, Spatial D {_diversity_label(d)}"
        curves = curves_by(data, ["strength_range", "strength_lo", "strength_hi"], sel, normalise=True)
        shades = style.level_colors(list(curves.strength_range.unique()))
        for (r, lo, hi), g in curves.groupby(["strength_range", "strength_lo", "strength_hi"]):
            plot_curve(left, g, f"[{lo:g}, {hi:g}]", color=shades.get(r))
        frames_axis(left, "mean normalised return (return / 1000)")
        left.set_title(f"{short}: training curves", gid=f"{op} D={_diversity_label(d)}")
        res = iqm_by(ctx, data, ["strength_range"], sel)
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
        right.set_ylabel(IQM_LABEL)
        right.set_title(f"{short}: final performance")
        right.grid(alpha=0.3)
    for row in range(len(groups), axes.shape[0]):
        no_runs(axes[row, 0])
        no_runs(axes[row, 1])
    style.share_y(axes[:, 0])
    style.share_y(axes[:, 1])
    style.figure_legend(axes[:, 0], ncol=5)  # the strength ranges, the same in every row
    return used(*results)


@artifact("Spatial Diversity", "figure", "spatial", "done runs per op, strength (hardness) and D", finding=3,
          grid=(1, 3), draws=paper_cells.SPATIAL_DIVERSITY)
def spatial_diversity(ctx, axes):
    results, drawn = _iqm_panels(ctx, axes, ["strength", "diversity"], "spatial diversity D (parameter sets)")
    for ax, res in drawn:
        shades = style.level_colors(list(res.strength.unique()))
        for strength, g in res.groupby("strength"):
            x = d_positions(g.diversity.astype(float))
            ax.plot(x, g.iqm, marker="o", label=f"hardness {strength:g}", color=shades.get(strength))
            ax.fill_between(x, g.low.astype(float), g.high.astype(float), alpha=0.15, color=shades.get(strength))
        d_ticks(ax, list(res.diversity.astype(float)))
    style.figure_legend(axes.flat, ncol=3)  # the strength levels, the same in every panel
    style.share_y(axes.flat)
    return used(*results)


def _spatial_task(ctx, axes, key):
    """Rows: three ops; columns: curves per D at each of up to three strengths, then final return vs D."""
    data = ctx.data(ctx.study_name(ctx.current))
    task = PAPER_TASKS[key]
    chosen = drawn(ctx, data)
    used = set()
    scores = data.run_scores().merge(data.runs.loc[chosen, ["run_id", "op", "strength", "diversity"]], on="run_id")
    for row, op in enumerate(HD_OPS):
        where = chosen & (data.runs.task == task) & (data.runs.op == op)
        strengths = sorted(data.runs.loc[where, "strength"].dropna().unique())[:3]
        for col in range(3):
            ax = axes[row, col]
            frames_axis(ax)
            if col >= len(strengths):
                ax.set_title(f"{title(op)} on {task}")
                no_runs(ax)
                continue
            curves = curves_by(data, ["diversity"], where & (data.runs.strength == strengths[col]))
            shades = style.level_colors(list(curves.diversity.unique()))
            for d, g in curves.groupby("diversity"):
                plot_curve(ax, g, f"D={'∞' if math.isinf(d) else f'{d:g}'}", color=shades.get(d))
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
            ax.errorbar(d_positions(agg.diversity), agg["mean"], yerr=agg["std"].fillna(0), marker="o", capsize=3,
                        label=f"hardness {strength:g}", color=shades.get(strength))
        d_ticks(ax, list(s.diversity))
        style.share_y(axes[row, :3])
        used |= set(s.run_id)
    # One legend: the D levels of the curves (a row), then the strengths of the right column (a row)
    levels = data.runs.loc[chosen & (data.runs.task == task), "diversity"].nunique()
    style.figure_legend(axes.flat, ncol=max(levels, 3))
    return used


for _key in PAPER_TASKS:
    artifact(f"fig:spatial_{_key}", "figure", "spatial", f"done runs per op, strength and D on {PAPER_TASKS[_key]}",
             finding=3, grid=(3, 4), panel=(4.0, 2.9), draws=(paper_cells.spatial((PAPER_TASKS[_key],)),))(lambda ctx, axes, _key=_key: _spatial_task(ctx, axes, _key))
