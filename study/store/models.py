"""SQLAlchemy 2 models of the results database (schema version :data:`SCHEMA_VERSION`).

Conventions: run ids are the grid's 16-hex hashes of a run's resolved configuration (schema 4; before, of
the study name too), so a run that two studies describe alike is one row of ``runs``, trained once. Which
studies a run belongs to, and under which of each study's cells, is ``study_runs``; ``runs.study_id`` and
``runs.cell_id`` name the study that registered it first (its folder holds the run's directory). ``frame`` columns count environment frames and
``step`` columns agent steps. A rerun of a run from scratch increments ``runs.attempt``; rows of
earlier attempts are kept, tagged with their attempt, and the analysis reads the current attempt only.
Float result columns map NaN to NULL and back (SQLite cannot store NaN), so NULL there means NaN.
"""

from __future__ import annotations

import datetime as dt
import math

from sqlalchemy import (
    BigInteger,
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from study.clock import utcnow

SCHEMA_VERSION = 8
RUN_STATUSES = ("pending", "running", "done", "failed", "preempted", "skipped")
"""``skipped``: a seed an adaptive study does not run (``runs.skip_reason`` says why); a launch that wants it runs it."""

NAMING = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class NaNFloat(TypeDecorator):
    """A float column that keeps NaN (as NULL) instead of losing it silently."""

    impl = Float
    cache_ok = True

    def process_bind_param(self, value, dialect):
        return None if value is None or (isinstance(value, float) and math.isnan(value)) else float(value)

    def process_result_value(self, value, dialect):
        return math.nan if value is None else value


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class SchemaVersion(Base):
    __tablename__ = "schema_version"
    version: Mapped[int] = mapped_column(Integer, primary_key=True)
    description: Mapped[str] = mapped_column(String(200))
    applied_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class StudyRow(Base):
    __tablename__ = "studies"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    grid_path: Mapped[str] = mapped_column(Text, default="")
    grid_text: Mapped[str] = mapped_column(Text, default="")
    grid_hash: Mapped[str] = mapped_column(String(64), default="")
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class CellRow(Base):
    __tablename__ = "cells"
    __table_args__ = (UniqueConstraint("study_id", "key"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    key: Mapped[str] = mapped_column(String(64))
    label: Mapped[str] = mapped_column(Text)
    params: Mapped[str] = mapped_column(Text)  # JSON


class RunRow(Base):
    __tablename__ = "runs"
    __table_args__ = (
        CheckConstraint("status IN ('pending', 'running', 'done', 'failed', 'preempted', 'skipped')", name="status"),
        Index(None, "study_id", "status"),
        Index(None, "cell_id"),
        Index(None, "study_id", "task", "seed"),
    )
    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    cell_id: Mapped[int] = mapped_column(ForeignKey("cells.id", ondelete="CASCADE"))
    task: Mapped[str] = mapped_column(String(100))
    seed: Mapped[int] = mapped_column(Integer)
    config: Mapped[str] = mapped_column(Text)  # JSON of the resolved RunConfig
    train_frames: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(16), default="pending")
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    host: Mapped[str | None] = mapped_column(String(200))
    pid: Mapped[int | None] = mapped_column(Integer)
    device: Mapped[str | None] = mapped_column(String(100))
    job_id: Mapped[str | None] = mapped_column(String(100))
    code_version: Mapped[str | None] = mapped_column(String(100))
    runtime: Mapped[str | None] = mapped_column(Text)  # JSON: rendering backend, torch/CUDA, threads, SpeedConfig
    run_dir: Mapped[str | None] = mapped_column(Text)
    log_path: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    started_at: Mapped[dt.datetime | None]
    finished_at: Mapped[dt.datetime | None]
    wall_seconds: Mapped[float | None] = mapped_column(Float)
    frames_done: Mapped[int] = mapped_column(Integer, default=0)
    error: Mapped[str | None] = mapped_column(Text)
    resumed_at: Mapped[dt.datetime | None]  # the last resume applied to the current attempt (applied once)
    lease_owner: Mapped[str | None] = mapped_column(String(64))  # the launcher that claimed the run (a token)
    lease_until: Mapped[dt.datetime | None]  # the claim holds until then unless renewed (a heartbeat)
    claim: Mapped[str | None] = mapped_column(String(64))  # the claim the attempt last (re)started under
    # why an adaptive study skipped the run, kept (with when a launch that wanted it ran it after all) once it runs
    skip_reason: Mapped[str | None] = mapped_column(Text)


class StudyRunRow(Base):
    """A run's membership of a study, under one of that study's cells (every reader joins through this)."""

    __tablename__ = "study_runs"
    __table_args__ = (Index(None, "run_id"), Index(None, "cell_id"))
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    cell_id: Mapped[int] = mapped_column(ForeignKey("cells.id", ondelete="CASCADE"))


class EvalEpisodeRow(Base):
    __tablename__ = "eval_episodes"
    __table_args__ = (UniqueConstraint("run_id", "attempt", "frame", "episode"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    attempt: Mapped[int] = mapped_column(Integer)
    frame: Mapped[int] = mapped_column(Integer)
    episode: Mapped[int] = mapped_column(Integer)
    episode_return: Mapped[float] = mapped_column("return", NaNFloat, nullable=True)
    length: Mapped[int] = mapped_column(Integer)  # agent steps


class TrainMetricRow(Base):
    __tablename__ = "train_metrics"
    __table_args__ = (UniqueConstraint("run_id", "attempt", "frame", "name"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    attempt: Mapped[int] = mapped_column(Integer)
    frame: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(100))
    value: Mapped[float] = mapped_column(NaNFloat, nullable=True)


class AugScheduleRow(Base):
    __tablename__ = "aug_schedule"
    __table_args__ = (UniqueConstraint("run_id", "attempt", "step"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    attempt: Mapped[int] = mapped_column(Integer)
    step: Mapped[int] = mapped_column(Integer)  # agent step from which `op` is active
    op: Mapped[str] = mapped_column(String(100))


class ProbeResultRow(Base):
    """One evaluation episode of a trained policy under a test-time augmentation (robustness probes)."""

    __tablename__ = "probe_results"
    __table_args__ = (UniqueConstraint("run_id", "attempt", "frame", "op_spec", "strength", "episode",
                                       name="uq_probe_results_key"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))  # the policy's run
    attempt: Mapped[int] = mapped_column(Integer)
    frame: Mapped[int] = mapped_column(Integer)  # environment frames the policy was trained for
    op: Mapped[str] = mapped_column(String(100))  # augmentation name
    op_spec: Mapped[str] = mapped_column(String(500))  # JSON of the full augmentation spec
    strength: Mapped[float] = mapped_column(Float)
    episode: Mapped[int] = mapped_column(Integer)
    episode_return: Mapped[float] = mapped_column("return", NaNFloat, nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class CheckpointRow(Base):
    """A file a run wrote for later: ``resume`` (the checkpoint after an evaluation, with the replay's chunks
    beside it) or ``policy`` (the final policy, what a probe reads), its size, and when it was deleted (schema 6).
    A run's policy is written at its last frame, where no resume checkpoint is ever taken (one is taken only
    before the run's end), so (run, attempt, frame) stays unique."""

    __tablename__ = "checkpoints"
    __table_args__ = (UniqueConstraint("run_id", "attempt", "frame"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    attempt: Mapped[int] = mapped_column(Integer)
    frame: Mapped[int] = mapped_column(Integer)  # environment frames
    step: Mapped[int] = mapped_column(Integer)  # agent steps
    path: Mapped[str] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    kind: Mapped[str] = mapped_column(String(16), default="resume", server_default="resume")
    bytes: Mapped[int | None] = mapped_column(BigInteger)  # on disk when written (resume: with the replay chunks)
    deleted_at: Mapped[dt.datetime | None]  # the file was deleted then (a finished run's release, `study gc`)


class JournalProgressRow(Base):
    """How much of each run journal ``study sync`` has ingested (an optimisation: ingesting is idempotent)."""

    __tablename__ = "journal_progress"
    path: Mapped[str] = mapped_column(String(1000), primary_key=True)
    run_id: Mapped[str] = mapped_column(String(32))
    bytes_done: Mapped[int] = mapped_column(Integer)
    records: Mapped[int] = mapped_column(Integer)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    head: Mapped[str | None] = mapped_column(String(64))  # the journal's identity (journal.head) when last read


class DatabaseInfoRow(Base):
    """Facts about the database itself: ``database_id``, a random id fixed when the database was created (or
    upgraded to schema 5), which runs write into their journals so a journal lands only in its own database."""

    __tablename__ = "database_info"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(String(200))
