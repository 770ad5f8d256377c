"""The fidelity verdict (grids/fidelity.yaml): does our DrQ-v2 learn as the published DrQ-v2 does?

Part of the per-study report of study ``fidelity`` (``study report study fidelity``): at each evaluated
frame, our mean return over counted runs with its 95% interval (Student t over seeds) beside DrQ-v2's
published curve for the task (mean +- 1 std over its seeds: the band "985 +- 10 at 60k" is quoted as), read
from the study ``study import drqv2-curves`` wrote. The verdict is judged at ``VERDICT_FRAME``: our mean
within the published band or not. A study whose runs stop before that frame is no fidelity test, and says so.
Writes ``fidelity.png/.pdf`` (the curves) and ``fidelity.csv/.md`` (the table, a verdict per frame).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from study.read.cells import Cells
from study.reports import style
from study.reports.artifact import study_artifact
from study.reports.artifacts.evaluation import published_study
from study.reports.curves import curves_by, frames_axis
from study.reports.formats import FLOAT_FORMAT, to_markdown
from study.reports.labels import task_title
from study.reports.render import SIMULATED, SIMULATED_COLOR, lay_out, save_checked

STUDY = "fidelity"
TASK = "cartpole_balance"
VERDICT_FRAME = 60_000
"""Where the verdict is judged: the published curve has settled by then (985 +- 10 over 10 seeds)."""
DRAWS = Cells("DrQ-v2 (PadCrop) on cartpole_balance", {"op": "pad_crop"}, tasks=(TASK,))
TINY = "tiny run: not a fidelity test"
COLUMNS = ["frame", "runs", "mean", "ci95_low", "ci95_high", "published_runs", "published_mean", "published_std",
           "band_low", "band_high", "verdict"]


def _ours(data) -> pd.DataFrame:
    """Our curve: per evaluated frame, counted runs, mean and a 95% t-interval of the mean over runs."""
    from scipy import stats

    curve = curves_by(data, ["task"], DRAWS.mask(data.runs))
    rows = []
    for r in curve.itertuples():
        n = int(r.runs)
        half = stats.t.ppf(0.975, n - 1) * r.std / math.sqrt(n) if n > 1 else math.nan
        rows.append({"frame": int(r.frame), "runs": n, "mean": r.mean, "ci95_low": r.mean - half,
                     "ci95_high": r.mean + half})
    return pd.DataFrame(rows, columns=COLUMNS[:5]).astype({"frame": int, "runs": int, "mean": float,
                                                           "ci95_low": float, "ci95_high": float})


def _published(ctx, data) -> pd.DataFrame:
    """The published curve of the task: per frame, seeds, mean, std and the band mean +- std."""
    pub = published_study(ctx, data.name)
    cols = ["frame", "published_runs", "published_mean", "published_std", "band_low", "band_high"]
    if pub is None:
        return pd.DataFrame(columns=cols).astype({"frame": int, "published_runs": int, **dict.fromkeys(cols[2:], float)})
    curve = curves_by(pub, ["task"], pub.runs.task == TASK)
    return pd.DataFrame({"frame": curve.frame.astype(int), "published_runs": curve.runs.astype(int),
                         "published_mean": curve["mean"], "published_std": curve["std"],
                         "band_low": curve["mean"] - curve["std"], "band_high": curve["mean"] + curve["std"]},
                        columns=cols)


def _row_verdict(r, tiny: bool) -> str:
    if pd.isna(r.mean):
        return "no run of ours evaluated here"
    if pd.isna(r.published_mean):
        return "no published point"
    if tiny:
        return TINY
    if r.mean < r.band_low:
        return "below band"
    return "above band" if r.mean > r.band_high else "within band"


def comparison(ctx, data) -> tuple[pd.DataFrame, str]:
    """The table (one row per frame either curve has, up to the larger of our budget and VERDICT_FRAME) and
    the verdict line."""
    ours, pub = _ours(data), _published(ctx, data)
    drawn = data.counted[DRAWS.mask(data.counted)]
    budget = int(drawn.final_frame.max()) if len(drawn) else 0
    pub = pub[pub.frame <= max(budget, VERDICT_FRAME)]
    table = ours.merge(pub, on="frame", how="outer").sort_values("frame").reset_index(drop=True)
    tiny = 0 < budget < VERDICT_FRAME
    table["verdict"] = [_row_verdict(r, tiny) for r in table.itertuples()]
    table["runs"] = table.runs.astype("Int64")
    table["published_runs"] = table.published_runs.astype("Int64")
    return table[COLUMNS], _verdict(table, budget, len(drawn), tiny)


def _verdict(table: pd.DataFrame, budget: int, runs: int, tiny: bool) -> str:
    head = f"fidelity verdict ({TASK}, {runs} counted runs):"
    if not runs:
        return f"{head} no finished run of ours yet: no verdict"
    if tiny:
        return f"{head} {TINY} ({budget:,} frames per run; the verdict is judged at {VERDICT_FRAME:,})"
    at = table[table.frame == VERDICT_FRAME]
    if at.empty or pd.isna(at.published_mean.iloc[0]):
        return (f"{head} no published point at {VERDICT_FRAME:,} frames in the database (study import "
                "drqv2-curves dmc_cartpole_balance.csv): no verdict")
    r = at.iloc[0]
    if pd.isna(r["mean"]):
        return f"{head} no evaluation of ours at {VERDICT_FRAME:,} frames: no verdict"
    ci = "" if pd.isna(r.ci95_low) else f" [95% CI {r.ci95_low:.0f}, {r.ci95_high:.0f}]"
    word = "PASS: within" if r.verdict == "within band" else f"FAIL: {r.verdict.split()[0]}"
    return (f"{head} {word} the published band at {VERDICT_FRAME:,} frames: ours {r['mean']:.0f}{ci} over "
            f"{r.runs} runs, published {r.published_mean:.0f} ± {r.published_std:.0f} "
            f"({r.band_low:.0f}-{r.band_high:.0f}, {r.published_runs} seeds)")


def _figure(ctx, table: pd.DataFrame, data, out: Path) -> list[Path]:
    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    ours = table.dropna(subset=["mean"])
    color = style.color("pad_crop")
    ax.plot(ours.frame, ours["mean"], color=color, lw=1.6, marker="o", ms=3, label="DrQ-v2 (ours), 95% CI")
    ax.fill_between(ours.frame, ours.ci95_low.fillna(ours["mean"]), ours.ci95_high.fillna(ours["mean"]),
                    color=color, alpha=0.2, lw=0)
    pub = table.dropna(subset=["published_mean"])
    grey = style.color(style.PUBLISHED)
    ax.plot(pub.frame, pub.published_mean, color=grey, ls="--", lw=1.4, label="DrQ-v2 (published), ± 1 std")
    ax.fill_between(pub.frame, pub.band_low, pub.band_high, color=grey, alpha=0.15, lw=0)
    ax.axvline(VERDICT_FRAME, color="0.5", lw=0.8, ls=":")
    frames_axis(ax)
    if ours.empty and pub.empty:
        ax.text(0.5, 0.5, "no runs yet", ha="center", va="center", transform=ax.transAxes)
    ax.legend(loc="lower right", fontsize=8, frameon=False)
    lay_out(fig, f"{task_title(TASK)}: our DrQ-v2 vs the published curve",
            notes=[(SIMULATED, SIMULATED_COLOR)] if data.simulated else [])
    return save_checked(ctx, fig, out / "fidelity", dpi=120)


@study_artifact(STUDY)
def fidelity(ctx, data, out: Path) -> tuple[list[Path], list[str]]:
    """The figure, the table and the verdict line of the fidelity study ``data`` into ``out``."""
    table, verdict = comparison(ctx, data)
    paths = _figure(ctx, table, data, out)
    table.to_csv(out / "fidelity.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    notes = [f"# {data.name}: our DrQ-v2 vs its published curve on {task_title(TASK)}", "",
             f"**{verdict}**", ""]
    if data.simulated:
        notes += ["**Simulated data** (study.job.simulate): not results of training.", ""]
    notes += ["Ours: mean over counted runs of each run's mean evaluation return, with a 95% Student-t interval "
              "over runs. Published: DrQ-v2's curves (facebookresearch/drqv2, `study import drqv2-curves`), mean "
              f"± 1 std over seeds (the band). The verdict is judged at {VERDICT_FRAME:,} frames: our mean inside "
              "the band passes; runs with a smaller budget are no fidelity test.", "",
              to_markdown(table.astype(object).where(table.notna(), ""))]
    (out / "fidelity.md").write_text("\n".join(notes) + "\n")
    return [*paths, out / "fidelity.csv", out / "fidelity.md"], [verdict]
