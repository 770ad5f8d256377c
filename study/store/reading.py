"""Bulk reads for the reports: Core selects straight into DataFrames (ORM rows never leave here).

Everything reads each run's *current* attempt only. These are the hot paths of ``study report`` at
paper scale (millions of evaluation episodes), so per-frame means are computed by the database and
only the final evaluation's episodes are fetched one by one.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd
from sqlalchemy import and_, column, func, inspect, select, table

from study.store.models import AugScheduleRow, EvalEpisodeRow, RunRow, StudyRow, TrainMetricRow

PROBE_TABLE = "probe_results"
PROBE_COLUMNS = ("run_id", "op", "strength", "episode", "return")
"""Columns the reports read from ``probe_results`` (owned by the store's schema; see docs/reports.md)."""


def _frame(store, query, columns: Sequence[str]) -> pd.DataFrame:
    with store.session() as s:
        rows = s.execute(query).all()
    return pd.DataFrame(rows, columns=list(columns))


def _current(model):
    """Rows of ``model`` belonging to the current attempt of runs of one study (joined to runs)."""
    return and_(model.run_id == RunRow.id, model.attempt == RunRow.attempt)


def eval_curve_points(store, study: str) -> pd.DataFrame:
    """Per run and evaluated frame: the mean return and the number of episodes.

    Columns: run_id, frame (environment frames), mean_return, episodes.
    """
    q = (select(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, func.avg(EvalEpisodeRow.episode_return),
                func.count())
         .join(RunRow, _current(EvalEpisodeRow)).join(StudyRow, RunRow.study_id == StudyRow.id)
         .where(StudyRow.name == study)
         .group_by(EvalEpisodeRow.run_id, EvalEpisodeRow.frame)
         .order_by(EvalEpisodeRow.run_id, EvalEpisodeRow.frame))
    df = _frame(store, q, ["run_id", "frame", "mean_return", "episodes"])
    df["mean_return"] = df["mean_return"].astype(float)
    return df


def final_episodes(store, study: str) -> pd.DataFrame:
    """The episodes of each run's last evaluation. Columns: run_id, frame, episode, return."""
    last = (select(EvalEpisodeRow.run_id.label("rid"), func.max(EvalEpisodeRow.frame).label("last"))
            .join(RunRow, _current(EvalEpisodeRow)).join(StudyRow, RunRow.study_id == StudyRow.id)
            .where(StudyRow.name == study).group_by(EvalEpisodeRow.run_id).subquery())
    q = (select(EvalEpisodeRow.run_id, EvalEpisodeRow.frame, EvalEpisodeRow.episode,
                EvalEpisodeRow.episode_return)
         .join(RunRow, _current(EvalEpisodeRow))
         .join(last, and_(last.c.rid == EvalEpisodeRow.run_id, last.c.last == EvalEpisodeRow.frame))
         .order_by(EvalEpisodeRow.run_id, EvalEpisodeRow.episode))
    return _frame(store, q, ["run_id", "frame", "episode", "return"])


def train_metrics(store, study: str, names: Sequence[str]) -> pd.DataFrame:
    """Training metrics ``names`` (e.g. q_variance, q_target_variance). Columns: run_id, frame, name, value."""
    q = (select(TrainMetricRow.run_id, TrainMetricRow.frame, TrainMetricRow.name, TrainMetricRow.value)
         .join(RunRow, _current(TrainMetricRow)).join(StudyRow, RunRow.study_id == StudyRow.id)
         .where(StudyRow.name == study, TrainMetricRow.name.in_(list(names)))
         .order_by(TrainMetricRow.run_id, TrainMetricRow.name, TrainMetricRow.frame))
    return _frame(store, q, ["run_id", "frame", "name", "value"])


def aug_schedule(store, study: str) -> pd.DataFrame:
    """Which op is active from which agent step. Columns: run_id, step (agent steps), op."""
    q = (select(AugScheduleRow.run_id, AugScheduleRow.step, AugScheduleRow.op)
         .join(RunRow, _current(AugScheduleRow)).join(StudyRow, RunRow.study_id == StudyRow.id)
         .where(StudyRow.name == study).order_by(AugScheduleRow.run_id, AugScheduleRow.step))
    return _frame(store, q, ["run_id", "step", "op"])


def has_table(store, name: str) -> bool:
    return inspect(store.engine).has_table(name)


def probe_results(store, run_ids: Sequence[str] | None = None) -> pd.DataFrame:
    """Hardness probes: returns of policy ``run_id`` evaluated under op ``op`` at ``strength``.

    Reads each run's current attempt when the table records attempts. Empty (with the columns) when
    the database has no ``probe_results`` table yet.
    """
    if not has_table(store, PROBE_TABLE):
        return pd.DataFrame(columns=list(PROBE_COLUMNS))
    present = {c["name"] for c in inspect(store.engine).get_columns(PROBE_TABLE)}
    t = table(PROBE_TABLE, *(column(c) for c in (*PROBE_COLUMNS, "attempt") if c in present))
    q = select(*(t.c[c] for c in PROBE_COLUMNS)).order_by(t.c.run_id, t.c.op, t.c.strength, t.c.episode)
    if "attempt" in present:
        q = q.join(RunRow, and_(RunRow.id == t.c.run_id, RunRow.attempt == t.c.attempt))
    if run_ids is not None:
        q = q.where(t.c.run_id.in_(list(run_ids)))
    with store.engine.connect() as conn:
        rows = conn.execute(q).all()
    df = pd.DataFrame(rows, columns=list(PROBE_COLUMNS))
    return df.astype({"strength": float, "return": float})
