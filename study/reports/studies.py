"""``study report`` without an artifact option: per study, learning curves and a table of final returns.

It reads the study as every artifact does (:func:`study.read.study_data.load`: the same rule of what
counts, the same bootstrap and ``--protocol``), and lists what it excluded and why. On a study still
running, its curves also draw the unfinished runs so far (marked in progress: data.POLICY) and its table
says how many runs of each cell are not done; the table's numbers count done runs only.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from agent.augment.vocabulary import strength_unit, title
from study.errors import ConfigError
from study.read import study_data
from study.read.progress import progress as run_progress
from study.reports import style
from study.reports.curves import curves_by, frames_axis, plot_curve
from study.reports.formats import FLOAT_FORMAT, to_markdown
from study.reports.iqm import IQM_LABEL, iqm_by
from study.reports.labels import task_title
from study.reports.progress import progress_table
from study.reports.render import (
    IN_PROGRESS,
    IN_PROGRESS_COLOR,
    SIMULATED,
    SIMULATED_COLOR,
    Context,
    in_progress,
    lay_out,
    save_checked,
)

TABLE_COLUMNS = ["cell", "task", "runs", "frame", "mean_return", "std_return", "iqm_norm", "ci95_low_norm",
                 "ci95_high_norm", "unfinished"]


def final_table(ctx: Context, data: study_data.StudyData) -> pd.DataFrame:
    """Per cell and task: counted runs, the final frame, mean and std over runs of each run's mean final
    return; per cell: IQM of normalised scores over runs x tasks with its 95% interval; and how many of its
    runs are unfinished (not counted). A cell and task with unfinished runs only has a row of no numbers."""
    scores = data.run_scores()
    per_task = (scores.groupby(["cell", "task"])
                .agg(runs=("score", "size"), frame=("frame", "max"), mean_return=("score", "mean"),
                     std_return=("score", "std")).reset_index())
    iqm = iqm_by(ctx, data, ["cell"]).rename(columns={"iqm": "iqm_norm", "low": "ci95_low_norm",
                                                      "high": "ci95_high_norm"})
    reached = run_progress(data.runs, ["cell", "task"])[["cell", "task", "unfinished"]]
    table = (reached.merge(per_task, on=["cell", "task"], how="left")
             .merge(iqm[["cell", "iqm_norm", "ci95_low_norm", "ci95_high_norm"]], on="cell", how="left"))
    table = table[table.runs.notna() | (table.unfinished > 0)].assign(runs=lambda t: t.runs.fillna(0).astype(int))
    return table.sort_values(["cell", "task"]).reset_index(drop=True)[TABLE_COLUMNS]


def curve_label(cell: str, progress: pd.DataFrame) -> str:
    """A cell's legend entry; for one with unfinished runs (``progress``: :func:`study.read.progress.progress`
    by cell) it says how far the cell has got, over all its tasks."""
    row = progress.set_index("cell").loc[cell]
    if not row.unfinished:
        return style.short_label(cell)
    return (f"{style.short_label(cell)} (in progress: {int(row.done)} of {int(row.runs)} runs done, latest frame "
            f"{style.frames(row.latest_frame)})")


def write_study_report(ctx: Context, study: str, out_dir: str | Path) -> list[Path]:
    """``learning_curves.png/.pdf`` and ``final_returns.csv/.md`` of ``study`` into ``out_dir``, and
    ``hardness.png/.pdf`` where an op of the study runs at two or more fixed strengths."""
    return _write(ctx, study, out_dir)[0]


def _write(ctx: Context, study: str, out_dir: str | Path) -> tuple[list[Path], pd.DataFrame]:
    """:func:`write_study_report`'s files, and the table of final returns they hold (:func:`final_table`)."""
    data = ctx.data(study)
    if data.runs.empty:
        known = ctx.store.studies()
        raise ConfigError(f"no study {study!r} in {ctx.store.url}; studies there: {', '.join(known) or '(none)'}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = final_table(ctx, data)
    hardness = hardness_figure(ctx, data)
    return [*save_checked(ctx, learning_curves(data), out / "learning_curves", dpi=120),
            *_final_returns(ctx, data, out, table),
            *(save_checked(ctx, hardness, out / "hardness", dpi=120) if hardness else [])], table


def terminal_lines(ctx: Context, data: study_data.StudyData, table: pd.DataFrame) -> list[str]:
    """The table of final returns as the terminal shows it: a heading saying what the numbers are (the frame
    budget the runs had, the protocol, the interval), then one aligned row per cell and task."""
    budgets = sorted({int(f) for f in table.frame.dropna()})
    at = f"({', '.join(style.frames(f) for f in budgets)} frames)" if budgets else "(no run done yet)"
    heading = (f"{data.name}{' (SIMULATED)' if data.simulated else ''}: final return at each run's frame budget "
               f"{at}, mean ± std over runs; IQM of return/1000 over runs x tasks (protocol "
               f"{ctx.protocol}) [95% interval]")
    if table.empty:
        return [heading, "(no runs)"]
    left = {k: table[k].str.ljust(max([len(k), *table[k].str.len()])) for k in ("cell", "task")}
    rows = pd.DataFrame({
        "cell": left["cell"], "task": left["task"], "runs": table.runs,
        "frames": [style.frames(f) if pd.notna(f) else "" for f in table.frame],
        "return": [f"{m:.1f} ± {sd_:.1f}" if pd.notna(m) else "" for m, sd_ in zip(table.mean_return,
                                                                                  table.std_return.fillna(0),
                                                                                  strict=True)],
        "IQM [95% CI]": [f"{i:.3f} [{lo:.3f}, {hi:.3f}]" if pd.notna(i) else "" for i, lo, hi in
                         zip(table.iqm_norm, table.ci95_low_norm, table.ci95_high_norm, strict=True)],
        "unfinished": table.unfinished})
    if not rows.unfinished.any():
        rows = rows.drop(columns="unfinished")
    return [heading, *rows.to_string(index=False, justify="left").splitlines()]


def learning_curves(data: study_data.StudyData):
    """The figure of one panel per task, one curve per cell: done runs and unfinished ones so far (the latter
    marked), each cell in its method's colour (:func:`style.cell_looks`)."""
    tasks = sorted(data.runs.task.unique())
    curves = curves_by(data, ["cell", "task"])
    cells = sorted(curves.cell.unique())
    first = data.runs.drop_duplicates("cell")
    look = style.cell_looks(cells, {r.cell: style.key(r.op, r.scheme, r.published) for r in first.itertuples()})
    progress = run_progress(data.runs, ["cell"])
    cols = min(len(tasks), 4)
    rows = -(-len(tasks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.3 * rows), squeeze=False)
    for ax, task in zip(axes.flat, tasks, strict=False):
        sub = curves[curves.task == task]
        for cell, g in sub.groupby("cell"):
            plot_curve(ax, g, curve_label(cell, progress), **look[cell])
        frames_axis(ax)
        ax.set_title(task_title(task))
        if sub.empty:
            ax.text(0.5, 0.5, "no evaluations yet", ha="center", va="center", transform=ax.transAxes)
    for ax in list(axes.flat)[len(tasks):]:
        ax.set_visible(False)
    long = bool(progress.unfinished.any())  # "in progress: ..." labels: one legend column per panel at most
    style.figure_legend(axes.flat, ncol=min(cols, 3) if long else 3)  # one legend below: the same cells
    drawn_in_progress = in_progress(fig)
    notes = [(SIMULATED, SIMULATED_COLOR)] if data.simulated else []
    notes += [(IN_PROGRESS, IN_PROGRESS_COLOR)] if drawn_in_progress else []
    lay_out(fig, f"{data.name}: evaluation return (mean over runs, band = 1 std"
            + ("; dotted: in progress)" if drawn_in_progress else ")"), notes=notes, pad=1.08)
    return fig


def hardness_figure(ctx: Context, data: study_data.StudyData):
    """Finding 1's view of any op (a plugin's too): one panel per op that runs at 2+ fixed strengths, the IQM of
    normalised final scores vs its strength in its own unit with its 95% interval; every op the study runs at
    one setting (PadCrop, Rand PR, w/o DA) a horizontal line at its IQM, in its colour. None without such an op."""
    runs = data.counted
    fixed = runs[runs.strength_range.fillna(0) == 0]
    levels = fixed.groupby("op").strength.nunique()
    swept = [op for op in style.order() if op in levels and levels[op] >= 2]
    swept += sorted(op for op in levels.index if levels[op] >= 2 and op not in swept)
    if not swept:
        return None
    settings = runs.groupby("op").cell.nunique()
    references = iqm_by(ctx, data, ["op", "cell"], data.runs.op.isin([o for o in settings.index if settings[o] == 1]))
    fig, axes = plt.subplots(1, len(swept), figsize=(4.6 * len(swept), 3.4), squeeze=False)
    for ax, op in zip(axes.flat, swept, strict=True):
        res = iqm_by(ctx, data, ["strength"], (data.runs.op == op) & (data.runs.strength_range.fillna(0) == 0))
        ax.plot(res.strength, res.iqm, marker=style.marker(op), color=style.color(op), label=title(op), gid=op)
        ax.fill_between(res.strength.astype(float), res.low.astype(float), res.high.astype(float), alpha=0.2,
                        color=style.color(op))
        for ref in references.itertuples():
            color = style.WITHOUT_DA_GREY if ref.op == "none" else style.color(ref.op)
            ax.axhline(ref.iqm, color=color, lw=1.2, ls="-" if ref.op == "none" else "--", gid=ref.op,
                       label=_reference_label(data, ref.op, ref.cell))
        ax.set_title(f"{title(op)}: hardness")
        ax.set_xlabel(f"strength (hardness), {strength_unit(op)}")
        ax.set_xticks(sorted(res.strength.astype(float).unique()))
        ax.set_ylabel(IQM_LABEL)
        ax.grid(alpha=0.3)
    style.figure_legend(axes.flat, ncol=3)
    lay_out(fig, f"{data.name}: IQM of final scores vs hardness (band: 95% CI; dashed: ops at one setting)",
            notes=[(SIMULATED, SIMULATED_COLOR)] if data.simulated else [], pad=1.08)
    return fig


def _reference_label(data: study_data.StudyData, op: str, cell: str) -> str:
    """``w/o DA``, ``PadCrop``, a fusion scheme with its members' abbreviations (``CycAug of PC+St``)."""
    if op == "none":
        return "w/o DA"
    members = data.runs.loc[data.runs.cell == cell, "ops"].dropna()
    return f"{title(op)} of {members.iloc[0]}" if len(members) else title(op)


def _final_returns(ctx: Context, data: study_data.StudyData, out: Path, table: pd.DataFrame) -> list[Path]:
    """The done-only table as CSV and Markdown; the Markdown says what is still running and what was excluded."""
    table.to_csv(out / "final_returns.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    notes = [f"# {data.name}: final evaluation returns", ""]
    if data.simulated:
        notes += ["**Simulated data** (study.job.simulate): not results of training.", ""]
    unfinished = int(data.unfinished.sum())
    if unfinished:
        notes += [f"**In progress**: {unfinished} of {len(data.runs)} runs are not done yet. The learning curves draw "
                  "them up to their latest evaluation (dotted where a curve averages only the runs that got that "
                  "far); this table counts done runs only (column unfinished: the runs of each cell not counted "
                  "yet).", "", to_markdown(progress_table(data.runs)), ""]
    notes += ["Per cell and task: counted runs, the evaluated frame (environment frames), mean and std over runs "
              "of each run's mean final return. Per cell: IQM of scores normalised by 1000 over runs x tasks "
              f"(protocol {ctx.protocol}), with a 95% stratified-bootstrap interval ({ctx.bootstrap}, {ctx.reps} "
              f"repetitions, seed {ctx.seed}).", "", "What counts: " + "; ".join(study_data.POLICY) + ".", "",
              to_markdown(table)]
    excluded = data.excluded
    notes += ["", f"Excluded runs ({len(excluded)}):", "", to_markdown(excluded) if len(excluded) else "none"]
    (out / "final_returns.md").write_text("\n".join(notes) + "\n")
    return [out / "final_returns.csv", out / "final_returns.md"]


def study_report(ctx: Context, study: str, out_dir: str | Path) -> tuple[list[Path], list[str]]:
    """The per-study report of ``study`` (:func:`write_study_report` and the study's own artifacts, e.g. the
    fidelity verdict) into ``out_dir``: the files and the lines to print (the table of final returns, the
    artifacts' lines, then the exclusions)."""
    from study.reports import catalogue

    paths, table = _write(ctx, study, out_dir)
    lines = terminal_lines(ctx, ctx.data(study), table)
    for draw in catalogue.study_artifacts(study):
        files, said = draw(ctx, ctx.data(study), Path(out_dir))
        paths += files
        lines += said
    return paths, lines + (excluded_counts(ctx.data(study)) or [f"excluded: none of {study}"])


def excluded_counts(data: study_data.StudyData) -> list[str]:
    """One line per reason: how many runs of the study it excluded."""
    counts = data.excluded.groupby("reason").size() if len(data.excluded) else pd.Series(dtype=int)
    return [f"excluded {int(n)} run(s) of {data.name}: {reason}" for reason, n in counts.items()]


__all__ = ["final_table", "learning_curves", "write_study_report", "study_report", "terminal_lines",
           "excluded_counts"]
