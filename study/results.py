"""Results as tidy pandas DataFrames, for notebooks: ``from study import results``.

Every function takes ``db``: a :class:`study.store.Store`, an SQLAlchemy URL, a path to an SQLite
file, or None for ``$AUGSTUDY_DB`` (else ``study.db`` in the current directory). Filters take one
value or a list of accepted values; cell parameters filter by name, e.g. ``runs(db, augmentation="none")``
(an augmentation also matches by its name alone) or ``params={"agent.lr": 1e-4}`` for dotted names.

Only each run's current attempt counts. NaN returns stay NaN: a mean over episodes that include a
NaN is NaN, never the mean of the others. Frames are environment frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from study.store import Store, default_url

_STORES: dict[str, Store] = {}
__all__ = ["open_store", "runs", "episodes", "curves", "final_returns", "final_scores", "probes"]


def open_store(db: Store | str | Path | None = None) -> Store:
    """The store for ``db`` (see the module doc); an existing Store is returned as is."""
    if isinstance(db, Store):
        return db
    text = default_url() if db is None else str(db)
    url = text if "://" in text else f"sqlite:///{Path(text).resolve()}"
    if url not in _STORES:  # one engine per database for the notebook's life, not one per call
        _STORES[url] = Store(url)
    return _STORES[url]


def runs(db=None, *, study=None, task=None, seed=None, status=None, params: Mapping[str, Any] | None = None,
         **cell_params) -> pd.DataFrame:
    """One row per run. Columns: run_id, study, cell (label), cell_key, params (dict), task, seed, status,
    attempt, train_frames, frames_done, host, device, job_id, code_version, started_at, finished_at,
    wall_seconds, error, config (dict of the resolved RunConfig)."""
    store = open_store(db)
    studies = _values(study)
    frame = store.runs_frame(studies[0] if studies and len(studies) == 1 else None)
    for column, wanted in (("study", study), ("task", task), ("seed", seed), ("status", status)):
        if wanted is not None:
            frame = frame[frame[column].isin(_values(wanted))]
    for name, wanted in {**(params or {}), **cell_params}.items():
        frame = frame[frame["params"].map(lambda p, n=name, w=wanted: n in p and _matches(p[n], w))]
    return frame.reset_index(drop=True)


def episodes(db=None, **filters) -> pd.DataFrame:
    """Evaluation episodes. Columns: run_id, study, cell, task, seed, status, frame, episode, return,
    length (agent steps)."""
    store = open_store(db)
    selected = runs(store, **filters)
    studies = _values(filters.get("study"))
    frame = store.episodes_frame(studies[0] if studies and len(studies) == 1 else None)
    return frame[frame.run_id.isin(selected.run_id)].reset_index(drop=True)


def curves(db=None, **filters) -> pd.DataFrame:
    """Learning curves: the mean return over each evaluation's episodes. Columns: run_id, study, cell, task,
    seed, status, frame, mean_return, episodes."""
    eps = episodes(db, **filters)
    keys = ["run_id", "study", "cell", "task", "seed", "status", "frame"]
    return (eps.groupby(keys, sort=True)["return"]
            .agg(mean_return=lambda r: r.mean(skipna=False), episodes="size").reset_index())


def final_returns(db=None, *, status="done", **filters) -> pd.DataFrame:
    """One row per run: its mean return at its last evaluated frame. Columns: cell, task, seed, run_id,
    frame, score, episodes. Only runs whose status is ``status`` (default: done) count."""
    from study import report  # lazily: it selects matplotlib's Agg backend

    return report.final_scores(episodes(db, status=status, **filters))


def final_scores(db=None, *, scale: float | None = None, status="done", **filters) -> dict[str, np.ndarray]:
    """``{cell: (runs x tasks) array}`` of final returns divided by ``scale`` (default: the DMC constant 1000,
    as :mod:`study.analysis.stats` expects), tasks in sorted order, keeping the seeds done on every task of
    the cell: ready for ``stats.iqm_intervals`` or rliable."""
    from study import report
    from study.analysis.stats import SCORE_SCALE

    matrices, _ = report.score_matrices(final_returns(db, status=status, **filters),
                                        SCORE_SCALE["dmc"] if scale is None else scale)
    return matrices


def probes(db=None, **filters) -> pd.DataFrame:
    """Robustness-probe episodes. Columns: run_id, study, cell, task, seed, frame, op, op_spec (dict),
    strength, episode, return."""
    store = open_store(db)
    selected = runs(store, **filters)
    frame = store.probes_frame()
    return frame[frame.run_id.isin(selected.run_id)].reset_index(drop=True)


def _values(value) -> list | None:
    if value is None:
        return None
    return list(value) if isinstance(value, list | tuple | set) else [value]


def _matches(actual: Any, wanted: Any) -> bool:
    """``wanted`` equals ``actual``, or names it, or (mappings) gives some of its entries with equal values:
    a filter need not spell the defaults a resolved augmentation spec carries."""
    return any(_sub(actual, w) or (isinstance(actual, dict) and actual.get("name") == w) for w in _values(wanted))


def _sub(actual: Any, wanted: Any) -> bool:
    if isinstance(actual, dict) and isinstance(wanted, dict):
        return all(k in actual and _sub(actual[k], v) for k, v in wanted.items())
    return actual == wanted
