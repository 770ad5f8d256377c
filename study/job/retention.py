"""What a finished run keeps on disk (the grid's ``launcher.keep``), and the release of the rest.

A run's resume state (its checkpoint and the replay chunks beside it: the whole replay, 21,180 bytes a transition)
is only needed until the run is done. Once its finish record is in the journal (fsync'd), the job deletes what
its keep setting does not keep and records a ``release`` record per kind of checkpoint deleted; a job killed in
between leaves a done run with its files, which the next launch of its grid, or ``study gc``, deletes. Whether a
run is done (and not held) is the database's word, never a file's age.

Keep settings: ``resume`` keeps everything, ``policy`` the final policy alone (what ``study probe`` reads),
``nothing`` nothing; ``auto`` is ``policy`` for a run that a grid registering it probes, else ``nothing``.
A run registered by several studies keeps the most any of them asks for.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from agent.checkpoint import Checkpoint

KEPT = ("nothing", "policy", "resume")
"""Resolved keep settings, from the least kept to the most."""
DELETES = {"nothing": ("resume", "policy"), "policy": ("resume",), "resume": ()}
"""The checkpoint kinds each resolved keep setting deletes from a done run."""
HOLD_ENV = "AUGSTUDY_TEST_HOLD_AFTER_FINISH"
"""Set (tests): a job stops between its finish record and its release, writing ``HOLD_FILE`` in the run directory
with its pid, until it is killed: the window a crash can hit, held open."""
HOLD_FILE = "held-after-finish"


def resolve(keep: str, probed: bool) -> str:
    """A keep setting (``LauncherSettings.keep``) for a run that a grid probes (``probed``) or not."""
    if keep == "auto":
        return "policy" if probed else "nothing"
    return keep


def checkpoint_of(run_dir: str | Path) -> Checkpoint:
    """The checkpoint folder of a run directory."""
    return Checkpoint(Path(run_dir) / "checkpoint")


def release(run_dir: str | Path, keep: str, record) -> int:
    """Delete what ``keep`` (resolved) does not keep of the run in ``run_dir``, calling ``record(kind)`` after
    each kind deleted; return the bytes freed."""
    checkpoint, freed = checkpoint_of(run_dir), 0
    for kind in DELETES[keep]:
        if checkpoint.files(kind):
            freed += checkpoint.delete(kind)
            record(kind)
    return freed


def hold_for_tests(run_dir: str | Path) -> None:
    """Wait here to be killed when ``HOLD_ENV`` is set (see its note); nothing otherwise."""
    if not os.environ.get(HOLD_ENV):
        return
    (Path(run_dir) / HOLD_FILE).write_text(str(os.getpid()))
    print(f"augstudy: {HOLD_ENV} is set: holding after the finish record until killed", file=sys.stderr, flush=True)
    while True:
        time.sleep(1)


def keeps(store, run_ids: Sequence[str]) -> dict[str, str]:
    """The resolved keep setting of each of ``run_ids``: the most that any study registering it asks for."""
    from study.store import reading

    studies = reading.run_studies(store, list(run_ids))
    of_study = {name: study_keep(store, name) for name in sorted(set(studies["study"]))}
    out = dict.fromkeys(run_ids, "nothing")
    for rid, name in zip(studies["run_id"], studies["study"], strict=True):
        out[rid] = max(out[rid], of_study[name], key=KEPT.index)
    return out


def study_keep(store, study: str) -> str:
    """The resolved keep setting of ``study``'s runs, from its grid as registered (its launcher and probe keys:
    a grid naming plugins is read without importing them): ``resume`` (keep everything) when those no longer
    read; ``nothing`` for imported curves (no files)."""
    from study.errors import ConfigError
    from study.grid import registered_keep
    from study.store.importers import IMPORTED

    path, text = store.study_grid(study)
    if path == IMPORTED:
        return "nothing"
    try:
        keep, probed = registered_keep(text, path or study)
    except ConfigError:
        return "resume"
    return resolve(keep, probed)


@dataclasses.dataclass(frozen=True)
class Leftover:
    """What a done run holds that its keep setting does not keep."""

    run_id: str
    run_dir: Path
    attempt: int
    keep: str
    files: dict[str, list[Path]]
    """Per checkpoint kind, the files to delete."""
    unmarked: tuple[str, ...] = ()
    """Kinds whose files are gone but whose rows do not say so yet (a job killed between deleting and recording)."""

    @property
    def bytes(self) -> int:
        return sum(p.stat().st_size for paths in self.files.values() for p in paths if p.exists())


def leftovers(store, run_root: str | Path, run_ids: Sequence[str] | None = None) -> tuple[list[Leftover], list[str]]:
    """The done runs under ``run_root`` (of ``run_ids``, or every done run) that hold files their keep setting
    does not keep, and a line per done run left alone because a launcher's lease still holds it (its job may be
    deleting them now). Runs not done are never looked at: their state may still be resumed."""
    from study import names
    from study.store import reading

    root = Path(run_root).resolve()
    ids = list(run_ids) if run_ids is not None else reading.run_ids(store, status="done")
    states = {rid: s for rid, s in store.run_states(ids).items() if s["status"] == "done" and s["run_dir"]}
    held = [f"run {rid}: held by a launcher ({s['leased']}); left alone" for rid, s in states.items() if s["leased"]]
    states = {rid: s for rid, s in states.items() if not s["leased"]}
    dirs = {rid: names.inside(root, s["run_dir"]) for rid, s in states.items()}
    dirs = {rid: d for rid, d in dirs.items() if d is not None and d.is_dir()}
    keep, marked = keeps(store, list(dirs)), store.undeleted_checkpoints(list(dirs))
    out = []
    for rid, run_dir in dirs.items():
        checkpoint = checkpoint_of(run_dir)
        files = {kind: checkpoint.files(kind) for kind in DELETES[keep[rid]]}
        files = {kind: paths for kind, paths in files.items() if paths}
        unmarked = tuple(k for k in DELETES[keep[rid]] if k not in files and k in marked.get(rid, set()))
        if files or unmarked:
            out.append(Leftover(rid, run_dir, states[rid]["attempt"], keep[rid], files, unmarked))
    return out, held


def collect(store, leftover: Leftover) -> int:
    """Delete ``leftover``'s files, recording each kind released in the run's journal and the database; return
    the bytes freed."""
    from study import journal
    from study.journal import records

    def record(kind: str) -> None:
        rec = records.release(leftover.run_id, leftover.attempt, kind)
        log = journal.Journal(journal.journal_path(leftover.run_dir))
        try:
            log.append(rec)
        finally:
            log.close()
        store.ingest([(f"run {leftover.run_id} (release)", rec)])

    freed = release(leftover.run_dir, leftover.keep, record)
    for kind in leftover.unmarked:
        record(kind)
    return freed
