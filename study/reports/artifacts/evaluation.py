"""The evaluation part: Table 1 (DMC), training curves, CARLA, training stability, scalability, CycAug."""

from __future__ import annotations

import numpy as np
import pandas as pd

from agent.augment.vocabulary import title
from study.read import paper_cells
from study.read.cells import Cells
from study.reports import style
from study.reports.artifact import artifact
from study.reports.curves import FRAMES, curves_by, frames_axis, plot_curve
from study.reports.iqm import IQM_LABEL, iqm_by
from study.reports.labels import task_title
from study.reports.paper import paper_csv, pm
from study.reports.render import Table, no_runs
from study.reports.selection import drawn, used
from study.store import reading

OURS = {"none": "w/o DA", "pad_crop": "DrQ-V2", "rand_pr": "Rand PR", "cycling": "CycAug"}
"""How our DMC cells map onto the paper's methods (DrQ-V2 = DrQ-v2 with its PadCrop)."""
TRAINING_TASKS = ("finger_turn_hard", "hopper_hop", "quadruped_run", "walker_run")


DMC_WITHOUT_DA = "dmc_without_da"
"""The opt-in study of Table 1's w/o DA column (grids/dmc_without_da.yaml; the paper's table has none)."""


PAPER_BUDGET = 1_500_000
"""Table 1's budget (environment frames): where the published curves are read for the reference row."""


def method(op: str | None, scheme, published=None) -> str:
    """The paper's name of a run's method; an imported run is its agent's published results."""
    if isinstance(published, str):
        return f"{published} (published)"
    return OURS.get(scheme or op, title(scheme or op))


def keys(runs: pd.DataFrame) -> list[str]:
    """Each run's method key (:func:`study.reports.style.key`): its colour and legend place in every figure."""
    return [style.key(o, s, p) for o, s, p in zip(runs.op, runs.scheme, runs.published, strict=True)]


def methods(runs: pd.DataFrame) -> list[str]:
    return [method(o, s, p) for o, s, p in zip(runs.op, runs.scheme, runs.published, strict=True)]


def published_study(ctx, study: str | None):
    """The imported DrQ-v2 curves (``study import drqv2-curves``), to draw beside ``study``: None when the
    database holds none, or when ``study`` is that study itself."""
    from study.store.importers import DRQV2_STUDY

    if study == DRQV2_STUDY or DRQV2_STUDY not in ctx.store.studies():
        return None
    data = ctx.data(DRQV2_STUDY)
    return data if len(data.counted) else None


def _published_at(data, frame: int) -> pd.DataFrame:
    """Per task: runs, mean and std over seeds of the published return at ``frame``."""
    points = data.curves[data.curves.frame == frame]
    if points.empty:
        return pd.DataFrame(columns=["task", "method", "runs", "frame", "mean", "std"])
    agents = data.runs.set_index("run_id").published
    points = points.assign(method=points.run_id.map(agents).astype(str), task=points.task.map(task_title))
    return (points.groupby(["task", "method"]).agg(runs=("mean_return", "size"), frame=("frame", "max"),
                                                   mean=("mean_return", "mean"), std=("mean_return", "std"))
            .reset_index())


def _ours(ctx, studies: list[str]) -> tuple[pd.DataFrame, set[str]]:
    """Per task and method: runs, frame, mean and std over seeds of each run's mean final return, over the runs
    the current artifact draws from ``studies`` (each run once)."""
    parts = []
    for study in studies:
        data = ctx.data(study)
        parts.append(data.run_scores().merge(data.runs.loc[drawn(ctx, data), ["run_id", "op", "scheme", "published"]],
                                           on="run_id"))
    scores = pd.concat(parts, ignore_index=True).drop_duplicates("run_id") if parts else pd.DataFrame()
    if scores.empty:
        return pd.DataFrame(columns=["task", "method", "runs", "frame", "mean", "std"]), set()
    scores["method"] = methods(scores)
    scores["task"] = scores.task.map(task_title)
    agg = (scores.groupby(["task", "method"]).agg(runs=("score", "size"), frame=("frame", "max"),
                                                  mean=("score", "mean"), std=("score", "std")).reset_index())
    return agg, set(scores.run_id)


TABLE1_NOTE = (
    "Mean ± std over seeds of each run's mean return over its final evaluation (paper: 10 seeds x 10 "
    "episodes after 1.5M frames); n counts runs and frames are our runs' budget (each in a column's header when "
    "every task has the same): ours at each run's budget, and DrQ-v2's published curves (study import "
    "drqv2-curves) read at 1.5M frames where the database holds them; in bold, the best mean of the row among the "
    "paper's methods and among ours, each. Paper "
    "numbers of previous methods are from the A-LIX report, as in the paper. w/o DA (ours), which the "
    f"paper's table does not have, where the database holds the opt-in study {DMC_WITHOUT_DA} "
    "(grids/dmc_without_da.yaml).")


@artifact("DM Control Results", "table", "dmc",
          "done runs of DrQ-V2 (pad_crop), Rand PR and CycAug on the 12 DMC tasks at 1.5M frames, and of w/o DA "
          f"where the database holds the opt-in study {DMC_WITHOUT_DA}", draws=paper_cells.METHODS, also=(DMC_WITHOUT_DA,))
def table1(ctx):
    paper = paper_csv("table1_dmc.csv").assign(source="paper", runs=np.nan, frame=1_500_000)
    ours, used = _ours(ctx, ctx.studies_of(ctx.current))
    ours = ours.assign(source="ours")
    pub = published_study(ctx, ctx.study_name(ctx.current))
    reference = _published_at(pub, PAPER_BUDGET) if pub is not None else ours.iloc[:0]
    reference = reference[reference.task.isin(set(paper.task))].assign(source="published")  # Table 1's tasks
    parts = [p for p in (paper, reference, ours) if len(p)]
    frame = pd.concat(parts, ignore_index=True)[["task", "method", "source", "runs", "frame", "mean", "std"]]
    frame = frame.sort_values(["task", "source", "method"], kind="stable").reset_index(drop=True)
    frame["runs"] = frame.runs.astype("Int64")
    columns = ([f"{m} (paper)" for m in paper.method.unique()]
               + [f"{m} (published)" for m in sorted(reference.method.unique())]
               + [f"{m} (ours)" for m in sorted(ours.method.unique())])
    tasks = list(dict.fromkeys([*paper.task, *sorted(ours.task)]))
    wide = pd.DataFrame(index=tasks, columns=columns, dtype=object)
    means = pd.DataFrame(index=tasks + ["Average score"], columns=columns, dtype=float)
    counted = frame[frame.source != "paper"].groupby(["method", "source"]).runs.unique()
    uniform = {f"{m} ({src})": int(ns[0]) for (m, src), ns in counted.items() if len(ns) == 1}
    # the budget our runs had, said where their numbers are: a micro grid's 2k-frame runs are not "after 1.5M"
    budgets = frame[frame.source == "ours"].groupby("method").frame.unique()
    one_budget = {f"{m} (ours)": int(fs[0]) for m, fs in budgets.items() if len(fs) == 1}
    for r in frame.itertuples():
        col = f"{r.method} ({r.source})"
        per_cell = r.source != "paper" and col not in uniform  # runs differ between tasks: say it per cell
        at = r.source == "ours" and col not in one_budget  # so do budgets
        said = ", ".join(([f"n={r.runs}"] if per_cell else []) + ([f"{style.frames(r.frame)} frames"] if at else []))
        wide.loc[r.task, col] = pm(r.mean, r.std) + (f" ({said})" if said else "")
        means.loc[r.task, col] = r.mean
    average = means.loc[tasks].mean(axis=0, skipna=True)
    # The paper prints its own averages (computed before rounding the per-task numbers): show those.
    printed = paper_csv("table1_average.csv").set_index("method")["mean"]
    for m, v in printed.items():
        average[f"{m} (paper)"] = v
    counts = means.loc[tasks].notna().sum(axis=0)
    means.loc["Average score"] = average
    wide.loc["Average score"] = [("" if np.isnan(v) else f"{v:.2f}") + ("" if k in (0, len(tasks)) else f" ({k} tasks)")
                                 for v, k in zip(average, counts, strict=True)]
    best = _best_of_each_source(means, columns)
    display = wide.fillna("").reset_index(names="Tasks")
    display.columns = ["Tasks", *[col[:-1] + (f", n={uniform[col]}" if col in uniform else "")
                                  + (f", {style.frames(one_budget[col])} frames" if col in one_budget else "") + ")"
                                  for col in columns]]
    bold = best.reset_index(drop=True)
    bold.insert(0, "Tasks", False)
    averages = pd.DataFrame({"task": "Average score", "method": [col.rsplit(" (", 1)[0] for col in columns],
                             "source": [col.rsplit(" (", 1)[1][:-1] for col in columns], "runs": pd.NA,
                             "frame": pd.NA, "mean": average.to_numpy(), "std": np.nan})
    frame = pd.concat([frame.astype({"runs": object, "frame": object}), averages.astype({"runs": object,
                                                                                          "frame": object})],
                      ignore_index=True)
    return Table(frame, display, bold, TABLE1_NOTE), used


def _best_of_each_source(means: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """Per row, the best mean among the paper's methods, among the published ones and among ours (set in bold)."""
    best = pd.DataFrame(False, index=means.index, columns=columns)
    for source in ("paper", "published", "ours"):
        cols = [col for col in columns if col.endswith(f"({source})")]
        if cols:
            part = means[cols]
            best[cols] = part.eq(part.max(axis=1), axis=0) & part.notna()
    return best


@artifact("DMC Training", "figure", "dmc", "evaluation curves of the DMC runs on the four representative tasks",
          grid=(1, 4), panel=(4.0, 3.2), draws=paper_cells.methods(TRAINING_TASKS, without_da=False))
def dmc_training(ctx, axes):
    """Our methods' curves on the four tasks and, where the database holds them (``study import drqv2-curves``),
    DrQ-v2's published curves up to the same budget, dashed."""
    data = ctx.data(ctx.study_name(ctx.current))
    data.runs["method"] = methods(data.runs)
    data.runs["key"] = keys(data.runs)
    where = drawn(ctx, data) | (data.runs.published.notna() & data.runs.task.isin(TRAINING_TASKS))
    curves = curves_by(data, ["task", "method", "key"], where)
    pub = published_study(ctx, data.name)
    budget = data.counted.final_frame.max() if len(data.counted) else PAPER_BUDGET
    reference = pd.DataFrame(columns=["task", "method", "frame", "mean", "std", "runs"])
    if pub is not None:
        pub.runs["method"] = methods(pub.runs)
        reference = curves_by(pub, ["task", "method"], pub.runs.task.isin(TRAINING_TASKS))
        reference = reference[reference.frame <= budget]
    for ax, task in zip(axes.flat, TRAINING_TASKS, strict=True):
        sub = curves[curves.task == task]
        for (m, key), g in sub.groupby(["method", "key"]):
            plot_curve(ax, g, m, key=key, **({"ls": "--"} if key == style.PUBLISHED else {}))
        for m, g in reference[reference.task == task].groupby("method"):
            ax.plot(g.frame, g["mean"], ls="--", color=style.color(style.PUBLISHED), lw=1.2, label=m,
                    gid=style.PUBLISHED)
        frames_axis(ax)
        ax.set_title(task_title(task))
        if sub.empty and not (reference.task == task).any():
            no_runs(ax)
    style.figure_legend(axes.flat)
    return set(data.counted.run_id[where.reindex(data.counted.index, fill_value=False)])


CARLA_STEPS = {"100k": 100_000, "200k": 200_000}
"""The CARLA table's columns: returns after these many agent steps (the paper's caption)."""


def _carla_at_steps(ctx, study: str) -> tuple[pd.DataFrame, set[str]]:
    """Per weather, method and column of :data:`CARLA_STEPS`: runs, mean and std over seeds of each run's mean
    return at the evaluation after that many agent steps (frame = steps x the run's action repeat)."""
    from agent.carla import WEATHERS
    from agent.config import EnvConfig

    data = ctx.data(study)
    runs = data.counted[drawn(ctx, data).reindex(data.counted.index, fill_value=False)]
    runs = runs.assign(method=methods(runs), repeat=[cfg.get("env", {}).get("action_repeat", EnvConfig.action_repeat)
                                                     for cfg in runs.config])
    points = data.curves.merge(runs[["run_id", "method", "repeat"]], on="run_id")
    parts = [points[points.frame == points.repeat * n].assign(steps=label) for label, n in CARLA_STEPS.items()]
    at = pd.concat(parts, ignore_index=True) if len(points) else points.assign(steps=pd.Series(dtype=str))
    at = at.assign(weather=at.task.map(WEATHERS))
    agg = (at.groupby(["weather", "method", "steps"]).agg(runs=("mean_return", "size"), mean=("mean_return", "mean"),
                                                         std=("mean_return", "std")).reset_index())
    return agg, set(at.run_id)


@artifact("CARLA Results", "table", "carla", "done runs of grids/carla.yaml (4 weathers x 4 methods x 5 seeds), "
          "read after 100k and 200k agent steps", draws=paper_cells.METHODS)
def carla_table(ctx):
    paper = paper_csv("table2_carla.csv")
    ours, used = _carla_at_steps(ctx, ctx.study_name(ctx.current))
    frame = paper.rename(columns={"mean": "paper_mean", "std": "paper_std"}).merge(
        ours[["weather", "method", "steps", "runs", "mean", "std"]], on=["weather", "method", "steps"], how="left")
    frame["runs"] = frame.runs.astype("Int64")
    display = pd.DataFrame({"Weather": frame.weather, "method": frame.method, "steps": frame.steps,
                            "paper": [pm(m, s, 1) for m, s in zip(frame.paper_mean, frame.paper_std, strict=True)],
                            "ours": [pm(m, s, 1) for m, s in zip(frame["mean"], frame["std"], strict=True)],
                            "runs (ours)": frame.runs.astype(object).where(frame.runs.notna(), "")})
    note = ("Mean ± std over seeds of each run's mean return over the 20 evaluation episodes after 100k and 200k "
            "agent steps (paper: 5 seeds x 20 evaluation runs); steps are agent steps, 4 frames each.")
    return Table(frame, display, note=note), used


@artifact("CARLA Training", "figure", "carla", "evaluation curves of the done runs of grids/carla.yaml, per weather",
          grid=(1, 4), panel=(4.0, 3.2), draws=paper_cells.methods())
def carla_training(ctx, axes):
    from agent.carla import WEATHERS

    data = ctx.data(ctx.study_name(ctx.current))
    data.runs["method"] = methods(data.runs)
    data.runs["key"] = keys(data.runs)
    where = drawn(ctx, data)
    curves = curves_by(data, ["task", "method", "key"], where)
    for ax, (task, weather) in zip(axes.flat, WEATHERS.items(), strict=True):
        frames_axis(ax)
        ax.set_title(weather)
        sub = curves[curves.task == task]
        for (m, key), g in sub.groupby(["method", "key"]):
            plot_curve(ax, g, m, key=key)
        if sub.empty:
            no_runs(ax)
    style.figure_legend(axes.flat)
    return set(data.counted.run_id[where.reindex(data.counted.index, fill_value=False)])


@artifact("Variance", "figure", "stability",
          "train metrics q_variance and q_target_variance of runs with CycAug and the other fusion schemes",
          grid=(1, 2), panel=(5.0, 3.5),
          draws=paper_cells.VARIANCE)
def variance(ctx, axes):
    data = ctx.data(ctx.study_name(ctx.current))
    m = reading.train_metrics(ctx.store, data.name, ["q_variance", "q_target_variance"]) if data.name else None
    used = set()
    for ax, name, heading in zip(axes.flat, ("q_variance", "q_target_variance"), ("Q Variance", "Q-Target Variance"),
                               strict=True):
        ax.set_title(heading)
        frames_axis(ax, f"{heading} (log scale)")
        if m is None or m.empty:
            no_runs(ax, f"train metric {name}")
            continue
        mine = data.counted[drawn(ctx, data).reindex(data.counted.index, fill_value=False)]
        sub = m[(m.name == name) & m.run_id.isin(mine.run_id)].merge(mine[["run_id", "op", "scheme"]], on="run_id")
        sub["method"] = [title(s or o) for o, s in zip(sub.op, sub.scheme, strict=True)]
        sub["key"] = [s or o for o, s in zip(sub.op, sub.scheme, strict=True)]
        agg = sub.groupby(["method", "key", "frame"])["value"].agg(mean="mean", std="std", runs="count").reset_index()
        for (meth, key), g in agg.groupby(["method", "key"]):
            plot_curve(ax, g, f"{meth} (n={g.runs.max()})", key=key)
        if len(agg):
            style.log_y(ax)
        else:
            no_runs(ax, f"train metric {name}")
        used |= set(sub.run_id)
    style.figure_legend(axes.flat)
    return used


def _bars(ctx, ax, res: pd.DataFrame, labels: list[str], title: str) -> None:
    ax.set_title(title)
    ax.set_ylabel(IQM_LABEL)
    ax.grid(alpha=0.3, axis="y")
    if res.empty:
        no_runs(ax)
        return
    err = np.vstack([res.iqm - res.low, res.high - res.iqm]).astype(float)
    ax.bar(labels, res.iqm.astype(float), yerr=err, capsize=4, color=[style.color(k) for k in res.key])
    ax.tick_params(axis="x", rotation=90)  # upright labels of neighbouring bars would run together


@artifact("scalability", "figure", "scalability",
          "done runs of CycAug over PC + one other op (more types) and PC+PR + a third op (more quantities)",
          grid=(1, 3), panel=(4.0, 4.8), draws=paper_cells.SCALABILITY)
def scalability(ctx, axes):
    """The paper's three panels (0.34, 0.32 and 0.32 of the line; its images are not in the LaTeX): left, more
    types, and for more quantities the final performance (middle) and the sample efficiency its text speaks of,
    "PC+PR+CS attains superior sample efficiency versus PC+PR" (right: the curves)."""
    data = ctx.data(ctx.study_name(ctx.current))
    types = _by_added_op(iqm_by(ctx, data, ["ops"], drawn(ctx, data, 0)))
    _bars(ctx, axes[0, 0], types, list(types.ops), "More types: CycAug(PC + X)")
    more = drawn(ctx, data, 1) | (drawn(ctx, data, 0) & (data.runs.ops == "PC+PR"))  # PC+PR is where both start
    quantities = _by_added_op(iqm_by(ctx, data, ["ops"], more))
    _bars(ctx, axes[0, 1], quantities, list(quantities.ops), "More quantities: CycAug(PC+PR + X)")
    style.share_y(axes.flat[:2])
    ax = axes[0, 2]
    ax.set_title("More quantities: training curves")
    frames_axis(ax, "evaluation return")
    curves = curves_by(data, ["ops"], more)
    for ops, g in curves.groupby("ops"):
        plot_curve(ax, g, ops, key=_added_key(ops))
    if curves.empty:
        no_runs(ax)
    style.legend(ax)
    return used(types, quantities)


def _added(ops: str) -> str:
    """The op a CycAug cell adds to PadCrop or to PC+PR: its last member."""
    return str(ops).split("+")[-1]


def _added_key(ops: str) -> str:
    """The colour key of a CycAug cell: the op it adds; CycAug itself (PC+PR) in CycAug's colour."""
    from agent.augment import PAPER_ABBREVIATIONS

    return "cycling" if ops == "PC+PR" else PAPER_ABBREVIATIONS.get(_added(ops), "cycling")


def _by_added_op(res: pd.DataFrame) -> pd.DataFrame:
    """Bars of CycAug cells keyed and coloured by the op each adds (the last member), in the paper's order,
    fewer members first."""
    res = res.assign(key=[_added_key(o) for o in res.ops])
    return res.iloc[sorted(range(len(res)), key=lambda i: (res.ops.iloc[i].count("+"), style.rank(res.key.iloc[i])))
                    ].reset_index(drop=True)


@artifact("CycAug", "figure", "dmc", "aug_schedule rows of CycAug runs (which op is active from which step)",
          panel=(9.0, 4.4), draws=(Cells("CycAug runs", {"scheme": "cycling"}),))
def cycaug(ctx, axes):
    data = ctx.data(ctx.study_name(ctx.current))
    ax = axes[0, 0]
    ax.set_title("The operation active over training (first seed of each task)")
    ax.set_xlabel(FRAMES)
    runs = data.counted[drawn(ctx, data).reindex(data.counted.index, fill_value=False)]
    sched = reading.aug_schedule(ctx.store, data.name) if data.name and len(runs) else pd.DataFrame()
    if sched.empty:
        no_runs(ax, "aug_schedule of cycling runs")
        return set()
    sched = sched[sched.run_id.isin(runs.run_id)]
    runs = runs[runs.run_id.isin(sched.run_id)]
    first = runs.sort_values(["task", "seed"]).groupby("task").head(1)
    ops = style.sorted_methods(sched.op.unique())
    colors = {op: style.color(op) for op in ops}
    for row, r in enumerate(first.itertuples()):
        repeat = r.config.get("env", {}).get("action_repeat", 2)
        s = sched[sched.run_id == r.run_id].sort_values("step")
        starts = s.step.to_numpy() * repeat
        ends = np.append(starts[1:], r.train_frames)
        ax.broken_barh([(a, b - a) for a, b in zip(starts, ends, strict=True)], (row - 0.4, 0.8),
                       facecolors=[colors[o] for o in s.op])
    per_task = runs.groupby("task").size()
    ax.set_yticks(range(len(first)), [f"{r.task} (seed {r.seed} of {per_task[r.task]})" for r in first.itertuples()])
    ax.xaxis.set_major_formatter(style.FRAMES_FORMATTER)
    from matplotlib.patches import Patch

    style.figure_legend(axes.flat, ncol=len(ops), handles=[Patch(color=colors[o], label=title(o), gid=o)
                                                           for o in ops])
    return set(runs.run_id)
