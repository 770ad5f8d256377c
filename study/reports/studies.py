"""``study report`` without an artifact option: per study, learning curves and a table of final returns.

It reads the study as every artifact does (:func:`study.reports.data.load`: the same rule of what
counts, the same bootstrap and ``--protocol``), and lists what it excluded and why.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from study.errors import ConfigError
from study.reports import common as c
from study.reports import data as study_data
from study.reports import style
from study.reports.render import FLOAT_FORMAT, Context, mark_simulated, to_markdown

TABLE_COLUMNS = ["cell", "task", "runs", "frame", "mean_return", "std_return", "iqm_norm", "ci95_low_norm",
                 "ci95_high_norm"]


def final_table(ctx: Context, sd: study_data.StudyData) -> pd.DataFrame:
    """Per cell and task: counted runs, the final frame, mean and std over runs of each run's mean final
    return; per cell: IQM of normalised scores over runs x tasks with its 95% interval."""
    scores = sd.run_scores()
    if scores.empty:
        return pd.DataFrame(columns=TABLE_COLUMNS)
    per_task = (scores.groupby(["cell", "task"])
                .agg(runs=("score", "size"), frame=("frame", "max"), mean_return=("score", "mean"),
                     std_return=("score", "std")).reset_index())
    iqm = c.iqm_by(ctx, sd, ["cell"]).rename(columns={"iqm": "iqm_norm", "low": "ci95_low_norm",
                                                      "high": "ci95_high_norm"})
    table = per_task.merge(iqm[["cell", "iqm_norm", "ci95_low_norm", "ci95_high_norm"]], on="cell", how="left")
    return table.sort_values(["cell", "task"]).reset_index(drop=True)[TABLE_COLUMNS]


def write_study_report(ctx: Context, study: str, out_dir: str | Path) -> list[Path]:
    """``learning_curves.png/.pdf`` and ``final_returns.csv/.md`` of ``study`` into ``out_dir``."""
    sd = ctx.data(study)
    if sd.runs.empty:
        known = ctx.store.studies()
        raise ConfigError(f"no study {study!r} in {ctx.store.url}; studies there: {', '.join(known) or '(none)'}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = sorted(sd.runs.task.unique())
    curves = c.curves_by(sd, ["cell", "task"])
    cells = sorted(curves.cell.unique())
    look = style.cell_looks(cells)
    cols = min(len(tasks), 4)
    rows = -(-len(tasks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.3 * rows), squeeze=False)
    for ax, task in zip(axes.flat, tasks, strict=False):
        sub = curves[curves.task == task]
        for cell, g in sub.groupby("cell"):
            c.plot_curve(ax, g, style.short_label(cell), **look[cell])
        c.frames_axis(ax)
        ax.set_title(c.task_title(task))
        if sub.empty:
            ax.text(0.5, 0.5, "no finished runs yet", ha="center", va="center", transform=ax.transAxes)
    for ax in list(axes.flat)[len(tasks):]:
        ax.set_visible(False)
    style.figure_legend(axes.flat, ncol=3)  # the cells are the same in every panel: one legend, below
    fig.suptitle(f"{study}: evaluation return (mean over runs, band = 1 std)")
    if sd.simulated:
        mark_simulated(fig)
    fig.tight_layout(rect=(0, getattr(fig, "augstudy_bottom", 0.0), 1, 1 - 0.3 / fig.get_figheight()))
    written = []
    for ext in ("png", "pdf"):
        path = out / f"learning_curves.{ext}"
        fig.savefig(path, dpi=120, metadata={"CreationDate": None} if ext == "pdf" else None, bbox_inches="tight")
        written.append(path)
    plt.close(fig)

    table = final_table(ctx, sd)
    table.to_csv(out / "final_returns.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    notes = [f"# {study}: final evaluation returns", ""]
    if sd.simulated:
        notes += ["**Simulated data** (study.simulate): not results of training.", ""]
    notes += ["Per cell and task: counted runs, the evaluated frame (environment frames), mean and std over runs "
              "of each run's mean final return. Per cell: IQM of scores normalised by 1000 over runs x tasks "
              f"(protocol {ctx.protocol}), with a 95% stratified-bootstrap interval ({ctx.bootstrap}, {ctx.reps} "
              f"repetitions, seed {ctx.seed}).", "", "What counts: " + "; ".join(study_data.POLICY) + ".", "",
              to_markdown(table)]
    excluded = sd.excluded
    notes += ["", f"Excluded runs ({len(excluded)}):", "", to_markdown(excluded) if len(excluded) else "none"]
    (out / "final_returns.md").write_text("\n".join(notes) + "\n")
    return [*written, out / "final_returns.csv", out / "final_returns.md"]


def excluded_counts(sd: study_data.StudyData) -> list[str]:
    """One line per reason: how many runs of the study it excluded."""
    counts = sd.excluded.groupby("reason").size() if len(sd.excluded) else pd.Series(dtype=int)
    return [f"excluded {int(n)} run(s) of {sd.name}: {reason}" for reason, n in counts.items()]


__all__ = ["final_table", "write_study_report", "excluded_counts"]
