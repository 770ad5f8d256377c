"""``study db export`` / ``study db load``: a study as one portable JSON-lines file (gzip if it ends in .gz).

Line 1 is a header (format, version, schema version, the study's row); then one line per cell and
per run (a skipped run's with its status and reason), then the run's results as journal records
(:mod:`study.journal`), every attempt kept. Loading
registers what is missing and ingests the records, so loading twice adds nothing and a file that
disagrees with the database is an error naming the record. Floats are Python json's (NaN, Infinity).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
from pathlib import Path
from typing import IO, Any

from sqlalchemy import select

from agent.config import RunConfig
from study import names
from study.errors import ConfigError, DatabaseError
from study.journal import fields, records
from study.store.ingest import IngestCounts
from study.store.models import (
    SCHEMA_VERSION,
    AugScheduleRow,
    CellRow,
    CheckpointRow,
    EvalEpisodeRow,
    ProbeResultRow,
    RunRow,
    StudyRow,
    StudyRunRow,
    TrainMetricRow,
)

FORMAT, VERSION = "augstudy-study-export", 1
# A run line's skip (status skipped, skip_reason) is optional, so exports without one load as before; it exists
# from schema 8 on, and code older than that refuses an export of schema 8 by its header's schema_version.


def _open(path: Path, mode: str) -> IO[str]:
    return gzip.open(path, mode + "t", encoding="utf-8") if path.suffix == ".gz" else open(path, mode)


EXPORT_LINE_MAX = 8 << 20
"""Longest line of an export read, in characters (a record or a run with its configuration: a few KB; the header
holds the study's grid): every read is bounded, so a small gzip file that inflates without end is refused at once,
not after it filled the memory."""


def _line(f: IO[str], path: Path, n: int) -> str:
    line = f.readline(EXPORT_LINE_MAX + 1)
    if len(line) > EXPORT_LINE_MAX:
        raise ConfigError(f"{path}:{n}: a line of over {EXPORT_LINE_MAX:,} characters, more than an export's line "
                          "may take: not an augstudy export (or a damaged one)")
    return line


def _iso(value) -> str | None:
    return value.isoformat() if value is not None else None


def export_study(store, name: str, out: str | Path) -> dict[str, int]:
    """Write study ``name`` to ``out``; returns counts of cells, runs and records written."""
    out = Path(out)
    with store.session() as s:
        study = s.scalar(select(StudyRow).where(StudyRow.name == name))
        if study is None:
            raise DatabaseError(f"{store.url}: no study {name!r}; studies there: {', '.join(store.studies()) or '(none)'}")
        header = {"format": FORMAT, "version": VERSION, "schema_version": SCHEMA_VERSION,
                  "study": {"name": study.name, "grid_path": study.grid_path, "grid_text": study.grid_text,
                            "grid_hash": study.grid_hash}}
        cells = list(s.scalars(select(CellRow).where(CellRow.study_id == study.id).order_by(CellRow.key)))
        key_of = {c.id: c.key for c in cells}
        members = s.execute(select(RunRow, StudyRunRow.cell_id).join(StudyRunRow, StudyRunRow.run_id == RunRow.id)
                            .where(StudyRunRow.study_id == study.id).order_by(RunRow.id)).all()
        runs, cell_keys = [r for r, _ in members], {r.id: key_of[cell_id] for r, cell_id in members}
        _refuse_plugins(name, runs)
        counts = {"cells": len(cells), "runs": len(runs), "records": 0}
        out.parent.mkdir(parents=True, exist_ok=True)
        with _open(out, "w") as f:
            def put(obj: dict[str, Any]) -> None:
                f.write(json.dumps(obj, sort_keys=True, separators=(",", ":")) + "\n")

            put(header)
            for c in cells:
                put({"type": "cell", "key": c.key, "label": c.label, "params": json.loads(c.params)})
            for r in runs:
                put({"type": "run", "run_id": r.id, "cell_key": cell_keys[r.id], "task": r.task, "seed": r.seed,
                     "config": json.loads(r.config), "train_frames": r.train_frames, **_skip_of(r)})
            for r in runs:
                for rec in _run_records(s, r):
                    put({"type": "record", **rec})
                    counts["records"] += 1
    return counts


def _skip_of(r: RunRow) -> dict[str, str]:
    """What a run line says of a skip: ``status`` skipped for a skipped run (a run's other statuses are its
    records'), and the ``skip_reason`` of a run skipped or taken back from a skip; nothing for any other run."""
    return {**({"status": "skipped"} if r.status == "skipped" else {}),
            **({"skip_reason": r.skip_reason} if r.skip_reason is not None else {})}


def _refuse_plugins(name: str, runs: list[RunRow]) -> None:
    """An export's load checks each run's configuration, which for a run of a plugin's op needs the plugin
    imported, and only a grid may name a plugin: so a study whose runs name one is not exported (refused before
    anything is written, rather than a file that no load would take)."""
    modules = sorted({p.get("module") for r in runs for p in json.loads(r.config).get("plugins") or ()
                      if isinstance(p, dict)})
    if modules:
        raise ConfigError(f"study {name}: its runs use plugin {', '.join(map(str, modules))}, and only a grid names "
                          "a plugin (importing one runs its code), never an export: nothing written; move the "
                          "study by copying its database (the SQLite file, or a PostgreSQL dump), or register it "
                          "from its grid and plugin elsewhere (study launch GRID)")


def _run_records(s, r: RunRow) -> list[dict[str, Any]]:
    rid, out = r.id, []
    if r.attempt:
        out.append(records.start(rid, r.attempt, host=r.host, pid=r.pid, device=r.device, job_id=r.job_id,
                                 code_version=r.code_version, run_dir=r.run_dir, log_path=r.log_path,
                                 started_at=_iso(r.started_at), config=json.loads(r.config),
                                 runtime=json.loads(r.runtime) if r.runtime else None))
    evals: dict[tuple[int, int], list[EvalEpisodeRow]] = {}
    for e in s.scalars(select(EvalEpisodeRow).where(EvalEpisodeRow.run_id == rid)
                       .order_by(EvalEpisodeRow.attempt, EvalEpisodeRow.frame, EvalEpisodeRow.episode)):
        evals.setdefault((e.attempt, e.frame), []).append(e)
    out += [records.evaluation(rid, attempt, frame, [e.episode_return for e in rows], [e.length for e in rows])
            for (attempt, frame), rows in evals.items()]
    metrics: dict[tuple[int, int], dict[str, float]] = {}
    for m in s.scalars(select(TrainMetricRow).where(TrainMetricRow.run_id == rid)
                       .order_by(TrainMetricRow.attempt, TrainMetricRow.frame, TrainMetricRow.name)):
        metrics.setdefault((m.attempt, m.frame), {})[m.name] = m.value
    out += [records.metrics(rid, a, f, v) for (a, f), v in metrics.items()]
    out += [records.schedule(rid, a.attempt, a.step, a.op)
            for a in s.scalars(select(AugScheduleRow).where(AugScheduleRow.run_id == rid)
                               .order_by(AugScheduleRow.attempt, AugScheduleRow.step))]
    checkpoints = list(s.scalars(select(CheckpointRow).where(CheckpointRow.run_id == rid)
                                 .order_by(CheckpointRow.attempt, CheckpointRow.frame)))
    out += [records.checkpoint(rid, c.attempt, c.frame, c.step, c.path, kind=c.kind, size=c.bytes,
                               created_at=_iso(c.created_at)) for c in checkpoints]
    released = {(c.attempt, c.kind): c.deleted_at for c in checkpoints if c.deleted_at is not None}
    out += [records.release(rid, attempt, kind, released_at=_iso(when)) for (attempt, kind), when in released.items()]
    probes: dict[tuple, list[ProbeResultRow]] = {}
    for p in s.scalars(select(ProbeResultRow).where(ProbeResultRow.run_id == rid)
                       .order_by(ProbeResultRow.attempt, ProbeResultRow.frame, ProbeResultRow.op_spec,
                                 ProbeResultRow.strength, ProbeResultRow.episode)):
        probes.setdefault((p.attempt, p.frame, p.op_spec, p.strength), []).append(p)
    out += [records.probe(rid, attempt, frame, json.loads(spec), strength, [p.episode_return for p in rows],
                          created_at=_iso(rows[0].created_at))
            for (attempt, frame, spec, strength), rows in probes.items()]
    if r.status == "done":
        out.append(records.finish(rid, r.attempt, frames=r.frames_done, wall_seconds=r.wall_seconds,
                                  finished_at=_iso(r.finished_at)))
    elif r.status in records.RUN_STATUSES_FAILED:
        out.append(records.fail(rid, r.attempt, error=r.error, status=r.status, finished_at=_iso(r.finished_at)))
    return out


@dataclasses.dataclass(frozen=True)
class Export:
    """An export file read and checked (:func:`read_export`), nothing written yet."""

    path: Path
    study: dict[str, str]
    cells: list[dict[str, Any]]
    runs: list[dict[str, Any]]
    records: list[tuple[str, dict[str, Any]]]


def read_export(path: str | Path) -> Export:
    """Read and check an export file without touching any database: its study name and run ids follow
    :mod:`study.names`, and each run id is the one its configuration gives (exports of schema 4 on, where a
    run's id is its configuration's hash; imported runs are named by their source instead)."""
    path = Path(path)
    cells, runs, located = [], [], []
    try:
        with _open(path, "r") as f:
            header = _header(json.loads(_line(f, path, 1)), path)
            study = dict(header["study"])
            names.check_study_name(study.get("name"), f"{path}:1: study.name")
            n = 1
            while line := _line(f, path, n := n + 1):
                obj = json.loads(line)
                kind = obj.pop("type")
                if kind == "cell":
                    cells.append(obj)
                elif kind == "run":
                    _check_run(obj, f"{path}:{n}", header.get("schema_version", 0))
                    runs.append(obj)
                elif kind == "record":
                    located.append(_record(obj, f"{path}:{n}"))
                else:
                    raise ConfigError(f"{path}:{n}: unknown line type {kind!r} (cell, run, record)")
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError) as e:
        raise ConfigError(f"{path}: cannot read the export: {e}") from None
    _refuse_records_of_other_runs(located, runs, study["name"])
    return Export(path, study, cells, runs, located)


def _header(header: Any, path: Path) -> dict[str, Any]:
    """An export's first line, if it is one this code reads."""
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an augstudy study export (no {FORMAT!r} header)")
    if header["version"] > VERSION:
        raise ConfigError(f"{path}: export format version {header['version']} is newer than this "
                          f"code's {VERSION}: upgrade augstudy")
    if not isinstance(header.get("schema_version", 0), int) or header.get("schema_version", 0) > SCHEMA_VERSION:
        raise ConfigError(f"{path}: exported from a database of schema {header.get('schema_version')!r}, "
                          f"newer than this code's {SCHEMA_VERSION}: upgrade augstudy")
    return header


def _record(obj: dict[str, Any], where: str) -> tuple[str, dict[str, Any]]:
    problem = records.problem_of(obj)
    if problem:
        raise ConfigError(f"{where}: {problem}")
    return where, obj


def _refuse_records_of_other_runs(located: list[tuple[str, dict[str, Any]]], runs: list[dict[str, Any]],
                                  study: str) -> None:
    """A record belongs where it was written: an export's records are of the export's own runs, never of a run of
    another study that the database may hold (loading them would add results to that run)."""
    own = {r["run_id"] for r in runs}
    for where, rec in located:
        if rec["run_id"] not in own:
            raise ConfigError(f"{where}: a record of run {rec['run_id']}, which is not one of the {len(own)} runs "
                              f"of study {study} in this export: the file was edited or assembled; nothing loaded")


SKIP_REASON_MAX = 10_000
"""Longest ``skip_reason`` an export's run line may carry (an adaptive study's reason names the cell and the
claim parts it serves: a few hundred characters)."""
_SKIP_REASON = fields.optional(fields.text(SKIP_REASON_MAX))


def _check_run(run: dict[str, Any], where: str, schema_version: int) -> None:
    from study.grid import run_id

    rid = names.check_run_id(run.get("run_id"), f"{where}: run_id")
    _check_skip(run, f"{where}: run {rid}")
    config = run.get("config")
    if not isinstance(config, dict):
        raise ConfigError(f"{where}: run {rid}: config must be a mapping; got {config!r}")
    if config.get("plugins"):  # checked before anything reads the config: nothing is imported
        modules = sorted({str(p.get("module")) if isinstance(p, dict) else repr(p) for p in config["plugins"]})
        raise ConfigError(f"{where}: run {rid} names plugin {', '.join(modules)}: only a grid names a plugin "
                          "(importing one runs its code), never an export; register the study from its grid "
                          "(study launch GRID) instead; nothing loaded")
    if schema_version >= 4 and not config.get("imported"):
        try:
            expected = run_id(RunConfig.from_dict(config))
        except ConfigError as e:
            raise ConfigError(f"{where}: run {rid}: {e}") from None
        if expected != rid:
            raise ConfigError(f"{where}: run {rid}: its configuration is run {expected}'s (edited?); "
                              "a run id names one configuration")


def _check_skip(run: dict[str, Any], where: str) -> None:
    """A run line's skip (:func:`_skip_of`): status, if there, skipped, with a skip_reason; the reason a string."""
    if "status" in run and run["status"] != "skipped":
        raise ConfigError(f"{where}: status must be skipped (a run line's only status; the others come from the "
                          f"run's records) or absent; got {records.show(run['status'])}")
    if _SKIP_REASON(run.get("skip_reason")):
        raise ConfigError(f"{where}: skip_reason must be {_SKIP_REASON(run['skip_reason'])}; got "
                          f"{records.show(run['skip_reason'])}")
    if "status" in run and run.get("skip_reason") is None:
        raise ConfigError(f"{where}: a skipped run needs its skip_reason (why it was skipped); got none")


def load_study(store, path: str | Path) -> tuple[str, IngestCounts]:
    """Load an export file into ``store``; returns the study name and what was inserted or already there."""
    return load_export(store, read_export(path))


def load_export(store, export: Export) -> tuple[str, IngestCounts]:
    """Register an export's study, cells and runs (what is missing) and ingest its records, in one transaction:
    a refused record leaves nothing of the export in the database."""
    return export.study["name"], store.register_and_ingest(export.study, export.cells, export.runs, export.records)
