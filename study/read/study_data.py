"""What is known about one study: its runs, which of them count, their curves and final scores.

The one reader behind every report artifact, the per-study report, the notebook API
(:mod:`study.results`) and ``study status``. Cells are described by each run's *resolved*
augmentation (``runs.config``), never by the grid's axis syntax, so ``augmentation: [...]``,
``augmentation.name``, ``zip`` and ``include`` all give the same attributes.

What counts (one rule, printed in every report and in docs/reports.md):

1. Only runs with status ``done`` count. Pending, running, failed and preempted runs are excluded
   ("status failed", ...), so a partial study reports on what has finished; skipped ones (seeds an adaptive
   study does not run) with why ("skipped: <reason>").
2. A run's final score is its evaluation at its frame budget (``RunConfig.final_frame``). A done run
   without that evaluation, with fewer episodes there than its config asked for, or with a non-finite
   return there is excluded as incomplete, with the reason.
3. No counted run is dropped: where a cell has unequal numbers of runs per task, the stratified
   bootstrap resamples each task's runs on their own (score matrices are NaN-padded, NaN = no run).
4. A cell with no counted run is a *missing cell*: artifacts draw nothing for it and the index lists it.
5. Curves are not scores: they also draw unfinished runs (not done) up to their latest evaluation, and a
   figure that does says it is in progress; every score, statistic and table counts done runs only.
Nothing is imputed and nothing raises on a partial study: an artifact without data says "no runs yet".
Means over episodes propagate NaN (a curve point with a NaN episode is NaN).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pandas as pd

from agent.augment import AUGMENTATIONS
from agent.augment.vocabulary import cell_attributes, remember_vocabulary
from agent.config import RunConfig
from study.read.progress import is_unfinished
from study.store import reading

POLICY = [
    "only runs with status done count (pending, running, failed, preempted and skipped are excluded)",
    "a run's final score is its evaluation at its frame budget; a done run without it, with fewer episodes there "
    "than its config asked for, or with a non-finite return there is excluded as incomplete",
    "no counted run is dropped: cells with unequal runs per task are bootstrapped per task (stratified)",
    "cells without a counted run are missing: drawn as absent, listed in the index; nothing is imputed",
    "curves also draw unfinished runs up to their latest evaluation, marked in progress (the mean at a frame "
    "averages the runs evaluated there); every score, statistic and table counts done runs only",
]
POLICY_LINE = ("done runs only, each scored at its frame budget; none dropped, none imputed (docs/reports.md, "
               "What counts; the report's .md files give it whole)")
""":data:`POLICY` in one line, for the terminal."""
FUSION_SCHEMES = tuple(n for n in AUGMENTATIONS if AUGMENTATIONS[n].is_fusion)
"""composing, cycling, mixing, sampling: the schemes whose ``ops`` are members (the ops declare it)."""
CURVE_COLUMNS = ["run_id", "cell", "task", "seed", "frame", "mean_return", "episodes"]
ATTRIBUTES = ("op", "strength", "strength_lo", "strength_hi", "strength_range", "diversity", "scheme", "ops",
              "interval_steps", "published")


@dataclasses.dataclass
class StudyData:
    name: str
    runs: pd.DataFrame
    """Every run of the study (``reading.runs``) plus cell attributes, ``final_frame``, ``counted``, ``reason``."""
    curves: pd.DataFrame
    """Counted runs, per evaluated frame: run_id, cell, task, seed, frame, mean_return, episodes."""
    finals: pd.DataFrame
    """Counted runs' final-evaluation episodes: run_id, cell, task, seed, frame, episode, return."""
    partial: pd.DataFrame = dataclasses.field(default_factory=lambda: pd.DataFrame(columns=CURVE_COLUMNS))
    """Unfinished runs' evaluations so far, the columns of ``curves``: drawn as curves in progress, never
    counted (kept apart from ``curves`` so that nothing that scores reads them by accident)."""

    @property
    def counted(self) -> pd.DataFrame:
        return self.runs[self.runs.counted]

    @property
    def unfinished(self) -> pd.Series:
        """Which runs are not done yet: a mask over ``runs`` (:func:`is_unfinished`)."""
        return is_unfinished(self.runs)

    @property
    def excluded(self) -> pd.DataFrame:
        return self.runs.loc[~self.runs.counted, ["run_id", "cell", "task", "seed", "reason"]]

    @property
    def simulated(self) -> bool:
        """Whether any counted run's results came from the simulate executor (not from training)."""
        return bool(self.counted.runtime.map(is_simulated).any()) if len(self.counted) else False

    def missing_cells(self) -> list[str]:
        return sorted(set(self.runs.cell) - set(self.counted.cell))

    def run_scores(self) -> pd.DataFrame:
        """One row per counted run: run_id, cell, task, seed, frame, score (mean final return), episodes."""
        if self.finals.empty:
            return pd.DataFrame(columns=["run_id", "cell", "task", "seed", "frame", "score", "episodes"])
        return (self.finals.groupby(["run_id", "cell", "task", "seed", "frame"], as_index=False)["return"]
                .agg(score="mean", episodes="count"))


def is_simulated(runtime: Any) -> bool:
    return isinstance(runtime, dict) and bool(runtime.get("simulated"))


def empty(name: str) -> StudyData:
    runs = pd.DataFrame(columns=["run_id", "study", "cell", "cell_key", "params", "task", "seed", "status",
                                 "train_frames", "config", "runtime", "skip_reason", *ATTRIBUTES, "final_frame", "eval_episodes",
                                 "last_frame", "last_episodes", "counted", "reason"])
    return StudyData(name, runs.astype({"counted": bool}), pd.DataFrame(columns=CURVE_COLUMNS),
                     pd.DataFrame(columns=["run_id", "cell", "task", "seed", "frame", "episode", "return"]))


def run_attributes(config: dict) -> dict[str, Any]:
    """Cell attributes of a run: of its resolved augmentation, or for an imported run (``study import``) no op
    and ``published`` naming the agent whose published results it holds."""
    if config.get("imported"):
        return {**cell_attributes("none"), "op": None, "published": str(config.get("agent", "imported"))}
    return cell_attributes(config.get("augmentation"))


def _final_frame(config: dict) -> float:
    if config.get("imported"):  # a published curve's budget is its last published frame
        return float(config.get("train_frames", math.nan))
    try:
        return float(RunConfig.from_dict(config).final_frame)
    except Exception:  # noqa: BLE001 - an unreadable stored config: the run cannot be judged, so it is excluded
        return math.nan


def reasons(runs: pd.DataFrame, finals: pd.DataFrame) -> pd.Series:
    """Why each run does not count ('' if it counts); ``runs`` has status, final_frame, eval_episodes,
    last_frame and last_episodes (its last evaluation, whose episodes are ``finals``)."""
    finite = finals.groupby("run_id")["return"].agg(lambda r: bool(np.isfinite(r.to_numpy(float)).all()))
    j = runs[["run_id", "status", "skip_reason", "final_frame", "eval_episodes", "last_frame", "last_episodes"]].join(
        finite.rename("finite"), on="run_id")
    out = []
    for r in j.itertuples():
        if r.status == "skipped":
            out.append(f"skipped: {r.skip_reason}")
        elif r.status != "done":
            out.append(f"status {r.status}")
        elif math.isnan(r.final_frame):
            out.append("unreadable config")
        elif pd.isna(r.last_frame):
            out.append("incomplete: no evaluation")
        elif r.last_frame != r.final_frame:
            out.append(f"incomplete: no evaluation at its budget (last at {int(r.last_frame)} of "
                       f"{int(r.final_frame)} frames)")
        elif r.last_episodes < r.eval_episodes:
            out.append(f"incomplete: {int(r.last_episodes)} of {int(r.eval_episodes)} final evaluation episodes")
        elif not r.finite:
            out.append("incomplete: a non-finite return in its final evaluation")
        else:
            out.append("")
    return pd.Series(out, index=runs.index, dtype=object)


def load(store, study: str) -> StudyData:
    """Read one study and apply the rule of what counts. A study absent from the database is empty."""
    runs = reading.runs(store, study)
    if runs.empty:
        return empty(study)
    remember_vocabulary(runs.config)
    attrs = pd.DataFrame([run_attributes(c) for c in runs.config], index=runs.index, columns=list(ATTRIBUTES))
    runs = pd.concat([runs, attrs], axis=1)
    runs["final_frame"] = [_final_frame(c) for c in runs.config]
    runs["eval_episodes"] = [int(c.get("eval_episodes", 0) or 0) for c in runs.config]
    finals = reading.final_episodes(store, study)
    last = finals.groupby("run_id").agg(last_frame=("frame", "max"), last_episodes=("episode", "count"))
    runs = runs.join(last, on="run_id")
    runs["last_frame"] = pd.to_numeric(runs.last_frame).astype(float)
    runs["last_episodes"] = pd.to_numeric(runs.last_episodes).astype(float)
    runs["reason"] = reasons(runs, finals)
    runs["counted"] = runs.reason == ""
    keys = runs.loc[runs.counted, ["run_id", "cell", "task", "seed"]]
    points = reading.eval_curve_points(store, study)
    unfinished = runs.loc[is_unfinished(runs), ["run_id", "cell", "task", "seed"]]
    finals = finals.merge(keys, on="run_id")
    return StudyData(study, runs.reset_index(drop=True), points.merge(keys, on="run_id"), finals,
                     points.merge(unfinished, on="run_id")[CURVE_COLUMNS])


def score_matrix(values: pd.DataFrame, value: str) -> np.ndarray:
    """``(runs, tasks)`` of ``value`` per task (tasks sorted, rows in seed order), NaN-padded where a
    task has fewer entries than the longest: the stratified bootstrap treats NaN as no run."""
    columns = [g.sort_values([c for c in ("seed", "episode") if c in g])[value].to_numpy(float)
               for _, g in values.groupby("task", sort=True)]
    if not columns:
        return np.empty((0, 0))
    out = np.full((max(len(c) for c in columns), len(columns)), np.nan)
    for j, c in enumerate(columns):
        out[:len(c), j] = c
    return out


def matrix(finals: pd.DataFrame, protocol: str) -> np.ndarray:
    """The final scores of some counted runs as a NaN-padded ``(rows, tasks)`` matrix.

    ``runs``: a row is a run, its score the mean of its final episodes. ``episodes`` (the paper's
    protocol, "the IQM of the 10 evaluation episode returns" of 10 seeds): a row is one
    final-evaluation episode of one run.
    """
    if protocol == "episodes":
        return score_matrix(finals, "return")
    if protocol != "runs":
        raise ValueError(f"unknown protocol {protocol!r}; valid: episodes, runs")
    scores = finals.groupby(["task", "seed", "run_id"], as_index=False)["return"].mean()
    return score_matrix(scores, "return")
