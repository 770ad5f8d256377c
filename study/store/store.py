"""The store: the only code that touches ORM rows and sessions. :class:`Store` is one open results database
with each of its concerns in a module of its own: where it is and how it is opened (:mod:`study.store.engine`),
registering studies (:mod:`study.store.registration`), claims on runs (:mod:`study.store.leases`) and a run's
life (:mod:`study.store.lifecycle`). Bulk reads of results are :mod:`study.store.reading`'s functions.
"""

from __future__ import annotations

import pandas as pd
from sqlalchemy import func, select

from study.store.leases import Leases
from study.store.lifecycle import RunLifecycle
from study.store.models import (
    AugScheduleRow,
    CellRow,
    CheckpointRow,
    EvalEpisodeRow,
    JournalProgressRow,
    ProbeResultRow,
    RunRow,
    StudyRow,
    StudyRunRow,
    TrainMetricRow,
)
from study.store.registration import Registration

RESULT_TABLES = (EvalEpisodeRow, TrainMetricRow, AugScheduleRow, ProbeResultRow, CheckpointRow)
TABLES = (StudyRow, CellRow, RunRow, StudyRunRow, *RESULT_TABLES, JournalProgressRow)


class Store(Registration, Leases, RunLifecycle):
    """One open results database (``migrate=True``: brought to this code's schema first; else one of another
    schema version is refused)."""

    def row_counts(self) -> dict[str, int]:
        """Rows per table."""
        with self.session() as s:
            return {model.__tablename__: s.scalar(select(func.count()).select_from(model)) for model in TABLES}

    def study_row_counts(self) -> pd.DataFrame:
        """Rows per study of each per-run table (every attempt; a run shared by studies counts in each).
        Columns: study, runs, and one per result table."""
        with self.session() as s:
            frame = pd.DataFrame(s.execute(select(StudyRow.name, func.count(StudyRunRow.run_id))
                                           .join(StudyRunRow, StudyRunRow.study_id == StudyRow.id, isouter=True)
                                           .group_by(StudyRow.name)).all(), columns=["study", "runs"])
            for model in RESULT_TABLES:
                counts = dict(s.execute(select(StudyRow.name, func.count(model.id))
                                        .join(StudyRunRow, StudyRunRow.study_id == StudyRow.id)
                                        .join(model, model.run_id == StudyRunRow.run_id)
                                        .group_by(StudyRow.name)).all())
                frame[model.__tablename__] = [int(counts.get(n, 0)) for n in frame.study]
        return frame.sort_values("study").reset_index(drop=True)
