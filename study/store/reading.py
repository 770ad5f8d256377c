"""The read layer: every bulk read of results, as Core selects straight into DataFrames (ORM rows never
leave the store layer). One reader per kind of data; reports, the notebook API and ``study status``
all read through these, each given an open :class:`study.store.Store` (which has no readers of its own for them).

A run belongs to every study that needs it (``study_runs``): readers of one study see its runs under that
study's cells; a reader of every study lists a shared run once per study it belongs to (the ``study``
column tells them apart). Everything reads each run's *current* attempt only. These are the hot paths of ``study report`` at
paper scale (millions of evaluation episodes), so per-frame means are computed by the database and
only the final evaluation's episodes are fetched one by one. NaN returns are stored as NULL; a mean
over episodes that include one is NaN, never the mean of the others.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

import numpy as np
import pandas as pd
from sqlalchemy import and_, case, func, select

from study.store.models import (
    AugScheduleRow,
    CellRow,
    EvalEpisodeRow,
    ProbeResultRow,
    RunRow,
    StudyRow,
    StudyRunRow,
    TrainMetricRow,
)

RUN_COLUMNS = ["run_id", "study", "cell", "cell_key", "params", "task", "seed", "status", "attempt", "train_frames",
               "frames_done", "host", "device", "job_id", "code_version", "started_at", "finished_at",
               "wall_seconds", "error", "config", "runtime", "skip_reason"]


def _frame(store, query, columns: Sequence[str]) -> pd.DataFrame:
    with store.session() as s:
        rows = s.execute(query).all()
    return pd.DataFrame(rows, columns=list(columns))


def _current(model):
    """Rows of ``model`` belonging to the current attempt of their run (joined to runs)."""
    return and_(model.run_id == RunRow.id, model.attempt == RunRow.attempt)


def _of_study(query, study: str | None):
    return query.where(StudyRow.name == study) if study else query


def _studies(query, cells: bool = True):
    """``query`` (which reads ``runs``) joined to the studies each run belongs to, and their cells."""
    query = query.join(StudyRunRow, StudyRunRow.run_id == RunRow.id).join(StudyRow, StudyRow.id == StudyRunRow.study_id)
    return query.join(CellRow, CellRow.id == StudyRunRow.cell_id) if cells else query


def runs(store, study: str | None = None) -> pd.DataFrame:
    """One row per run. Columns: run_id, study, cell (label), cell_key, params (the cell's axis values, as
    the grid wrote them), task, seed, status, attempt, train_frames, frames_done, host, device, job_id,
    code_version, started_at, finished_at, wall_seconds, error, config (the resolved RunConfig as a
    dict), runtime (dict, or None before the run started or before schema 3), skip_reason (why an adaptive study
    skipped the run; kept once a launch took it back)."""
    q = (select(RunRow.id, StudyRow.name, CellRow.label, CellRow.key, CellRow.params, RunRow.task,
                RunRow.seed, RunRow.status, RunRow.attempt, RunRow.train_frames, RunRow.frames_done,
                RunRow.host, RunRow.device, RunRow.job_id, RunRow.code_version, RunRow.started_at,
                RunRow.finished_at, RunRow.wall_seconds, RunRow.error, RunRow.config, RunRow.runtime,
                RunRow.skip_reason)
         .order_by(StudyRow.name, CellRow.key, RunRow.task, RunRow.seed))
    df = _frame(store, _of_study(_studies(q.select_from(RunRow)), study), RUN_COLUMNS)
    df["params"] = df["params"].map(json.loads)
    df["config"] = df["config"].map(json.loads)
    df["runtime"] = df["runtime"].map(lambda v: None if v is None else json.loads(v))
    return df


def run_studies(store, run_ids: Sequence[str]) -> pd.DataFrame:
    """Which studies hold each of ``run_ids`` (those registered). Columns: run_id, study, status."""
    frames = [_frame(store, _studies(select(RunRow.id, StudyRow.name, RunRow.status).select_from(RunRow),
                                     cells=False).where(RunRow.id.in_(chunk)), ["run_id", "study", "status"])
              for chunk in (list(run_ids)[i:i + 500] for i in range(0, len(run_ids), 500))]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["run_id", "study", "status"])


RUN_LOG_COLUMNS = ["run_id", "study", "cell", "cell_key", "task", "seed", "status", "attempt", "host", "device",
                   "job_id", "run_dir", "log_path"]


def run_logs(store, study: str | None = None, run_prefix: str | None = None) -> pd.DataFrame:
    """Where each run's current attempt executed and logged (``study logs``), one row per run and study.
    ``run_prefix``: only the runs whose id starts with it (hex digits; the caller checks). Columns:
    :data:`RUN_LOG_COLUMNS` (host, device, job_id, run_dir, log_path: None before a run started;
    log_path also for runs that executed in-process)."""
    q = (select(RunRow.id, StudyRow.name, CellRow.label, CellRow.key, RunRow.task, RunRow.seed, RunRow.status,
                RunRow.attempt, RunRow.host, RunRow.device, RunRow.job_id, RunRow.run_dir, RunRow.log_path)
         .order_by(StudyRow.name, CellRow.key, RunRow.task, RunRow.seed))
    q = _of_study(_studies(q.select_from(RunRow)), study)
    if run_prefix:
        q = q.where(RunRow.id.startswith(run_prefix, autoescape=True))
    return _frame(store, q, RUN_LOG_COLUMNS)


def episodes(store, study: str | None = None) -> pd.DataFrame:
    """Every evaluation episode. Columns: run_id, study, cell, task, seed, status, frame, episode, return,
    length (agent steps)."""
    q = (select(RunRow.id, StudyRow.name, CellRow.label, RunRow.task, RunRow.seed, RunRow.status,
                EvalEpisodeRow.frame, EvalEpisodeRow.episode, EvalEpisodeRow.episode_return, EvalEpisodeRow.length)
         .join(RunRow, _current(EvalEpisodeRow))
         .order_by(StudyRow.name, RunRow.id, EvalEpisodeRow.frame, EvalEpisodeRow.episode))
    return _frame(store, _of_study(_studies(q), study), ["run_id", "study", "cell", "task", "seed", "status", "frame",
                                                "episode", "return", "length"])


def eval_curve_points(store, study: str) -> pd.DataFrame:
    """Per run and evaluated frame: the mean return (NaN if any episode's is) and the number of episodes.

    Columns: run_id, frame (environment frames), mean_return, episodes.
    """
    nans = func.sum(case((EvalEpisodeRow.episode_return.is_(None), 1), else_=0))
    q = (select(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, func.avg(EvalEpisodeRow.episode_return), func.count(),
                nans)
         .join(RunRow, _current(EvalEpisodeRow))
         .group_by(EvalEpisodeRow.run_id, EvalEpisodeRow.frame)
         .order_by(EvalEpisodeRow.run_id, EvalEpisodeRow.frame))
    df = _frame(store, _studies(q, cells=False).where(StudyRow.name == study), ["run_id", "frame", "mean_return", "episodes", "nans"])
    mean = pd.to_numeric(df["mean_return"], errors="coerce").astype(float)
    df["mean_return"] = np.where(df.pop("nans").astype(int) > 0, np.nan, mean)
    return df


def final_episodes(store, study: str) -> pd.DataFrame:
    """The episodes of each run's last evaluation. Columns: run_id, frame, episode, return."""
    last = (_studies(select(EvalEpisodeRow.run_id.label("rid"), func.max(EvalEpisodeRow.frame).label("last"))
                     .join(RunRow, _current(EvalEpisodeRow)), cells=False)
            .where(StudyRow.name == study).group_by(EvalEpisodeRow.run_id).subquery())
    q = (select(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, EvalEpisodeRow.episode,
                EvalEpisodeRow.episode_return)
         .join(RunRow, _current(EvalEpisodeRow))
         .join(last, and_(last.c.rid == EvalEpisodeRow.run_id, last.c.last == EvalEpisodeRow.frame))
         .order_by(EvalEpisodeRow.run_id, EvalEpisodeRow.episode))
    df = _frame(store, q, ["run_id", "frame", "episode", "return"])
    df["return"] = df["return"].astype(float)
    return df


def train_metrics(store, study: str, names: Sequence[str] | None) -> pd.DataFrame:
    """Training metrics ``names`` (e.g. q_variance, q_target_variance; None: every one). Columns: run_id,
    frame, name, value."""
    q = (select(TrainMetricRow.run_id, TrainMetricRow.frame, TrainMetricRow.name, TrainMetricRow.value)
         .join(RunRow, _current(TrainMetricRow))
         .order_by(TrainMetricRow.run_id, TrainMetricRow.name, TrainMetricRow.frame))
    q = _studies(q, cells=False).where(StudyRow.name == study)
    if names is not None:
        q = q.where(TrainMetricRow.name.in_(list(names)))
    return _frame(store, q, ["run_id", "frame", "name", "value"])


def aug_schedule(store, study: str) -> pd.DataFrame:
    """Which op is active from which agent step. Columns: run_id, step (agent steps), op."""
    q = (select(AugScheduleRow.run_id, AugScheduleRow.step, AugScheduleRow.op)
         .join(RunRow, _current(AugScheduleRow)).order_by(AugScheduleRow.run_id, AugScheduleRow.step))
    return _frame(store, _studies(q, cells=False).where(StudyRow.name == study), ["run_id", "step", "op"])


def probes(store, study: str | None = None, run_ids: Sequence[str] | None = None) -> pd.DataFrame:
    """Hardness-probe episodes: policy ``run_id`` evaluated under ``op_spec``. Columns: run_id, study, cell,
    task, seed, frame, op, op_spec (dict), strength (the op's strength, nan for none), episode, return."""
    q = (select(RunRow.id, StudyRow.name, CellRow.label, RunRow.task, RunRow.seed, ProbeResultRow.frame,
                ProbeResultRow.op, ProbeResultRow.op_spec, ProbeResultRow.strength, ProbeResultRow.episode,
                ProbeResultRow.episode_return)
         .join(RunRow, _current(ProbeResultRow))
         .order_by(StudyRow.name, RunRow.id, ProbeResultRow.op_spec, ProbeResultRow.strength, ProbeResultRow.episode))
    q = _studies(q)
    if run_ids is not None:
        q = q.where(RunRow.id.in_(list(run_ids)))
    df = _frame(store, _of_study(q, study), ["run_id", "study", "cell", "task", "seed", "frame", "op", "op_spec",
                                              "strength", "episode", "return"])
    df["op_spec"] = df["op_spec"].map(json.loads)
    return df.astype({"strength": float, "return": float})


def status_counts(store, study: str | None = None) -> pd.DataFrame:
    """Runs per study, cell and status. Columns: study, cell, status, runs."""
    q = _studies(select(StudyRow.name, CellRow.label, RunRow.status, func.count()).select_from(RunRow))
    q = q.group_by(StudyRow.name, CellRow.label, RunRow.status)
    return _frame(store, _of_study(q, study), ["study", "cell", "status", "runs"])


def run_frames(store, study: str | None = None) -> pd.DataFrame:
    """One row per run of a study's cells with its status and frames, no config (fast at paper scale): what
    :func:`study.read.progress.progress` needs. Columns: run_id, study, cell, status, frames_done, train_frames."""
    q = _studies(select(RunRow.id, StudyRow.name, CellRow.label, RunRow.status, RunRow.frames_done,
                        RunRow.train_frames).select_from(RunRow))
    return _frame(store, _of_study(q, study), ["run_id", "study", "cell", "status", "frames_done", "train_frames"])


def run_ids(store, study: str | None = None, status: str | None = None) -> list[str]:
    """The ids of the runs of ``study`` (every study: None) with ``status`` (any: None)."""
    q = _of_study(_studies(select(RunRow.id).select_from(RunRow), cells=False), study)
    if status is not None:
        q = q.where(RunRow.status == status)
    return list(dict.fromkeys(_frame(store, q, ["run_id"]).run_id))


OPEN_RUN_COLUMNS = ["run_id", "study", "cell", "task", "seed", "status", "attempt", "train_frames", "frames_done",
                    "host", "pid", "job_id", "log_path", "started_at", "resumed_at", "lease_until", "error"]


def open_runs(store, study: str | None = None, limit: int | None = None, done: bool = False) -> pd.DataFrame:
    """The unfinished runs (status neither done nor skipped; with ``done``, the done ones instead), by status, study and run
    id, at most ``limit``; the columns a
    progress view needs and no config (fast on a paper-scale database). Columns: OPEN_RUN_COLUMNS, then
    eval_frame, eval_return (the mean return of the current attempt's latest evaluation, NaN before one) and
    pace_frame, recorded_at, fps (its latest timed training episode's frame, wall time and speed: the one
    speed rule of :mod:`study.read.progress`; NaN before one)."""
    q = (select(RunRow.id, StudyRow.name, CellRow.label, RunRow.task, RunRow.seed, RunRow.status, RunRow.attempt,
                RunRow.train_frames, RunRow.frames_done, RunRow.host, RunRow.pid, RunRow.job_id, RunRow.log_path,
                RunRow.started_at, RunRow.resumed_at, RunRow.lease_until, RunRow.error)
         .where((RunRow.status == "done") if done else RunRow.status.notin_(("done", "skipped")))
         .order_by(RunRow.status, StudyRow.name, RunRow.id))
    q = _of_study(_studies(q.select_from(RunRow)), study)
    runs = _frame(store, q.limit(limit) if limit is not None else q, OPEN_RUN_COLUMNS)
    ids = list(dict.fromkeys(runs.run_id))
    return runs.merge(_latest_evaluations(store, ids), on="run_id", how="left").merge(
        _latest_pace(store, ids), on="run_id", how="left")


def _latest_evaluations(store, run_ids: Sequence[str]) -> pd.DataFrame:
    """Per run: the frame of its current attempt's latest evaluation and that evaluation's mean return."""
    latest = (select(EvalEpisodeRow.run_id, func.max(EvalEpisodeRow.frame).label("frame"))
              .join(RunRow, _current(EvalEpisodeRow)).where(EvalEpisodeRow.run_id.in_(run_ids))
              .group_by(EvalEpisodeRow.run_id).subquery())
    q = (select(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, func.avg(EvalEpisodeRow.episode_return))
         .join(RunRow, _current(EvalEpisodeRow))
         .join(latest, and_(latest.c.run_id == EvalEpisodeRow.run_id, latest.c.frame == EvalEpisodeRow.frame))
         .group_by(EvalEpisodeRow.run_id, EvalEpisodeRow.frame))
    return _frame(store, q, ["run_id", "eval_frame", "eval_return"]).astype({"eval_return": float})


def short_ids(store) -> int:
    """How many leading characters of a run id tell every run of the database apart (at least 8): the
    length ``study status`` shows ids at, and ``study logs`` takes."""
    ids = sorted(set(run_ids(store)))
    common = [len(os.path.commonprefix(pair)) for pair in zip(ids, ids[1:], strict=False)]
    return max([8, *(n + 1 for n in common)])


def latest_evaluations(store, run_ids: Sequence[str]) -> pd.DataFrame:
    """Per run of ``run_ids`` with one: its current attempt's latest evaluation. Columns: run_id, eval_frame,
    eval_return (mean), episodes, train_frames (the run's budget)."""
    if not run_ids:
        return pd.DataFrame(columns=["run_id", "eval_frame", "eval_return", "episodes", "train_frames"])
    latest = (select(EvalEpisodeRow.run_id, func.max(EvalEpisodeRow.frame).label("frame"))
              .join(RunRow, _current(EvalEpisodeRow)).where(EvalEpisodeRow.run_id.in_(list(run_ids)))
              .group_by(EvalEpisodeRow.run_id).subquery())
    q = (select(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, func.avg(EvalEpisodeRow.episode_return),
                func.count(EvalEpisodeRow.id), RunRow.train_frames)
         .join(RunRow, _current(EvalEpisodeRow))
         .join(latest, and_(latest.c.run_id == EvalEpisodeRow.run_id, latest.c.frame == EvalEpisodeRow.frame))
         .group_by(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, RunRow.train_frames))
    return _frame(store, q, ["run_id", "eval_frame", "eval_return", "episodes", "train_frames"]).astype(
        {"eval_return": float})


def _latest_pace(store, run_ids: Sequence[str]) -> pd.DataFrame:
    """Per run: its current attempt's latest timed training episode (:mod:`study.read.progress`): the frame, the
    wall time it was recorded at (``recorded_at``, Unix seconds) and the speed then (``fps``, NaN in the seed
    frames)."""
    from study.journal.records import CLOCK_METRIC, SPEED_METRIC

    latest = (select(TrainMetricRow.run_id, func.max(TrainMetricRow.frame).label("frame"))
              .join(RunRow, _current(TrainMetricRow))
              .where(TrainMetricRow.run_id.in_(run_ids), TrainMetricRow.name == CLOCK_METRIC)
              .group_by(TrainMetricRow.run_id).subquery())
    q = (select(TrainMetricRow.run_id, TrainMetricRow.frame, TrainMetricRow.name, TrainMetricRow.value)
         .join(RunRow, _current(TrainMetricRow))
         .join(latest, and_(latest.c.run_id == TrainMetricRow.run_id, latest.c.frame == TrainMetricRow.frame))
         .where(TrainMetricRow.name.in_([CLOCK_METRIC, SPEED_METRIC])))
    rows = _frame(store, q, ["run_id", "pace_frame", "name", "value"])
    if rows.empty:
        return pd.DataFrame({"run_id": pd.Series(dtype=object), "pace_frame": pd.Series(dtype=float),
                             "recorded_at": pd.Series(dtype=float), "fps": pd.Series(dtype=float)})
    wide = rows.pivot_table(index=["run_id", "pace_frame"], columns="name", values="value", aggfunc="last")
    wide = wide.reindex(columns=[CLOCK_METRIC, SPEED_METRIC]).reset_index()
    return wide.rename(columns={CLOCK_METRIC: "recorded_at", SPEED_METRIC: "fps"}).astype(
        {"recorded_at": float, "fps": float})[["run_id", "pace_frame", "recorded_at", "fps"]]
