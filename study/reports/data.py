"""What the reports know about one study: its runs, which of them count, their curves and final scores.

Missing-data policy (one for every artifact, printed in every report and in docs/reports.md):

1. Only runs with status ``done`` count. Pending, running, failed and preempted runs are excluded
   ("status failed", ...), so a partial study reports on what has finished.
2. A done run counts only if its last evaluation reached its own training budget
   (``train_frames`` of the config it ran) and that evaluation has every episode the config asked for
   (``eval_episodes``); otherwise it is excluded as "short of budget" or "incomplete final evaluation".
3. Aggregates over runs x tasks (IQM and its interval) need a rectangle: a cell keeps the seeds that
   count on *every* task of the cell; the others are listed as "seed not on every task of the cell"
   and still appear in per-task numbers (mean +- std, curves).
4. A cell with no counted run is a *missing cell*: artifacts draw nothing for it and the index lists it.
Nothing is imputed and nothing raises on a partial study: an artifact without data says "no runs yet".
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pandas as pd

from study.store import reading

POLICY = [
    "only runs with status done count (pending, running, failed, preempted are excluded)",
    "a done run counts only if its last evaluation reached its training budget (train_frames, environment frames) "
    "with every evaluation episode its config asked for",
    "IQM over runs x tasks keeps, per cell, the seeds that count on every task of the cell",
    "cells without a counted run are missing: drawn as absent, listed in the index; nothing is imputed",
]

STRENGTH_KEYS = {"pad_crop": "pad", "rand_pr": "strength", "pad_resize_hd": "strength",
                 "crop_shift_hd": "strength", "translate_hd": "strength", "rotate": "degrees",
                 "cutout": "size", "color_jitter": "strength"}
"""Which parameter of each op is its strength (the knob that sets its hardness)."""
FUSION_SCHEMES = ("composing", "sampling", "mixing", "cycling")
ABBREV = {"pad_crop": "PC", "rand_pr": "PR", "pad_resize_hd": "PR", "crop_shift_hd": "CS",
          "translate_hd": "Tr", "rotate": "Ro", "cutout": "Co", "color_jitter": "CJ", "none": "none"}
"""The paper's abbreviations (table:fusion). 'Co' is not spelled out in the paper; we read it as Cutout."""
OP_TITLES = {"none": "w/o DA", "pad_crop": "PadCrop", "rand_pr": "Rand PR", "pad_resize_hd": "PadResize-HD",
             "crop_shift_hd": "CropShift-HD", "translate_hd": "Translate-HD", "rotate": "Rotate",
             "cutout": "Cutout", "color_jitter": "Color Jitter", "composing": "Composing",
             "sampling": "Sampling", "mixing": "Mixing", "cycling": "CycAug"}


def aug_name(spec: Any) -> str:
    return spec if isinstance(spec, str) else (spec or {}).get("name", "none")


def cell_attributes(params: dict[str, Any]) -> dict[str, Any]:
    """The study axes an artifact plots against, read from a cell's resolved augmentation spec.

    op, strength (mean of a range), strength_lo/hi, strength_range (hi - lo), diversity (D; inf for
    unlimited), scheme (fusion), ops (member abbreviations, sorted), interval_steps (CycAug).
    """
    aug = params.get("augmentation", "none")
    aug = {"name": aug} if isinstance(aug, str) else dict(aug or {})
    name = aug.get("name", "none")
    out: dict[str, Any] = {"op": name, "strength": math.nan, "strength_lo": math.nan, "strength_hi": math.nan,
                           "strength_range": math.nan, "diversity": math.nan, "scheme": None, "ops": None,
                           "interval_steps": math.nan}
    if name in FUSION_SCHEMES:
        members = [aug_name(m) for m in aug.get("ops", [])]
        out.update(scheme=name, ops="+".join(ABBREV.get(m, m) for m in members),
                   interval_steps=aug.get("interval_steps", math.nan))
        return out
    value = aug.get(STRENGTH_KEYS.get(name, ""))
    if isinstance(value, (list, tuple)) and len(value) == 2:
        lo, hi = float(value[0]), float(value[1])
    elif isinstance(value, (int, float)):
        lo = hi = float(value)
    else:
        lo = hi = math.nan
    out.update(strength=(lo + hi) / 2, strength_lo=lo, strength_hi=hi, strength_range=hi - lo)
    if name in STRENGTH_KEYS:
        d = aug.get("diversity")
        out["diversity"] = math.inf if d is None and name.endswith("_hd") else (math.nan if d is None else float(d))
    return out


@dataclasses.dataclass
class StudyData:
    name: str
    runs: pd.DataFrame
    """Every run of the study (Store.runs_frame) plus cell attributes, ``counted`` and ``reason``."""
    curves: pd.DataFrame
    """Counted runs, per evaluated frame: run_id, cell, task, seed, frame, mean_return, episodes."""
    finals: pd.DataFrame
    """Counted runs' final-evaluation episodes: run_id, cell, task, seed, frame, episode, return."""

    @property
    def counted(self) -> pd.DataFrame:
        return self.runs[self.runs.counted]

    @property
    def excluded(self) -> pd.DataFrame:
        return self.runs.loc[~self.runs.counted, ["run_id", "cell", "task", "seed", "reason"]]

    def missing_cells(self) -> list[str]:
        have = set(self.counted.cell)
        return sorted(set(self.runs.cell) - have)

    def run_scores(self) -> pd.DataFrame:
        """One row per counted run: cell, task, seed, run_id, frame, score (mean final return), episodes."""
        if self.finals.empty:
            return pd.DataFrame(columns=["run_id", "cell", "task", "seed", "frame", "score", "episodes"])
        return (self.finals.groupby(["run_id", "cell", "task", "seed", "frame"], as_index=False)["return"]
                .agg(score="mean", episodes="count"))


def empty(name: str) -> StudyData:
    runs = pd.DataFrame(columns=["run_id", "study", "cell", "cell_key", "params", "task", "seed", "status",
                                 "train_frames", "config", *cell_attributes({}), "eval_episodes", "last_frame",
                                 "last_episodes", "counted", "reason"])
    return StudyData(name, runs.astype({"counted": bool}),
                     pd.DataFrame(columns=["run_id", "cell", "task", "seed", "frame", "mean_return", "episodes"]),
                     pd.DataFrame(columns=["run_id", "cell", "task", "seed", "frame", "episode", "return"]))


def load(store, study: str) -> StudyData:
    """Read one study and apply the missing-data policy. A study absent from the database is empty."""
    runs = store.runs_frame(study)
    if runs.empty:
        return empty(study)
    attrs = pd.DataFrame([cell_attributes(p) for p in runs.params], index=runs.index)
    runs = pd.concat([runs, attrs], axis=1)
    runs["eval_episodes"] = [c.get("eval_episodes", 0) for c in runs.config]
    finals = reading.final_episodes(store, study)
    last = finals.groupby("run_id").agg(last_frame=("frame", "max"), last_episodes=("episode", "count"))
    runs = runs.join(last, on="run_id")
    runs["last_frame"] = pd.to_numeric(runs.last_frame).astype(float)
    runs["last_episodes"] = pd.to_numeric(runs.last_episodes).astype(float)
    reason = np.where(runs.status != "done", "status " + runs.status.astype(str), "")
    short = (runs.status == "done") & ~(runs.last_frame.fillna(-1) >= runs.train_frames)
    reason = np.where((reason == "") & short, "short of budget: last evaluation at "
                      + runs.last_frame.fillna(0).astype(int).astype(str) + " of "
                      + runs.train_frames.astype(str) + " frames", reason)
    partial = runs.last_episodes.fillna(0) < runs.eval_episodes
    reason = np.where((reason == "") & partial, "incomplete final evaluation: "
                      + runs.last_episodes.fillna(0).astype(int).astype(str) + " of "
                      + runs.eval_episodes.astype(str) + " episodes", reason)
    runs["reason"] = reason
    runs["counted"] = runs.reason == ""
    keys = runs.loc[runs.counted, ["run_id", "cell", "task", "seed"]]
    curves = reading.eval_curve_points(store, study).merge(keys, on="run_id")
    finals = finals.merge(keys, on="run_id")
    return StudyData(study, runs.reset_index(drop=True), curves, finals)


def rectangle(scores: pd.DataFrame, value: str = "score") -> tuple[np.ndarray, list[int]]:
    """``(seeds x tasks)`` matrix of ``value`` for one cell, keeping seeds present on every task."""
    table = scores.pivot_table(index="seed", columns="task", values=value, aggfunc="mean")
    table = table.sort_index(axis=0).sort_index(axis=1).dropna()
    return table.to_numpy(dtype=float), [int(s) for s in table.index]


def episode_rectangle(finals: pd.DataFrame) -> np.ndarray:
    """The paper's protocol: every final-evaluation episode of every seed is one row, per task.

    Rows are (seed, episode) pairs of the seeds present on every task of the cell; tasks are
    columns. IQM over this matrix is "the IQM of the 10 evaluation episode returns" of 10 seeds.
    """
    seeds_per_task = finals.groupby("task")["seed"].apply(lambda s: set(s.unique()))
    common = set.intersection(*seeds_per_task) if len(seeds_per_task) else set()
    sub = finals[finals.seed.isin(common)]
    n = sub.groupby("task").size()
    if sub.empty or n.nunique() != 1:  # unequal episode counts per task: fall back to the shortest
        k = int(sub.groupby(["task", "seed"]).size().min()) if not sub.empty else 0
        sub = sub[sub.episode < k]
    cols = [g.sort_values(["seed", "episode"])["return"].to_numpy(float) for _, g in sub.groupby("task")]
    return np.stack(cols, axis=1) if cols else np.empty((0, 0))
