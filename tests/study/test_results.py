"""The notebook API (study.results) and the SQL views, against a database written by direct Store writes."""

from __future__ import annotations

import math
import sqlite3

import numpy as np
import pytest

from study import results
from study.grid import parse_grid
from study.journal import records
from study.store import Store
from tests.study.attempts import begin

SMALL_GRID = """
study: small
tasks: [cartpole_balance, walker_walk]
seeds: 3
train_frames: 2000
eval: {every_frames: 1000, episodes: 2}
agent: {seed_frames: 1000}
axes:
  augmentation:
    - none
    - {name: pad_crop, pad: 4}
"""
FRAMES = (0, 1000, 2000)


def episode_return(cell: int, task: int, seed: int, frame: int, episode: int) -> float:
    return 100.0 * cell + 10.0 * task + seed + frame / 1000 + episode / 4


def build_small_db(path_or_url) -> str:
    """12 runs (2 cells x 2 tasks x 3 seeds) with 3 evaluations of 2 episodes each; the last run failed
    half-way, and one episode of the first run is NaN. Takes an SQLite file path or any URL."""
    url = str(path_or_url) if "://" in str(path_or_url) else f"sqlite:///{path_or_url}"
    store = Store(url, migrate=True)
    grid = parse_grid(SMALL_GRID, "small.yaml")
    store.register(grid)
    cell_index = {c.key: int(c.label != "augmentation=none") for c in grid.cells}
    tasks = sorted(grid.tasks)
    for n, spec in enumerate(grid.runs):
        c, t, seed = cell_index[spec.cell_key], tasks.index(spec.config.task), spec.config.seed
        attempt = begin(store, spec.run_id, code_version="t")
        last = n == len(grid.runs) - 1
        written = []
        for frame in FRAMES[:2] if last else FRAMES:
            returns = [episode_return(c, t, seed, frame, e) for e in range(2)]
            if n == 0 and frame == 1000:
                returns[1] = math.nan
            written.append(records.evaluation(spec.run_id, attempt, frame, returns, [500, 500]))
        written.append(records.fail(spec.run_id, attempt, error="RuntimeError: test") if last
                       else records.finish(spec.run_id, attempt, frames=2000, wall_seconds=1.0))
        store.ingest([("test", rec) for rec in written])
    store.close()
    return url


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return build_small_db(tmp_path_factory.mktemp("results") / "small.db")


def test_runs_filters(db):
    assert len(results.runs(db)) == 12
    assert len(results.runs(db, study="small", status="done")) == 11
    assert len(results.runs(db, task="walker_walk", seed=[0, 1])) == 4
    none = results.runs(db, augmentation="none")
    assert len(none) == 6 and set(none.cell) == {"augmentation=none"}
    assert len(results.runs(db, augmentation="pad_crop")) == 6  # an augmentation matches by its name
    assert len(results.runs(db, params={"augmentation": {"name": "pad_crop", "pad": 4}})) == 6
    with pytest.raises(results.UnknownKeyError, match="unknown study 'other'; valid: small"):
        results.runs(db, study="other")


def test_episodes_and_curves(db):
    eps = results.episodes(db, status="done")
    assert len(eps) == 11 * 3 * 2
    assert list(eps.columns) == ["run_id", "study", "cell", "task", "seed", "status", "frame", "episode",
                                 "return", "length"]
    curves = results.curves(db)
    assert len(curves) == 11 * 3 + 2
    first = results.runs(db).run_id  # the run with a NaN episode at frame 1000
    nan_points = curves[curves.mean_return.isna()]
    assert len(nan_points) == 1 and nan_points.frame.item() == 1000 and nan_points.run_id.item() in set(first)


def test_final_scores_ready_for_rliable(db):
    scores = results.final_scores(db, protocol="runs")
    assert set(scores) == {"augmentation=none", "augmentation=pad_crop"}
    none = scores["augmentation=none"]
    assert none.shape == (3, 2)  # seeds x tasks (cartpole_balance, walker_walk)
    expected = np.array([[(episode_return(0, t, s, 2000, 0) + episode_return(0, t, s, 2000, 1)) / 2 / 1000
                          for t in range(2)] for s in range(3)])
    assert np.allclose(none, expected)
    pad = scores["augmentation=pad_crop"]  # no seed is dropped: the task whose seed 2 failed is NaN-padded
    assert pad.shape == (3, 2) and np.isnan(pad[2, 1]) and np.isfinite(pad).sum() == 5
    finals = results.final_returns(db)
    assert len(finals) == 11 and set(finals.frame) == {2000}
    episodes = results.final_scores(db)["augmentation=none"]  # the reports' protocol: a row per final episode
    assert episodes.shape == (6, 2) and np.allclose(episodes.reshape(3, 2, 2).mean(axis=1), expected)


def test_what_does_not_count_is_listed_and_announced(db):
    with pytest.warns(results.ExcludedRunsWarning, match="1 selected run.* do not count .*1 status failed"):
        results.final_returns(db)
    left_out = results.excluded(db)
    assert len(left_out) == 1 and left_out.reason.item() == "status failed" and left_out.seed.item() == 2


def test_filters_match_the_resolved_config_whatever_the_grid_syntax(tmp_path):
    """One cell written three ways (an augmentation axis, augmentation.name, include): the same filters
    find it, since they read the run's resolved augmentation, not the cell's axis values."""
    store = Store(f"sqlite:///{tmp_path / 'syntax.db'}", migrate=True)
    for name, axes in (("axis", "axes: {augmentation: [{name: translate_hd, strength: 8}]}"),
                       ("dotted", "axes: {augmentation.name: [translate_hd], augmentation.strength: [8]}"),
                       ("include", "augmentation: none\ninclude: [{augmentation: {name: translate_hd, strength: 8}}]")):
        text = f"study: {name}\ntasks: [cartpole_balance]\nseeds: 1\ntrain_frames: 8000\n{axes}\n"
        store.register(parse_grid(text, f"{name}.yaml"))
    for wanted in ({"augmentation": "translate_hd"}, {"augmentation": {"name": "translate_hd", "strength": 8}},
                   {"params": {"augmentation.strength": 8, "augmentation.diversity": None}}):
        assert sorted(results.runs(store, **wanted).study) == ["axis", "dotted", "include"], wanted


def test_sql_views_match_the_api(db):
    path = db.removeprefix("sqlite:///")
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT COUNT(*) FROM v_runs").fetchone() == (12,)
        assert conn.execute("SELECT COUNT(*) FROM v_eval_episodes").fetchone() == (11 * 6 + 4,)
        rows = conn.execute("SELECT run_id, frame, mean_return FROM v_curves ORDER BY run_id, frame").fetchall()
    curves = results.curves(db).sort_values(["run_id", "frame"])
    assert [r[:2] for r in rows] == list(zip(curves.run_id, curves.frame, strict=True))
    for (_, _, mean), api in zip(rows, curves.mean_return, strict=True):
        assert (mean is None and math.isnan(api)) or mean == pytest.approx(api)


def test_open_store_accepts_a_path_and_the_env_var(db, monkeypatch):
    path = db.removeprefix("sqlite:///")
    assert len(results.runs(path)) == 12
    monkeypatch.setenv("AUGSTUDY_DB", db)
    assert len(results.runs()) == 12
