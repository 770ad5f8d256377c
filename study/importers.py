"""Importing published runs as external studies, so reports can set our runs beside them.

``drqv2_curves``: the evaluation curves released with DrQ-v2 (facebookresearch/drqv2, folder
``curves/``): CSV files with columns agent, task, seed, frame (environment frames), episode_reward
(mean evaluation return at that frame) and hour, with or without pandas' leading index column. Each
file becomes, in one study: one cell per
agent, one done run per (agent, task, seed), and one evaluation "episode" per row holding the mean
return (episode 0, length 0 = not recorded). host and device are ``imported`` and code_version names
the file and the SHA-256 of its curves, so imported runs never pass for ours. Importing goes through the journal
ingestion (:mod:`study.store.ingest`): importing twice adds nothing, and a file that disagrees with
what an earlier import stored is an error naming the record.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from study import records
from study.errors import ConfigError
from study.grid.model import digest
from study.store import Store
from study.store.ingest import IngestCounts

DRQV2_STUDY = "drqv2-published"
DRQV2_COLUMNS = ("agent", "task", "seed", "frame", "episode_reward", "hour")
DRQV2_SOURCE = "facebookresearch/drqv2 curves/ (commit c0c650b76c6e5d22a7eb5f2edffd1440fe94f8ef)"


IMPORTED = "(imported)"
"""The grid path of an imported study: it has no grid (its grid text is the imported file's)."""


def drqv2_curves(store: Store, files: Sequence[str | Path], study: str = DRQV2_STUDY) -> IngestCounts:
    """Import DrQ-v2 curve CSV files into ``study``; returns what was inserted and what was already there."""
    tables = [(Path(f), _read(Path(f))) for f in files]  # every file is validated before anything is written
    total = IngestCounts()
    for path, table in tables:
        total.add(_import_one(store, path, table, study))
    return total


def _read(path: Path) -> pd.DataFrame:
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError) as e:
        raise ConfigError(f"{path}: cannot read as a DrQ-v2 curve CSV: {e}") from None
    if len(table.columns) and (table.columns[0] == "" or str(table.columns[0]).startswith("Unnamed")):
        table = table.drop(columns=table.columns[0])  # the row index pandas writes: not data
    missing = [c for c in DRQV2_COLUMNS if c not in table.columns]
    if missing:
        raise ConfigError(f"{path}: missing columns {', '.join(missing)}; a DrQ-v2 curve file has "
                          f"{', '.join(DRQV2_COLUMNS)}")
    dupes = table[table.duplicated(["agent", "task", "seed", "frame"], keep=False)]
    if len(dupes):
        row = dupes.iloc[0]
        raise ConfigError(f"{path}: frame {row.frame} of {row.agent} {row.task} seed {row.seed} appears twice")
    return table


def _import_one(store: Store, path: Path, table: pd.DataFrame, study: str) -> IngestCounts:
    # The content's hash, not the file's: the same curves with or without pandas' index column are one import.
    sha = hashlib.sha256(table[list(DRQV2_COLUMNS)].to_csv(index=False).encode()).hexdigest()
    cells, runs, located = {}, [], []
    for (agent, task, seed), group in table.groupby(["agent", "task", "seed"], sort=True):
        params = {"agent": str(agent), "source": DRQV2_SOURCE}
        cell_key = digest(params)[:12]  # as grid cells
        cells[cell_key] = {"key": cell_key, "label": f"agent={agent}", "params": params}
        run_id = digest({"study": study, "agent": str(agent), "task": str(task), "seed": int(seed)})[:16]
        group = group.sort_values("frame")
        last_frame = int(group.frame.iloc[-1])
        runs.append({"run_id": run_id, "cell_key": cell_key, "task": str(task), "seed": int(seed),
                     "train_frames": last_frame,
                     "config": {"imported": True, "source": DRQV2_SOURCE, "agent": str(agent), "task": str(task),
                                "seed": int(seed), "train_frames": last_frame, "eval_episodes": 1}})
        where = f"{path} ({agent} {task} seed {seed})"
        located.append((where, records.start(run_id, 1, host="imported", pid=0, device="imported", job_id=None,
                                             code_version=f"imported:{path.name}@sha256:{sha[:16]}", run_dir=None,
                                             log_path=None, started_at=None)))
        located += [(where, records.evaluation(run_id, 1, frame, [ret], [0]))
                    for frame, ret in zip(group.frame, group.episode_reward, strict=True)]
        located.append((where, records.finish(run_id, 1, frames=last_frame,
                                              wall_seconds=float(group.hour.max()) * 3600, finished_at=None)))
    text = (f"Imported from {DRQV2_SOURCE}: evaluation curves of DrQ-v2 (one evaluation 'episode' per row "
            "holding the published mean return).")
    return store.register_and_ingest({"name": study, "grid_path": IMPORTED, "grid_text": text,
                                      "grid_hash": hashlib.sha256(text.encode()).hexdigest()},
                                     list(cells.values()), runs, located)
