"""Synthetic results databases (for benchmarks and tests of the reports), written in bulk.

Rows go in with SQLAlchemy Core ``executemany`` in chunks, through the same tables the real store
writes; every run is marked ``done`` with ``code_version='synthetic'`` so a synthetic database can
never be mistaken for real results.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
from collections.abc import Callable, Iterator, Sequence

import numpy as np
from sqlalchemy import Column, Float, Integer, MetaData, String, Table, insert

from agent.config import AgentConfig, EnvConfig
from study.store.models import AugScheduleRow, CellRow, EvalEpisodeRow, RunRow, StudyRow, TrainMetricRow
from study.store.reading import PROBE_TABLE, has_table
from study.store.store import Store

CHUNK = 50_000
STRENGTH_PARAM = {"pad_crop": "pad"}
"""The strength parameter of a probed op when it is not called ``strength``."""


@dataclasses.dataclass(frozen=True)
class SyntheticStudy:
    name: str
    tasks: tuple[str, ...]
    cells: tuple[dict, ...]
    """Each cell's params, e.g. ``{"augmentation": {"name": "pad_crop", "pad": 4}}``."""
    train_frames: int
    level: Callable[[dict, str], float]
    """Final mean return of a cell (params) on a task."""
    seeds: int = 10
    eval_every_frames: int = 10_000
    eval_episodes: int = 10
    metrics: tuple[str, ...] = ()
    """Training metrics to write at every evaluation frame (e.g. q_variance)."""
    metric_value: Callable[[dict, str, np.ndarray], np.ndarray] | None = None


def _chunks(rows: Iterator[dict]) -> Iterator[list[dict]]:
    buf = []
    for r in rows:
        buf.append(r)
        if len(buf) >= CHUNK:
            yield buf
            buf = []
    if buf:
        yield buf


def _label(params: dict) -> str:
    aug = params.get("augmentation", {})
    extra = ", ".join(f"{k}={json.dumps(v)}" for k, v in aug.items() if k != "name")
    return f"augmentation={aug.get('name')}" + (f"({extra})" if extra else "")


def build(url: str, studies: Sequence[SyntheticStudy], seed: int = 0, probes: bool = True) -> dict[str, int]:
    """Write ``studies`` into a fresh database at ``url``; returns row counts."""
    store = Store(url, migrate=True)
    rng = np.random.default_rng(seed)
    now = dt.datetime(2026, 1, 1)
    counts = {"runs": 0, "eval_episodes": 0, "train_metrics": 0, "aug_schedule": 0}
    with store.engine.begin() as conn:
        for sid, st in enumerate(studies, 1):
            conn.execute(insert(StudyRow.__table__), [{"id": sid, "name": st.name, "grid_path": "synthetic",
                                                        "grid_text": "", "grid_hash": "", "created_at": now}])
            runs, evals, metrics, sched = [], [], [], []
            frames = np.arange(0, st.train_frames + 1, st.eval_every_frames)
            if frames[-1] != st.train_frames:  # runs always evaluate at the end of their budget
                frames = np.append(frames, st.train_frames)
            for ci, params in enumerate(st.cells):
                cell_id = sid * 10_000 + ci
                key = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:12]
                conn.execute(insert(CellRow.__table__), [{"id": cell_id, "study_id": sid, "key": key,
                                                           "label": _label(params),
                                                           "params": json.dumps(params, sort_keys=True)}])
                for task in st.tasks:
                    level = st.level(params, task)
                    for s in range(st.seeds):
                        config = {"task": task, "seed": s, "augmentation": params.get("augmentation"),
                                  "train_frames": st.train_frames, "eval_every_frames": st.eval_every_frames,
                                  "eval_episodes": st.eval_episodes, "env": dataclasses.asdict(EnvConfig()),
                                  "agent": dataclasses.asdict(AgentConfig()), "stability_every_updates": 0}
                        rid = hashlib.sha256(f"{st.name}/{key}/{task}/{s}".encode()).hexdigest()[:16]
                        runs.append({"id": rid, "study_id": sid, "cell_id": cell_id, "task": task, "seed": s,
                                     "config": json.dumps(config, sort_keys=True), "train_frames": st.train_frames,
                                     "status": "done", "attempt": 1, "frames_done": st.train_frames,
                                     "code_version": "synthetic", "created_at": now, "host": "synthetic"})
                        run_level = level * rng.normal(1.0, 0.08)
                        curve = run_level * (1 - np.exp(-4.0 * frames / st.train_frames))
                        returns = np.clip(curve[:, None] + rng.normal(0, 0.06 * max(level, 1), (len(frames),
                                                                                               st.eval_episodes)),
                                          0, 1000)
                        evals.append((rid, frames, returns))
                        if st.metrics and st.metric_value:
                            for name in st.metrics:
                                metrics.append((rid, name, frames, st.metric_value(params, name, frames)
                                                * rng.lognormal(0, 0.1, len(frames))))
                        aug = params.get("augmentation", {})
                        if aug.get("name") == "cycling":
                            steps = np.arange(0, st.train_frames // 2, aug.get("interval_steps", 100_000))
                            names = [m if isinstance(m, str) else m["name"] for m in aug["ops"]]
                            sched += [{"run_id": rid, "attempt": 1, "step": int(t),
                                       "op": names[i % len(names)]} for i, t in enumerate(steps)]
            conn.execute(insert(RunRow.__table__), runs)
            counts["runs"] += len(runs)

            def episode_rows(evals=evals):
                for rid, fr, ret in evals:
                    for i, f in enumerate(fr.tolist()):
                        for e, r in enumerate(ret[i].tolist()):
                            yield {"run_id": rid, "attempt": 1, "frame": f, "episode": e, "return": r,
                                   "length": 500}

            for chunk in _chunks(episode_rows()):
                conn.execute(insert(EvalEpisodeRow.__table__), chunk)
                counts["eval_episodes"] += len(chunk)
            mrows = [{"run_id": rid, "attempt": 1, "frame": int(f), "name": n, "value": float(v)}
                     for rid, n, fr, vals in metrics for f, v in zip(fr, vals, strict=True)]
            for chunk in _chunks(iter(mrows)):
                conn.execute(insert(TrainMetricRow.__table__), chunk)
                counts["train_metrics"] += len(chunk)
            if sched:
                conn.execute(insert(AugScheduleRow.__table__), sched)
                counts["aug_schedule"] += len(sched)
    if probes:
        counts["probe_results"] = _probes(store, rng)
    store.close()
    return counts


def _probes(store: Store, rng: np.random.Generator) -> int:
    """Hardness probes of the ``hardness_probe`` study's no-DA policies (creates the table if missing)."""
    md = MetaData()
    if has_table(store, PROBE_TABLE):  # the store's own schema: fill whatever extra columns it has
        table = Table(PROBE_TABLE, md, autoload_with=store.engine)
    else:
        table = Table(PROBE_TABLE, md, Column("id", Integer, primary_key=True, autoincrement=True),
                      Column("run_id", String(32)), Column("op", String(100)), Column("strength", Float),
                      Column("episode", Integer), Column("return", Float))
        md.create_all(store.engine)
    extra = {"attempt": 1, "frame": 500_000, "created_at": dt.datetime(2026, 1, 1)}
    extra = {k: v for k, v in extra.items() if k in table.c}
    runs = store.runs_frame("hardness_probe")
    levels = {"pad_crop": (0, 2, 4, 6, 8), "rand_pr": (0, 4, 8, 12, 16), "pad_resize_hd": (0, 4, 8, 12, 16),
              "crop_shift_hd": (0, 4, 8, 12, 16), "translate_hd": (0, 4, 8, 12, 16)}
    slopes = {"pad_crop": 0.09, "rand_pr": 0.012, "pad_resize_hd": 0.012, "crop_shift_hd": 0.05, "translate_hd": 0.07}
    rows = []
    for rid in runs.run_id:
        clean = rng.normal(900, 30)
        rows += [{"run_id": rid, "op": "none", "strength": 0.0, "episode": e, "return": float(clean)} for e in range(10)]
        for op, strengths in levels.items():
            for s in strengths:
                ret = clean / (1 + slopes[op] * s) * rng.normal(1, 0.02, 10)
                rows += [{"run_id": rid, "op": op, "strength": float(s), "episode": e, "return": float(r)}
                         for e, r in enumerate(ret)]
    for r in rows:
        r.update(extra)
        if "op_spec" in table.c:
            r["op_spec"] = json.dumps({"name": r["op"], STRENGTH_PARAM.get(r["op"], "strength"): r["strength"]})
    with store.engine.begin() as conn:
        conn.execute(insert(table), rows)
    return len(rows)
