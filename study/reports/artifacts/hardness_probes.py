"""The hardness probes: PadResize's hardness against PadCrop's, and hardness over strength, measured on no-DA
policies (:func:`study.read.probes.probe_hardness`)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from agent.augment.vocabulary import HD_OPS, strength_unit, title
from study.read import paper_cells
from study.read.cells import Cells
from study.read.probes import probe_hardness
from study.reports import style
from study.reports.artifact import artifact
from study.reports.render import no_runs


def _probe_hardness(ctx) -> pd.DataFrame:
    """The hardness of the current artifact's probe augmentations (its ``probes``) on the policies it draws
    (its ``draws``): :func:`study.read.probes.probe_hardness`."""
    art = ctx.current
    return probe_hardness(ctx.store, ctx.data(ctx.study_name(art)), art.draws, art.probes)


@artifact("PadResize", "figure", "hardness_probe",
          "left: the augmentation library; right: probe_results of no-DA policies under pad_crop and rand_pr",
          grid=(1, 2), panel=(5.0, 3.6), draws=paper_cells.PADRESIZE, probes=paper_cells.PADRESIZE_PROBES)
def pad_resize(ctx, axes):
    from study.reports.artifacts.illustrations import draw_op_samples

    draw_op_samples(axes[0, 0], {"name": "rand_pr", "strength": 16}, n=4,
                    title="Random PadResize (strength 16): the frame, then 4 samples")
    ax = axes[0, 1]
    sel = _probe_hardness(ctx)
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
          draws=(paper_cells.PROBED_POLICIES,),
          probes=(Cells("the three -HD ops at 2+ strengths", {"op": HD_OPS}, per=("op",), groups=3, levels=2),))
def hardness_and_strength(ctx, axes):
    h = _probe_hardness(ctx)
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
