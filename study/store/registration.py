"""Registering a grid: its study, cells and runs inserted where missing, never an existing row touched (but by
``amend_grid_text``, asked for by name: what a launch adds to a study's grid as registered)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from study import names
from study.clock import utcnow
from study.errors import DatabaseError
from study.store.engine import Database, chunks
from study.store.landing import apply_records
from study.store.lifecycle import skip_many_in
from study.store.models import CellRow, RunRow, StudyRow, StudyRunRow

REGISTER_RACES = 3
"""Times a registration runs again after losing a race to insert the same study, cell or run (PostgreSQL)."""


class Registration(Database):
    """The part of :class:`study.store.Store` that registers studies."""

    def register(self, grid) -> dict[str, int]:
        """Insert the grid's study, cells and runs that are missing; never touches existing rows.

        Returns counts ``{"runs": total, "new": inserted, "shared": joined}``: ``joined`` runs were
        registered by another study and now belong to this one too (they are trained once).
        """
        return self.register_rows(
            # the path whole: a retry reads the grid (and the profiles beside it) from whatever folder it runs in
            {"name": grid.name, "grid_path": str(Path(grid.path).resolve()), "grid_text": grid.text,
             "grid_hash": grid.text_hash},
            [{"key": c.key, "label": c.label, "params": c.params} for c in grid.cells],
            [{"run_id": r.run_id, "cell_key": r.cell_key, "task": r.config.task, "seed": r.config.seed,
              "config": r.config.to_dict(), "train_frames": r.config.train_frames} for r in grid.runs])

    def register_rows(self, study: Mapping[str, str], cells: Sequence[Mapping[str, Any]],
                      runs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
        """:meth:`register` from plain values (imported or loaded studies): study {name, grid_path, grid_text,
        grid_hash}, cells [{key, label, params}], runs [{run_id, cell_key, task, seed, config, train_frames}].
        Missing runs are inserted as pending; a run another study registered joins this study under its
        cell. A run id already there with another configuration is an error, and so is a study registered
        under the run identity before schema 4 (its runs would be held twice); nothing is written then."""
        _check_names(study, runs)
        return self.write(lambda s: _register_in(s, self.url, study, cells, runs), races=REGISTER_RACES)

    def register_and_ingest(self, study: Mapping[str, str], cells: Sequence[Mapping[str, Any]],
                            runs: Sequence[Mapping[str, Any]], records):
        """:meth:`register_rows` and the ingest of ``records`` in one transaction (``study db load``, imports): a
        refused record leaves nothing of the study behind. Runs may carry their ``skip_reason``, and ``status``
        skipped (an export's: :func:`_carry_skips`). Returns the ingest's counts."""
        _check_names(study, runs)

        def work(s: Session):
            _register_in(s, self.url, study, cells, runs)
            counts = apply_records(s, records)
            counts.skips, counts.skips_kept = _carry_skips(s, runs)
            return counts

        return self.write(work, races=REGISTER_RACES)

    def studies(self) -> list[str]:
        """The names of the studies registered, sorted."""
        with self.session() as s:
            return list(s.scalars(select(StudyRow.name).order_by(StudyRow.name)))

    def study_grid(self, study: str) -> tuple[str, str]:
        """``(grid path, grid text)`` of ``study`` as it was registered."""
        with self.session() as s:
            row = s.execute(select(StudyRow.grid_path, StudyRow.grid_text).where(StudyRow.name == study)).first()
        if row is None:
            raise DatabaseError(f"{self.url}: no study {study!r}; studies: {', '.join(self.studies()) or '(none)'}")
        return row[0] or "", row[1] or ""

    def amend_grid_text(self, study: str, addition: str) -> None:
        """Append ``addition`` (a top-level key and a comment saying who added it) to ``study``'s registered grid
        text, its hash made again: what a launch decided about the study (``study launch --adaptive`` on a study
        registered without waves) is then part of the grid as registered, which the reports read."""
        from study.grid.model import text_hash  # (the grid's model imports the agent: not at start-up)

        def work(s: Session) -> None:
            row = s.scalar(select(StudyRow).where(StudyRow.name == study))
            if row is None:
                raise DatabaseError(f"{self.url}: no study {study!r}")
            row.grid_text = row.grid_text.rstrip("\n") + "\n" + addition.strip("\n") + "\n"
            row.grid_hash = text_hash(row.grid_text)

        self.write(work)


def _check_names(study: Mapping[str, str], runs: Sequence[Mapping[str, Any]]) -> None:
    names.check_study_name(study["name"], "study")
    for r in runs:
        names.check_run_id(r["run_id"], f"study {study['name']}")


def _register_in(s: Session, url: str, study: Mapping[str, str], cells: Sequence[Mapping[str, Any]],
                 runs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    row = _study_row(s, study)
    known = _cell_rows(s, row, cells)
    configs = {r["run_id"]: json.dumps(r["config"], sort_keys=True) for r in runs}
    existing: dict[str, str] = {}
    for chunk in chunks(list(configs), 500):
        existing.update(s.execute(select(RunRow.id, RunRow.config).where(RunRow.id.in_(chunk))).all())
    differing = sorted(rid for rid, text in existing.items() if text != configs[rid])
    if differing:
        raise DatabaseError(f"{url}: run {differing[0]} is already there with another configuration "
                            f"({len(differing)} such runs); a run id names one configuration")
    members = set(s.scalars(select(StudyRunRow.run_id).where(StudyRunRow.study_id == row.id)))
    _refuse_old_identity(s, url, study["name"], members - set(configs), set(configs.values()))
    new = [RunRow(id=r["run_id"], study_id=row.id, cell_id=known[r["cell_key"]].id, task=r["task"],
                  seed=r["seed"], config=configs[r["run_id"]], train_frames=r["train_frames"],
                  status="pending", attempt=0, frames_done=0, created_at=utcnow())
           for r in runs if r["run_id"] not in existing]
    s.add_all(new)
    s.flush()
    joined = [StudyRunRow(study_id=row.id, run_id=r["run_id"], cell_id=known[r["cell_key"]].id)
              for r in runs if r["run_id"] not in members]
    s.add_all(joined)
    return {"runs": len(configs), "new": len(new), "shared": len(joined) - len(new)}


def _carry_skips(s: Session, runs: Sequence[Mapping[str, Any]]) -> tuple[int, int]:
    """The skips the runs carry, after their records landed: a run skipped there is skipped here, with its reason,
    where this database never handed it to anything and has no reason of its own (the rule of ``Store.skip``: a
    run done, running, claimed or submitted here, or skipped or taken back here, stays as it is); a run taken
    back there keeps its reason here where this database has none. Nothing is appended, so a second load writes
    nothing. Returns (runs skipped here as there, runs skipped there that this database holds otherwise)."""
    skipped = {r["run_id"]: r["skip_reason"] for r in runs if r.get("status") == "skipped"}
    skip_many_in(s, skipped)
    for r in runs:
        if r.get("skip_reason") is not None and r.get("status") != "skipped":
            s.execute(update(RunRow).where(RunRow.id == r["run_id"], RunRow.skip_reason.is_(None))
                      .values(skip_reason=r["skip_reason"]))
    same = 0
    for chunk in chunks(list(skipped), 500):
        same += sum(why == skipped[rid] for rid, why in s.execute(
            select(RunRow.id, RunRow.skip_reason).where(RunRow.id.in_(chunk), RunRow.status == "skipped")))
    return same, len(skipped) - same


def _study_row(s: Session, study: Mapping[str, str]) -> StudyRow:
    row = s.scalar(select(StudyRow).where(StudyRow.name == study["name"]))
    if row is None:
        row = StudyRow(**study, created_at=utcnow())
        s.add(row)
        s.flush()
    return row


def _cell_rows(s: Session, study: StudyRow, cells: Sequence[Mapping[str, Any]]) -> dict[str, CellRow]:
    """The study's cells by key, those missing inserted."""
    known = {c.key: c for c in s.scalars(select(CellRow).where(CellRow.study_id == study.id))}
    for cell in cells:
        if cell["key"] not in known:
            known[cell["key"]] = CellRow(study_id=study.id, key=cell["key"], label=cell["label"],
                                         params=json.dumps(cell["params"], sort_keys=True))
            s.add(known[cell["key"]])
    s.flush()
    return known


def _refuse_old_identity(s: Session, url: str, study: str, others: set[str], configs: set[str]) -> None:
    """Raise if runs of ``study`` that this registration does not name (``others``) have one of its
    ``configs``: the study was registered when a run id hashed the study name too (before schema 4)."""
    same = 0
    for chunk in chunks(sorted(others), 500):
        same += sum(text in configs for text in s.scalars(select(RunRow.config).where(RunRow.id.in_(chunk))))
    if same:
        raise DatabaseError(f"{url}: study {study!r} holds {same} runs registered under the older run identity "
                            "(before schema 4 a run id hashed the study name); finish or export it with the "
                            "augstudy version that registered it, or register this grid under a new study name")
