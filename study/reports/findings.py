"""The rethinking part: Motivation and Findings 1-4 (hardness, strength, spatial and type diversity),
with their appendix figures, PadResize's hardness and the hardness-strength relation."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from study.reports import common as c
from study.reports.data import ABBREV
from study.reports.registry import artifact
from study.reports.render import Table, no_runs
from study.store import reading

HD_OPS = ("pad_resize_hd", "crop_shift_hd", "translate_hd")
SIX_OPS = ("pad_resize_hd", "crop_shift_hd", "translate_hd", "rotate", "cutout", "color_jitter")
FUSION_OPS = ("pad_crop", "rand_pr", "crop_shift_hd", "translate_hd", "rotate", "cutout")


@artifact("Motivation", "figure", "motivation", "done runs with and without augmentation (any tasks)",
          panel=(4.6, 3.4))
def motivation(ctx, axes):
    sd = ctx.data(ctx.study_name(ctx.current))
    curves = c.curves_by(sd, ["op"], normalise=True)
    ax = axes[0, 0]
    for op, g in curves.groupby("op"):
        c.plot_curve(ax, g, f"{c.title(op)} (n={g.runs.max()})", color="0.5" if op == "none" else None)
    c.frames_axis(ax, "mean normalised return (return / 1000)")
    if len(curves):
        ax.legend()
    ax.set_title("Benefit of DA in visual RL")
    return c.used(sd.counted)


def _vs_strength(ctx, ax, sd, op, baseline):
    res = c.iqm_by(ctx, sd, ["strength"], sd.runs.op == op)
    if res.empty:
        no_runs(ax, c.title(op))
    else:
        ax.plot(res.strength, res.iqm, marker="o", label=c.title(op))
        ax.fill_between(res.strength.astype(float), res.low.astype(float), res.high.astype(float), alpha=0.2)
    if len(baseline):
        ax.axhline(baseline.iqm.iloc[0], color="0.6", lw=1.5, label="w/o DA")
    ax.set_title(c.title(op))
    ax.set_xlabel("strength (sets hardness), pixels or degrees")
    ax.set_ylabel(c.IQM_LABEL)
    ax.grid(alpha=0.3)
    if len(res) or len(baseline):
        ax.legend()
    return res


@artifact("Hardness", "figure", "hardness", "done runs per op and strength level, plus w/o DA runs", finding=1,
          grid=(2, 3))
def hardness(ctx, axes):
    sd = ctx.data(ctx.study_name(ctx.current))
    baseline = c.iqm_by(ctx, sd, ["op"], sd.runs.op == "none")
    ops = c.ops_of(sd, SIX_OPS) or list(SIX_OPS)
    results = [baseline]
    for ax, op in zip(axes.flat, ops[:6], strict=False):
        results.append(_vs_strength(ctx, ax, sd, op, baseline))
    for ax in list(axes.flat)[len(ops):]:
        ax.set_visible(False)
    return c.used(*results)


def _appendix(ctx, axes, attr: str, task_key: str, xlabel: str, positions=None):
    """Rows: three ops. Left panels: training curves per level of ``attr``; right: final return vs level."""
    sd = ctx.data(ctx.study_name(ctx.current))
    task = c.PAPER_TASKS[task_key]
    on_task = sd.runs.task == task
    ops = c.ops_of(sd, HD_OPS, limit=3) or list(HD_OPS)
    used = set()
    for row, op in enumerate(ops[:3]):
        left, right = axes[row, 0], axes[row, 1]
        where = on_task & (sd.runs.op == op)
        curves = c.curves_by(sd, [attr], where)
        for level, g in curves.groupby(attr):
            c.plot_curve(left, g, f"{attr} {level:g}")
        c.frames_axis(left)
        left.set_title(f"{c.title(op)} on {task}: training curves")
        scores = sd.run_scores()
        scores = scores.merge(sd.runs.loc[where, ["run_id", attr]], on="run_id")
        if curves.empty or scores.empty:
            no_runs(left)
            no_runs(right)
            continue
        left.legend(ncol=2)
        agg = scores.groupby(attr)["score"].agg(["mean", "std"]).reset_index()
        x = positions(agg[attr]) if positions else agg[attr]
        right.errorbar(x, agg["mean"], yerr=agg["std"].fillna(0), marker="o", capsize=3)
        right.set_xlabel(xlabel)
        right.set_ylabel("final return (mean ± std over seeds)")
        right.set_title(f"{c.title(op)} on {task}: final performance")
        right.grid(alpha=0.3)
        if positions:
            c.d_ticks(right, list(agg[attr]))
        used |= set(scores.run_id)
    return used


for _key in c.PAPER_TASKS:
    def _hardness_task(ctx, axes, _key=_key):
        return _appendix(ctx, axes, "strength", _key, "strength (sets hardness)")

    artifact(f"fig:hardness_{_key}", "figure", "hardness", f"done runs of the HD ops on {c.PAPER_TASKS[_key]}",
             finding=1, grid=(3, 2), panel=(5.0, 3.0))(_hardness_task)


@artifact("Strength Diversity", "figure", "strength", "done runs per op and strength range (constant mean)",
          finding=2, grid=(1, 3))
def strength_diversity(ctx, axes):
    results, drawn = _iqm_panels(ctx, axes, ["strength_range"], "strength range hi - lo (strength diversity)")
    for ax, res in drawn:
        ax.plot(res.strength_range, res.iqm, marker="o")
        ax.fill_between(res.strength_range.astype(float), res.low.astype(float), res.high.astype(float), alpha=0.2)
    return c.used(*results)


def _iqm_panels(ctx, axes, by: list[str], xlabel: str):
    """One IQM panel per HD op of the current study, grouped ``by``: (every op's result, [(ax, result)] with data)."""
    sd = ctx.data(ctx.study_name(ctx.current))
    ops = c.ops_of(sd, HD_OPS, limit=3) or list(HD_OPS)
    results, drawn = [], []
    for ax, op in zip(axes.flat, ops, strict=False):
        res = c.iqm_by(ctx, sd, by, sd.runs.op == op)
        results.append(res)
        ax.set_title(c.title(op))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(c.IQM_LABEL)
        ax.grid(alpha=0.3)
        if res.empty:
            no_runs(ax)
        else:
            drawn.append((ax, res))
    return results, drawn


@artifact("fig:strength_diversity", "figure", "strength", "done runs per op, task and strength range",
          finding=2, grid=(3, 3), panel=(4.2, 2.9))
def strength_diversity_curves(ctx, axes):
    sd = ctx.data(ctx.study_name(ctx.current))
    ops = c.ops_of(sd, HD_OPS, limit=3) or list(HD_OPS)
    used = set()
    for row, task in enumerate(c.PAPER_TASKS.values()):
        for col, op in enumerate(ops[:3]):
            ax = axes[row, col]
            where = (sd.runs.task == task) & (sd.runs.op == op)
            curves = c.curves_by(sd, ["strength_range", "strength_lo", "strength_hi"], where)
            for (_, lo, hi), g in curves.groupby(["strength_range", "strength_lo", "strength_hi"]):
                c.plot_curve(ax, g, f"[{lo:g}, {hi:g}]")
            c.frames_axis(ax)
            ax.set_title(f"{c.title(op)} on {task}")
            if curves.empty:
                no_runs(ax)
            else:
                ax.legend(title="strength range", ncol=2)
                used |= set(sd.counted.loc[where.reindex(sd.counted.index, fill_value=False), "run_id"])
    return used


@artifact("Spatial Diversity", "figure", "spatial", "done runs per op, strength (hardness) and D", finding=3,
          grid=(1, 3))
def spatial_diversity(ctx, axes):
    results, drawn = _iqm_panels(ctx, axes, ["strength", "diversity"], "spatial diversity D (parameter sets)")
    for ax, res in drawn:
        for strength, g in res.groupby("strength"):
            x = c.d_positions(g.diversity.astype(float))
            ax.plot(x, g.iqm, marker="o", label=f"hardness {strength:g}")
            ax.fill_between(x, g.low.astype(float), g.high.astype(float), alpha=0.15)
        c.d_ticks(ax, list(res.diversity.astype(float)))
        ax.legend(title="strength")
    return c.used(*results)


def _spatial_task(ctx, axes, key):
    """Rows: three ops; columns: curves per D at each of up to three strengths, then final return vs D."""
    sd = ctx.data(ctx.study_name(ctx.current))
    task = c.PAPER_TASKS[key]
    ops = c.ops_of(sd, HD_OPS, limit=3) or list(HD_OPS)
    used = set()
    scores = sd.run_scores().merge(sd.runs[["run_id", "op", "strength", "diversity"]], on="run_id")
    for row, op in enumerate(ops[:3]):
        where = (sd.runs.task == task) & (sd.runs.op == op)
        strengths = sorted(sd.runs.loc[where, "strength"].dropna().unique())[:3]
        for col in range(3):
            ax = axes[row, col]
            c.frames_axis(ax)
            if col >= len(strengths):
                ax.set_title(f"{c.title(op)} on {task}")
                no_runs(ax)
                continue
            curves = c.curves_by(sd, ["diversity"], where & (sd.runs.strength == strengths[col]))
            for d, g in curves.groupby("diversity"):
                c.plot_curve(ax, g, f"D={'∞' if math.isinf(d) else f'{d:g}'}")
            ax.set_title(f"{c.title(op)}, hardness {strengths[col]:g}, {task}")
            if curves.empty:
                no_runs(ax)
            else:
                ax.legend(ncol=2)
        ax = axes[row, 3]
        s = scores[(scores.task == task) & (scores.op == op)]
        ax.set_title(f"{c.title(op)} on {task}: final performance")
        ax.set_xlabel("spatial diversity D")
        ax.set_ylabel("final return (mean ± std)")
        ax.grid(alpha=0.3)
        if s.empty:
            no_runs(ax)
            continue
        for strength, g in s.groupby("strength"):
            agg = g.groupby("diversity")["score"].agg(["mean", "std"]).reset_index()
            ax.errorbar(c.d_positions(agg.diversity), agg["mean"], yerr=agg["std"].fillna(0), marker="o", capsize=3,
                        label=f"hardness {strength:g}")
        c.d_ticks(ax, list(s.diversity))
        ax.legend()
        used |= set(s.run_id)
    return used


for _key in c.PAPER_TASKS:
    artifact(f"fig:spatial_{_key}", "figure", "spatial", f"done runs per op, strength and D on {c.PAPER_TASKS[_key]}",
             finding=3, grid=(3, 4), panel=(4.0, 2.9))(lambda ctx, axes, _key=_key: _spatial_task(ctx, axes, _key))


def _fusion_scores(ctx):
    sd = ctx.data(ctx.study_name(ctx.current))
    scores = sd.run_scores().merge(sd.runs[["run_id", "op", "scheme", "ops"]], on="run_id")
    singles = scores[scores.scheme.isna() & (scores.op != "none")].assign(pair=lambda d: d.op.map(ABBREV))
    pairs = scores[scores.scheme.notna()].assign(pair=lambda d: d.ops)
    return sd, singles, pairs


def _canonical(pair: str, order: list[str]) -> str:
    parts = pair.split("+")
    return "+".join(sorted(parts, key=lambda p: order.index(p) if p in order else len(order)))


@artifact("Results of Type Diversity", "figure", "fusion",
          "done runs of single ops and of every pair under composing, sampling and mixing fusion", finding=4,
          grid=(1, 3), panel=(4.4, 3.9))
def type_diversity(ctx, axes):
    sd, singles, pairs = _fusion_scores(ctx)
    order = [ABBREV[o] for o in FUSION_OPS]
    diag = singles.groupby("pair")["score"].mean()
    used = set(singles.run_id)
    for ax, scheme in zip(axes.flat, ("composing", "sampling", "mixing"), strict=True):
        grid = np.full((len(order), len(order)), np.nan)
        mean = pairs[pairs.scheme == scheme].groupby("pair")["score"].mean()
        for i, a in enumerate(order):
            if a in diag:
                grid[i, i] = diag[a]
        for pair, v in mean.items():
            parts = pair.split("+")
            if len(parts) == 2 and all(p in order for p in parts):
                i, j = order.index(parts[0]), order.index(parts[1])
                grid[i, j] = grid[j, i] = v
        used |= set(pairs.loc[pairs.scheme == scheme, "run_id"])
        im = ax.imshow(grid, cmap="viridis", vmin=0, vmax=np.nanmax(grid) if np.isfinite(grid).any() else 1)
        ax.set_xticks(range(len(order)), order)
        ax.set_yticks(range(len(order)), order)
        for i in range(len(order)):
            for j in range(len(order)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center", fontsize=7, color="w")
        ax.set_title(f"{scheme.capitalize()}-based fusion")
        ax.figure.colorbar(im, ax=ax, fraction=0.046, label="final return (mean over seeds)")
        if not np.isfinite(grid).any():
            no_runs(ax)
    return used


@artifact("table:fusion", "table", "fusion", "done runs of every pair under each fusion scheme", finding=4)
def fusion_table(ctx):
    sd, _, pairs = _fusion_scores(ctx)
    order = [ABBREV[o] for o in FUSION_OPS]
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
    note = ("Final return on the fusion study's task(s) (paper: Quadruped Run), mean ± std over seeds "
            "of each run's mean final evaluation return.")
    return Table(frame, display, note=note), set(pairs.run_id)


def probe_hardness(ctx, study: str) -> pd.DataFrame:
    """Per policy run, op and strength: hardness = R(pi, M) / R(pi, M_aug) from ``probe_results``.

    R(pi, M) is the run's probe return under op ``none`` when probed, else its own final evaluation.
    Columns: run_id, op, strength, hardness.
    """
    sd = ctx.data(study)
    probes = reading.probe_results(ctx.store, list(sd.counted.run_id)) if len(sd.counted) else reading.probe_results(
        ctx.store, [])
    if probes.empty:
        return pd.DataFrame(columns=["run_id", "op", "strength", "hardness"])
    mean = probes.groupby(["run_id", "op", "strength"], as_index=False)["return"].mean()
    clean = mean[mean.op == "none"].groupby("run_id")["return"].mean()
    own = sd.run_scores().set_index("run_id")["score"]
    clean = clean.combine_first(own)
    aug = mean[mean.op != "none"].copy()
    aug["hardness"] = aug.run_id.map(clean) / aug["return"].replace(0, np.nan)
    return aug.dropna(subset=["hardness"])[["run_id", "op", "strength", "hardness"]]


@artifact("PadResize", "figure", "hardness_probe",
          "left: the augmentation library; right: probe_results of no-DA policies under pad_crop and rand_pr",
          grid=(1, 2), panel=(5.0, 3.6))
def pad_resize(ctx, axes):
    from study.reports.illustrations import draw_op_samples

    draw_op_samples(axes[0, 0], {"name": "rand_pr", "strength": 16}, n=4,
                    title="Random PadResize (strength 16): 4 samples")
    ax = axes[0, 1]
    h = probe_hardness(ctx, ctx.study_name(ctx.current))
    sel = h[((h.op == "pad_crop") & (h.strength == 4)) | (h.op.isin(["rand_pr", "pad_resize_hd"]) & (h.strength == 16))]
    ax.set_title("Hardness on cartpole_balance (lower is better)")
    ax.set_ylabel("hardness R(π, M) / R(π, M_aug)")
    if sel.empty:
        no_runs(ax, "probe_results: pad_crop pad 4, rand_pr strength 16")
        return set()
    agg = sel.groupby("op")["hardness"].agg(["mean", "std", "count"]).reset_index()
    labels = [f"{c.title(o)}\n(n={n})" for o, n in zip(agg.op, agg["count"], strict=True)]
    ax.bar(labels, agg["mean"], yerr=agg["std"].fillna(0), capsize=4, color=["C0", "C1"][:len(agg)])
    ax.axhline(1.0, color="0.6", lw=1, ls="--")
    return set(sel.run_id)


@artifact("Hardness and Strength", "figure", "hardness_probe",
          "probe_results of no-DA policies over a range of strengths per op", grid=(1, 3))
def hardness_and_strength(ctx, axes):
    h = probe_hardness(ctx, ctx.study_name(ctx.current))
    ops = [o for o in SIX_OPS if o in set(h.op)] + sorted(set(h.op) - set(SIX_OPS))
    for ax, op in zip(axes.flat, (ops or list(HD_OPS))[:3], strict=False):
        g = h[h.op == op]
        ax.set_title(c.title(op))
        ax.set_xlabel("strength")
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
