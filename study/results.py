"""Results as tidy pandas DataFrames, for notebooks: ``from study import results``.

Every function takes ``db``: a :class:`study.store.Store`, an SQLAlchemy URL, a path to an SQLite
file (relative to the current folder), or None for ``$AUGSTUDY_DB`` (the same forms; else ``study.db`` in
the current folder): the rule of ``--db`` (:func:`study.store.database_url`). Filters take one
value or a list of accepted values and match each run's *resolved* configuration, whatever syntax its
grid used: ``augmentation="pad_resize_hd"`` (a name), ``augmentation={"name": "pad_crop", "pad": 4}``
(some of its parameters), ``params={"augmentation.strength": 8, "agent.lr": 1e-4}`` (dotted paths
into the config), ``train_frames=500_000``.

The numbers are the reports' (:mod:`study.read.study_data`: one reader, one rule of what counts): final
scores are each counted run's evaluation at its frame budget, no counted run is dropped (a cell with
unequal runs per task gives a NaN-padded matrix, which :mod:`study.read.stats` bootstraps per
task), and whatever is left out is listed by :func:`excluded` and announced by an
:class:`ExcludedRunsWarning`. Only each run's current attempt counts. NaN returns stay NaN. Frames
are environment frames.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from agent.config import RunConfig
from study.errors import UnknownKeyError
from study.read import PROTOCOLS
from study.store import RUN_STATUSES, Store, database_url, reading

_STORES: dict[str, Store] = {}
__all__ = ["open_store", "runs", "episodes", "curves", "final_returns", "final_scores", "excluded", "probes",
           "d_banks", "verdicts", "ExcludedRunsWarning", "skipped"]


class ExcludedRunsWarning(UserWarning):
    """Some selected runs do not count (unfinished, or no complete evaluation at their budget)."""


def open_store(db: Store | str | Path | None = None) -> Store:
    """The store for ``db`` (see the module doc); an existing Store is returned as is."""
    if isinstance(db, Store):
        return db
    url = database_url(db)
    if url not in _STORES:  # one engine per database for the notebook's life, not one per call
        _STORES[url] = Store(url)
    return _STORES[url]


def runs(db=None, *, study=None, task=None, seed=None, status=None, params: Mapping[str, Any] | None = None,
         **config_filters) -> pd.DataFrame:
    """One row per run. Columns: run_id, study, cell (label), cell_key, params (the cell's axis values as
    its grid wrote them), task, seed, status, attempt, train_frames, frames_done, host, device, job_id,
    code_version, started_at, finished_at, wall_seconds, error, config (the resolved RunConfig), runtime,
    skip_reason (why an adaptive study skipped the run, or None)."""
    unknown = sorted(set(config_filters) - set(CONFIG_KEYS))
    if unknown:
        raise UnknownKeyError("keyword", unknown[0], {*FILTERS, *CONFIG_KEYS})
    store = open_store(db)
    studies = _values(study)
    if studies:
        _known("study", studies, store.studies())
    frame = reading.runs(store, studies[0] if studies and len(studies) == 1 else None)
    if status is not None:
        _known("status", _values(status), RUN_STATUSES)
    for column, wanted in (("study", study), ("task", task), ("seed", seed), ("status", status)):
        if wanted is not None:
            if column in ("task", "seed"):
                _known(column, _values(wanted), frame[column])
            frame = frame[frame[column].isin(_values(wanted))]
    for path, wanted in {**(params or {}), **config_filters}.items():
        frame = frame[_selected(frame, path, wanted)]
    return frame.reset_index(drop=True)


FILTERS = ("study", "task", "seed", "status", "params")
CONFIG_KEYS = tuple(f.name for f in dataclasses.fields(RunConfig))
"""The keywords a filter takes: the named ones, and the resolved config's top-level keys (``augmentation=``)."""


def _known(kind: str, wanted: list, present) -> None:
    """Every ``wanted`` value is one the database holds (``present``), as the CLI checks its options: else one
    :class:`UnknownKeyError` naming it and the valid values, never a silently empty table."""
    valid = sorted(set(present), key=str)
    for value in wanted:
        if value not in valid:
            raise UnknownKeyError(kind, value, [str(v) for v in valid] or ["(none: the selection is empty)"])


def _selected(frame: pd.DataFrame, path: str, wanted: Any) -> pd.Series:
    """Which runs of ``frame`` the filter ``path=wanted`` keeps. A path no selected run's config has, or an
    accepted value no selected run has there, is an :class:`UnknownKeyError` naming the valid ones."""
    actual = frame["config"].map(lambda c: _lookup(c, path))
    if frame.empty:
        return pd.Series(False, index=frame.index)
    if all(a is _MISSING for a in actual):
        head, _, _ = path.rpartition(".")
        level = {k for c in frame["config"] for k in (_keys(_lookup(c, head)) if head else c)}
        raise UnknownKeyError("config key", path, [f"{head}.{k}" if head else k for k in level])
    for w in _accepted(wanted):
        if not actual.map(lambda a, w=w: _matches(a, [w])).any():
            raise UnknownKeyError(path, w, sorted({_shown(a, w) for a in actual if a is not _MISSING}))
    return actual.map(lambda a: _matches(a, wanted))


def _keys(value: Any) -> list:
    return list(value) if isinstance(value, Mapping) else []


def _shown(actual: Any, wanted: Any) -> str:
    """A value a filter could have given, as the user wrote theirs: an augmentation's name for a name."""
    if isinstance(actual, Mapping) and "name" in actual and not isinstance(wanted, Mapping):
        return str(actual["name"])
    return repr(actual) if not isinstance(actual, str) else actual


def episodes(db=None, **filters) -> pd.DataFrame:
    """Evaluation episodes. Columns: run_id, study, cell, task, seed, status, frame, episode, return,
    length (agent steps)."""
    store = open_store(db)
    selected = runs(store, **filters)
    studies = _values(filters.get("study"))
    frame = reading.episodes(store, studies[0] if studies and len(studies) == 1 else None)
    return frame[frame.run_id.isin(selected.run_id)].reset_index(drop=True)


def curves(db=None, **filters) -> pd.DataFrame:
    """Learning curves: the mean return over each evaluation's episodes (NaN if any episode's is). Columns:
    run_id, study, cell, task, seed, status, frame, mean_return, episodes."""
    eps = episodes(db, **filters)
    keys = ["run_id", "study", "cell", "task", "seed", "status", "frame"]
    return (eps.groupby(keys, sort=True)["return"]
            .agg(mean_return=lambda r: r.mean(skipna=False), episodes="size").reset_index())


def final_returns(db=None, **filters) -> pd.DataFrame:
    """One row per counted run: its mean return at its frame budget. Columns: study, cell, task, seed,
    run_id, frame, score, episodes. Runs that do not count are left out with an ExcludedRunsWarning
    (:func:`excluded` lists them and why)."""
    per_study = _studies_of(db, filters)
    frames = [data.run_scores().assign(study=data.name)[lambda d, ids=ids: d.run_id.isin(ids)]
              for data, ids in per_study]
    _warn_excluded(per_study)
    cols = ["study", "cell", "task", "seed", "run_id", "frame", "score", "episodes"]
    out = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=cols)
    return out[cols].sort_values(["study", "cell", "task", "seed"]).reset_index(drop=True)


def final_scores(db=None, *, scale: float | None = None, protocol: str = PROTOCOLS[0],
                 **filters) -> dict[str, np.ndarray]:
    """``{cell: (rows, tasks) array}`` of final returns divided by ``scale`` (default: the DMC constant 1000,
    as :mod:`study.read.stats` expects), tasks in sorted order: ready for ``stats.interval_estimates``
    (or rliable, where every task has the same number of rows). The protocol is the reports' (``study report
    --protocol``), with their default: ``"episodes"`` (the paper's) gives one row per final evaluation
    episode of every counted run, so ``stats.interval_estimates`` of it gives the IQM and interval that
    ``study report`` prints; ``"runs"`` one row per run (its mean final return). A task with fewer rows than
    the others has NaN below its last one; no run is dropped. Keys are cell labels, ``study: cell`` when the
    filters select several studies."""
    if protocol not in PROTOCOLS:
        raise UnknownKeyError("protocol", protocol, PROTOCOLS)
    from study.read.stats import SCORE_SCALE
    from study.read.study_data import matrix

    per_study = _studies_of(db, filters)
    _warn_excluded(per_study)
    out = {}
    for data, ids in per_study:
        finals = data.finals[data.finals.run_id.isin(ids)]
        for cell, group in finals.groupby("cell"):
            key = cell if len(per_study) == 1 else f"{data.name}: {cell}"
            out[key] = matrix(group, protocol) / (SCORE_SCALE["dmc"] if scale is None else scale)
    return out


def verdicts(db=None, *, level: float = 0.05, reps: int = 2000, seed: int = 0, finding: int | None = None,
             claims: list[str] | None = None, parts: bool = False) -> pd.DataFrame:
    """The verdict on each claim of the paper (``study report claims``): claim, title, verdict (HOLDS,
    CONTRADICTED, UNDECIDED, MISSING), parts, holds, contradicted, undecided, missing, effect, low, high (the
    ``1 - level`` interval of the first deciding part), runs, seeds, excluded, needs, figure, study, finding, by.
    ``parts=True``: one row per part instead (claim, part, detail, effect, low, high, relative, verdict, runs,
    seeds, excluded, needs). The rule and ``level``: docs/reports.md, "Claim verdicts". Column ``by`` says whose
    claim it is: ``paper``, or ``yours`` for the claims on a plugin's op of your studies (``yours:STUDY:OP:...``,
    docs/your-augmentation.md; not asked for with ``finding``)."""
    from study.read import claim_verdicts
    from study.read.user_claims import every_claim

    source = claim_verdicts.StoreSource(open_store(db))
    by_claim, by_part = claim_verdicts.verdicts(source, every_claim(source, finding, claims), level, reps, seed)
    return by_part if parts else by_claim


def skipped(db=None, *, study: str | None = None) -> pd.DataFrame:
    """The runs stored ``skipped``: seeds an adaptive study does not run (their cell's every claim part was decided
    before their wave), and why: study, cell, task, seed, run_id, reason (docs/reports.md, "Adaptive studies").
    They count in no score; a run shared with another study is listed under each."""
    got = reading.runs(open_store(db), study)
    got = got[got.status == "skipped"].rename(columns={"skip_reason": "reason"})
    return got[["study", "cell", "task", "seed", "run_id", "reason"]].reset_index(drop=True)


def excluded(db=None, **filters) -> pd.DataFrame:
    """The selected runs that do not count, and why. Columns: study, cell, task, seed, run_id, reason."""
    return _excluded(_studies_of(db, filters))


def _excluded(per_study: list) -> pd.DataFrame:
    frames = [data.excluded.assign(study=data.name)[lambda d, ids=ids: d.run_id.isin(ids)]
              for data, ids in per_study]
    cols = ["study", "cell", "task", "seed", "run_id", "reason"]
    return pd.concat(frames, ignore_index=True)[cols] if frames else pd.DataFrame(columns=cols)


def _warn_excluded(per_study: list) -> None:
    left_out = _excluded(per_study)
    if len(left_out):
        reasons = "; ".join(f"{n} {r}" for r, n in left_out.groupby("reason").size().items())
        warnings.warn(f"{len(left_out)} selected run(s) do not count ({reasons}): results.excluded() lists them",
                      ExcludedRunsWarning, stacklevel=3)


def probes(db=None, **filters) -> pd.DataFrame:
    """Robustness-probe episodes. Columns: run_id, study, cell, task, seed, frame, op, op_spec (dict),
    strength, episode, return."""
    store = open_store(db)
    selected = runs(store, **filters)
    frame = reading.probes(store)
    return frame[frame.run_id.isin(selected.run_id)].reset_index(drop=True)


def d_banks(db=None, **filters) -> pd.DataFrame:
    """The D-banks each selected run sampled from (the -HD ops at a limited spatial diversity D), as its start
    record kept them (``runs.runtime.d_banks``, agent.augment.d_banks): one row per run, op and strength.
    Columns: run_id, study, cell, task, seed, place (the op's path in the augmentation, ``augmentation.ops[1]``),
    op, bank_seed, pinned (the grid gave the op's ``seed``: the same sets in every run), diversity, strength,
    sets (the D distinct parameter sets at that strength, each a tuple in the op's layout: (dx, dy) for
    Translate-HD). Runs not started yet, and runs started by code older than this record, have no rows."""
    cols = ["run_id", "study", "cell", "task", "seed", "place", "op", "bank_seed", "pinned", "diversity", "strength",
            "sets"]
    rows = []
    for run in runs(db, **filters).itertuples():
        for bank in (run.runtime or {}).get("d_banks", []):
            lo = bank["strength"][0]
            for i, sets in enumerate(bank["sets"]):
                rows.append((run.run_id, run.study, run.cell, run.task, run.seed, bank["place"], bank["op"],
                             bank["seed"], bank["pinned"], bank["diversity"], lo + i, [tuple(s) for s in sets]))
    return pd.DataFrame(rows, columns=cols)


def _studies_of(db, filters: Mapping[str, Any]) -> list:
    """``[(StudyData, selected run ids)]`` for each study with a selected run."""
    from study.read import study_data

    store = open_store(db)
    selected = runs(store, **filters)
    return [(study_data.load(store, name), set(group.run_id)) for name, group in selected.groupby("study")]


def _lookup(config: Mapping[str, Any], path: str) -> Any:
    """``config`` at a dotted ``path`` (``augmentation.strength``, ``agent.lr``); a missing key gives a
    sentinel that matches nothing."""
    value: Any = config
    for part in path.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return _MISSING
        value = value[part]
    return value


_MISSING = object()


def _values(value) -> list | None:
    if value is None:
        return None
    return list(value) if isinstance(value, list | tuple | set) else [value]


def _accepted(wanted: Any) -> list:
    """A filter's accepted values: a list or tuple of them, else the one value (None included)."""
    return list(wanted) if isinstance(wanted, list | tuple | set) else [wanted]


def _matches(actual: Any, wanted: Any) -> bool:
    """``wanted`` equals ``actual``, or names it (an augmentation by its name), or (mappings) gives some of
    its entries with equal values: a filter need not spell the defaults a resolved spec carries."""
    if actual is _MISSING:
        return False
    return any(_sub(actual, w) or (isinstance(actual, dict) and actual.get("name") == w) for w in _accepted(wanted))


def _sub(actual: Any, wanted: Any) -> bool:
    if isinstance(actual, dict) and isinstance(wanted, dict):
        return all(k in actual and _sub(actual[k], v) for k, v in wanted.items())
    if isinstance(actual, list) and isinstance(wanted, (list, tuple)):
        return len(actual) == len(wanted) and all(_sub(a, w) for a, w in zip(actual, wanted, strict=True))
    return actual == wanted
