"""``study report``: learning curves and a table of final returns for one study.

Data policy (printed with every report): only runs whose status is ``done`` count; a run's final
score is the mean return of its evaluation episodes at its last evaluated frame, which for a done
run is its training budget; a cell's (runs x tasks) score matrix keeps the seeds that are done on
every task of the cell, and the report lists every run it left out and why.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from study.analysis.stats import DEFAULT_REPS, SCORE_SCALE, iqm_intervals  # noqa: E402
from study.errors import ConfigError  # noqa: E402
from study.store import Store  # noqa: E402

FLOAT_FORMAT = "%.6g"


@dataclasses.dataclass
class StudyData:
    runs: pd.DataFrame
    """One row per run (see :meth:`Store.runs_frame`)."""
    episodes: pd.DataFrame
    """Evaluation episodes of done runs (see :meth:`Store.episodes_frame`)."""
    excluded: pd.DataFrame
    """Runs left out: run_id, cell, task, seed, reason."""


def load_study(store: Store, study: str) -> StudyData:
    runs = store.runs_frame(study)
    if runs.empty:
        known = store.studies()
        raise ConfigError(f"no study {study!r} in {store.url}; studies there: {', '.join(known) or '(none)'}")
    done = runs[runs.status == "done"]
    excluded = runs[runs.status != "done"].assign(reason=lambda d: "status " + d.status)
    episodes = store.episodes_frame(study)
    episodes = episodes[episodes.run_id.isin(done.run_id)]
    return StudyData(runs=runs, episodes=episodes,
                     excluded=excluded[["run_id", "cell", "task", "seed", "reason"]].reset_index(drop=True))


def learning_curves(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per cell, task and frame: mean, std and count over runs of each run's mean episode return."""
    per_run = episodes.groupby(["cell", "task", "run_id", "frame"], as_index=False)["return"].mean()
    return (per_run.groupby(["cell", "task", "frame"])["return"]
            .agg(mean="mean", std="std", runs="count").reset_index())


def final_scores(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per run: cell, task, seed, frame (its last evaluation), score (mean return), episodes."""
    last = episodes.groupby("run_id")["frame"].transform("max")
    final = episodes[episodes.frame == last]
    return (final.groupby(["cell", "task", "seed", "run_id", "frame"])["return"]
            .agg(score="mean", episodes="count").reset_index())


def score_matrices(finals: pd.DataFrame, scale: float) -> tuple[dict[str, np.ndarray], pd.DataFrame]:
    """``{cell: (seeds, tasks)}`` normalised by ``scale``, keeping seeds done on every task of the cell."""
    matrices, dropped = {}, []
    for cell, group in finals.groupby("cell"):
        table = group.pivot(index="seed", columns="task", values="score").sort_index(axis=0).sort_index(axis=1)
        complete = table.dropna()
        for seed in table.index.difference(complete.index):
            dropped.append({"cell": cell, "seed": seed, "reason": "not done on every task of the cell"})
        if len(complete):
            matrices[cell] = complete.to_numpy() / scale
    return matrices, pd.DataFrame(dropped, columns=["cell", "seed", "reason"])


def final_table(finals: pd.DataFrame, reps: int, seed: int = 0, suite: str = "dmc") -> pd.DataFrame:
    """Per cell and task: runs, mean and std of final returns; per cell: IQM and 95% CI over runs x tasks."""
    scale = SCORE_SCALE[suite]
    per_task = (finals.groupby(["cell", "task"])
                .agg(runs=("score", "size"), frame=("frame", "max"), mean_return=("score", "mean"),
                     std_return=("score", "std"))
                .reset_index())
    matrices, _ = score_matrices(finals, scale)
    intervals = iqm_intervals(matrices, reps=reps, seed=seed) if matrices else {}
    iq = pd.DataFrame([(c, *v) for c, v in intervals.items()],
                      columns=["cell", "iqm_norm", "ci95_low_norm", "ci95_high_norm"])
    return per_task.merge(iq, on="cell", how="left").sort_values(["cell", "task"]).reset_index(drop=True)


def plot_curves(curves: pd.DataFrame, tasks: list[str], axes) -> None:
    """One panel per task: mean evaluation return vs environment frames per cell, band = +-1 std."""
    for ax, task in zip(np.atleast_1d(axes), tasks, strict=False):
        sub = curves[curves.task == task]
        if sub.empty:
            ax.text(0.5, 0.5, "no finished runs yet", ha="center", va="center", transform=ax.transAxes)
        for cell, group in sub.groupby("cell"):
            line, = ax.plot(group.frame, group["mean"], marker="o", label=f"{cell} (n={group.runs.max()})")
            std = group["std"].fillna(0)
            ax.fill_between(group.frame, group["mean"] - std, group["mean"] + std, color=line.get_color(),
                            alpha=0.2)
        ax.set_title(task)
        ax.set_xlabel("environment frames")
        ax.set_ylabel("evaluation return")
        ax.grid(alpha=0.3)
        if not sub.empty:
            ax.legend(fontsize=8)


def to_markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    fmt = [[FLOAT_FORMAT % v if isinstance(v, float) else str(v) for v in row] for row in df.itertuples(index=False)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in fmt]
    return "\n".join(lines) + "\n"


def write_report(store: Store, study: str, out_dir: str | Path, reps: int = DEFAULT_REPS,
                 seed: int = 0) -> list[Path]:
    data = load_study(store, study)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = sorted(data.runs.task.unique())
    written = []

    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.8), squeeze=False)
    plot_curves(learning_curves(data.episodes), tasks, axes[0])
    fig.suptitle(f"{study}: evaluation return (mean over runs, band = 1 std)")
    fig.tight_layout()
    for ext in ("png", "pdf"):
        path = out / f"learning_curves.{ext}"
        fig.savefig(path, dpi=120, metadata={"CreationDate": None} if ext == "pdf" else None)
        written.append(path)
    plt.close(fig)

    finals = final_scores(data.episodes)
    table = final_table(finals, reps=reps, seed=seed)
    table.to_csv(out / "final_returns.csv", index=False, float_format=FLOAT_FORMAT)
    notes = [f"# {study}: final evaluation returns", "",
             "Per cell and task: runs behind each number, the evaluated frame (environment frames), mean and "
             "std over runs of each run's mean final return. Per cell: IQM of scores normalised by 1000 "
             f"over runs x tasks, with a 95% stratified-bootstrap interval (rliable, {reps} repetitions, seed {seed}).",
             "", to_markdown(table)]
    if len(data.excluded):
        notes += ["", "Excluded runs:", "", to_markdown(data.excluded)]
    (out / "final_returns.md").write_text("\n".join(notes))
    written += [out / "final_returns.csv", out / "final_returns.md"]
    return written
