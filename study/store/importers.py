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
import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from study.errors import ConfigError
from study.grid.model import digest
from study.journal import records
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


MAX_CSV_ROWS = 1_000_000
"""Most rows one curve file may hold (a published file has 1,501; every task of the paper together ~30,000)."""
MAX_FRAME = 10**9
"""The largest frame a curve may reach: the largest budget a run may have (agent.config's train_frames)."""


def _read(path: Path) -> pd.DataFrame:
    _check_header(path)
    try:
        with warnings.catch_warnings():  # index_col=False: a row with a field too many is refused, not an index
            warnings.simplefilter("error", pd.errors.ParserWarning)
            table = pd.read_csv(path, nrows=MAX_CSV_ROWS + 1, index_col=False)  # every read is bounded
    except pd.errors.ParserWarning:
        raise ConfigError(f"{path}: not a DrQ-v2 curve CSV: a row has more fields than the header") from None
    except (OSError, ValueError, OverflowError, UnicodeDecodeError) as e:
        said = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        uneven = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", said)
        if uneven:  # pandas' tokenizer words it for its own developers
            said = f"line {uneven[2]} has {uneven[3]} fields, the header {uneven[1]}"
        raise ConfigError(f"{path}: not a DrQ-v2 curve CSV: {said}") from None
    if len(table) > MAX_CSV_ROWS:
        raise ConfigError(f"{path}: more than {MAX_CSV_ROWS:,} rows: not a DrQ-v2 curve file (split it)")
    if len(table.columns) and (table.columns[0] == "" or str(table.columns[0]).startswith("Unnamed")):
        table = table.drop(columns=table.columns[0])  # the row index pandas writes: not data
    missing = [c for c in DRQV2_COLUMNS if c not in table.columns]
    if missing:
        raise _missing_columns(path, missing)
    table = _checked_values(path, table)
    dupes = table[table.duplicated(["agent", "task", "seed", "frame"], keep=False)]
    if len(dupes):
        row = dupes.iloc[0]
        raise ConfigError(f"{path}: frame {row.frame} of {row.agent} {row.task} seed {row.seed} appears twice")
    return table


def _check_header(path: Path) -> None:
    """The file's first line is a CSV header naming every column of :data:`DRQV2_COLUMNS`: a README or a grid
    given by mistake is said in one line before pandas reads it."""
    try:
        with open(path, "rb") as f:
            first = f.readline(64 * 1024).decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a DrQ-v2 curve CSV: not UTF-8 text") from None
    names = {n.strip().strip('"') for n in first.strip().split(",")}
    missing = [c for c in DRQV2_COLUMNS if c not in names]
    if missing:
        raise _missing_columns(path, missing)


def _missing_columns(path: Path, missing: list[str]) -> ConfigError:
    return ConfigError(f"{path}: missing columns {', '.join(missing)}; a DrQ-v2 curve file is a CSV whose first "
                       f"line names {', '.join(DRQV2_COLUMNS)}")


def _checked_values(path: Path, table: pd.DataFrame) -> pd.DataFrame:
    """The table with integer seeds and frames, or a one-line error naming the first bad row (its line in the file)
    and the allowed values: no row is dropped or converted silently (a missing agent, a fractional frame)."""
    bounds = {"seed": (0, 2**31 - 1), "frame": (0, MAX_FRAME)}
    for column in ("agent", "task"):
        bad = table[column].isna() | (table[column].astype(str).str.len() > 100)
        _refuse_first(path, table, bad, column, "a name of 1 to 100 characters")
    out = table.copy()
    for column, (low, high) in bounds.items():
        values = pd.to_numeric(table[column], errors="coerce")
        bad = values.isna() | (values % 1 != 0) | (values < low) | (values > high)
        _refuse_first(path, table, bad, column, f"an integer in [{low:,}, {high:,}]")
        out[column] = values.astype("int64")
    for column in ("episode_reward", "hour"):
        values = pd.to_numeric(table[column], errors="coerce")
        bad = values.isna() & table[column].notna()  # a missing reward stays NaN; a word is no number
        if column == "hour":
            bad |= values.abs() > 1e9
        _refuse_first(path, table, bad, column, "a number")
        out[column] = values.astype("float64")
    return out


def _refuse_first(path: Path, table: pd.DataFrame, bad: pd.Series, column: str, allowed: str) -> None:
    if bad.any():
        i = int(bad.to_numpy().nonzero()[0][0])
        value = table[column].iloc[i]
        value = value.item() if hasattr(value, "item") else value  # 1.5, not np.float64(1.5)
        raise ConfigError(f"{path}:{i + 2}: {column} must be {allowed}; got {value!r} "
                          f"({int(bad.sum()):,} such rows)")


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
