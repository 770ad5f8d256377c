"""Reports of a study still running: curves draw unfinished runs so far (marked in progress), every score and
table counts done runs only, and the index says how far each cell has got.

The database is built the real way: the micro grid (evaluating every 1000 frames) simulated through the
launcher, journal and ingest path, then grown by one seed and one cell whose runs write through the real
recorder, some stopping after their first evaluations (running), one preempted, one never started."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from study.grid import load_grid
from study.job.recorder import JournaledRecorder
from study.launch.rehearsal import simulate_grids
from study.read import study_data
from study.read.progress import progress
from study.reports.build import build
from study.reports.catalogue import load_all
from study.reports.curves import curves_by
from study.reports.render import IN_PROGRESS, Context
from study.reports.studies import curve_label, final_table, write_study_report
from study.store import Store, reading
from tests.conftest import ROOT

MICRO = (ROOT / "grids" / "micro.yaml").read_text().replace("every_frames: 2000", "every_frames: 1000")
PAD8 = "augmentation=pad_crop(pad=8)"
RUNNING_RETURN = 5.0
"""What the unfinished runs return: far below the done runs, so that one drawn where it has not got is seen."""


def _write(rec: JournaledRecorder, run, frames: list[int]) -> None:
    rec.start(host="h", pid=1, device="cpu", job_id=None, code_version="test", log_path=None,
              config=run.config.to_dict())
    for frame in frames:
        rec.evaluation(frame, [RUNNING_RETURN] * run.config.eval_episodes, [500] * run.config.eval_episodes)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """``(store, url, run ids by (cell, seed), the per-study report written before any run was unfinished)``."""
    root = tmp_path_factory.mktemp("partial")
    url, runs_dir = f"sqlite:///{root / 'study.db'}", root / "runs"
    (root / "micro.yaml").write_text(MICRO)
    simulate_grids([root / "micro.yaml"], url, runs_dir, seeds=2, evaluations=3)  # 4 done runs: 0, 1k, 2k
    store = Store(url)
    write_study_report(Context(store, reps=200), "micro", root / "before")
    (root / "more.yaml").write_text(MICRO.replace("    - {name: pad_crop, pad: 4}\n",
                                                  "    - {name: pad_crop, pad: 4}\n    - {name: pad_crop, pad: 8}\n"))
    grid = load_grid(root / "more.yaml", {"seeds": 3})
    store.register(grid)
    labels = {cell.key: cell.label for cell in grid.cells}
    ids = {(labels[r.cell_key], r.config.seed): r for r in grid.runs}
    plan = {("augmentation=none", 2): [0, 1000], ("augmentation=pad_crop", 2): [0],
            (PAD8, 0): [0, 1000], (PAD8, 1): [0]}  # (PAD8, 2) stays pending
    for key, frames in plan.items():
        rec = JournaledRecorder(ids[key].run_id, runs_dir / ids[key].run_id, url)
        _write(rec, ids[key], frames)
        if key == ("augmentation=pad_crop", 2):
            rec.fail("requeued", status="preempted")
        rec.close()
    yield store, url, {k: r.run_id for k, r in ids.items()}, root / "before"
    store.close()


def test_the_database_holds_a_study_in_progress(study):
    store, _, ids, _ = study
    status = reading.runs(store, "micro").set_index("run_id").status
    assert status[ids["augmentation=none", 0]] == "done" and status[ids["augmentation=none", 2]] == "running"
    assert status[ids["augmentation=pad_crop", 2]] == "preempted" and status[ids[PAD8, 2]] == "pending"


def test_curves_draw_unfinished_runs_and_average_only_the_runs_at_each_frame(study):
    store, _, ids, _ = study
    data = study_data.load(store, "micro")
    assert len(data.counted) == 4 and int(data.unfinished.sum()) == 5
    assert set(data.partial.run_id) == {ids[k] for k in (("augmentation=none", 2), ("augmentation=pad_crop", 2),
                                                       (PAD8, 0), (PAD8, 1))}
    assert not set(data.partial.run_id) & set(data.curves.run_id)  # the counted curves stay done-only
    curves = curves_by(data, ["cell", "task"]).set_index(["cell", "frame"])
    done = data.curves[data.curves.cell == "augmentation=none"].groupby("frame").mean_return
    none = curves.loc["augmentation=none"]
    assert list(none.reached) == [3, 3, 2] and set(none.drawn) == {3} and set(none.unfinished) == {1}
    # The running run has reached 1000 frames: it is in the mean there, and absent (not a zero, not its
    # last value carried forward) at 2000, where the mean is the done runs' alone.
    assert none.loc[1000, "mean"] == pytest.approx((done.sum()[1000] + RUNNING_RETURN) / 3)
    assert none.loc[2000, "mean"] == pytest.approx(done.mean()[2000]) and none.loc[2000, "mean"] > 10 * RUNNING_RETURN
    pad8 = curves.loc[PAD8]  # every run unfinished: still drawn, up to its furthest evaluation
    assert list(pad8.index) == [0, 1000] and list(pad8.reached) == [2, 1] and set(pad8.unfinished) == {2}
    assert (pad8["mean"] == RUNNING_RETURN).all()


def test_progress_per_cell_from_the_runs_frame(study):
    store, *_ = study
    p = progress(reading.runs(store, "micro")).set_index("cell")
    assert p.loc["augmentation=none", ["runs", "done", "unfinished", "frames_done", "train_frames"]].tolist() == \
        [3, 2, 1, 5000, 6000]
    assert p.loc["augmentation=none", "percent"] == pytest.approx(500 / 6) and p.loc["augmentation=none",
                                                                                      "latest_frame"] == 1000
    assert p.loc["augmentation=pad_crop", ["done", "frames_done", "latest_frame"]].tolist() == [2, 4000, 0]
    assert p.loc[PAD8, ["runs", "done", "frames_done", "latest_frame"]].tolist() == [3, 0, 1000, 1000]
    finished = progress(reading.runs(store, "micro")[lambda r: r.status == "done"])
    assert (finished.percent == 100).all() and finished.latest_frame.isna().all()
    assert curve_label(PAD8, p.reset_index()) == "pad_crop(pad=8) (in progress: 0 of 3 runs done, latest frame 1k)"
    assert curve_label("augmentation=none", finished) == "none"


def test_the_per_study_report_draws_them_and_its_table_counts_done_runs_only(study, tmp_path):
    store, _, _, before = study
    ctx = Context(store, reps=200)
    paths = write_study_report(ctx, "micro", tmp_path)
    assert all(p.stat().st_size > 0 for p in paths)
    md = (tmp_path / "final_returns.md").read_text()
    assert "**In progress**: 5 of 9 runs are not done yet" in md and "| augmentation=none | 2 / 3 | 5,000 / 6,000 (83%) |" in md
    table, old = pd.read_csv(tmp_path / "final_returns.csv"), pd.read_csv(before / "final_returns.csv")
    assert old.unfinished.tolist() == [0, 0]
    assert table[["cell", "runs", "unfinished"]].values.tolist() == [["augmentation=none", 2, 1],
                                                                      ["augmentation=pad_crop", 2, 1], [PAD8, 0, 3]]
    numbers = ["runs", "frame", "mean_return", "std_return", "iqm_norm", "ci95_low_norm", "ci95_high_norm"]
    pd.testing.assert_frame_equal(table.iloc[:2][numbers], old[numbers], check_dtype=False)  # no number changed
    assert table.iloc[2][numbers[1:]].isna().all()
    assert final_table(ctx, study_data.load(store, "micro")).runs.sum() == 4


def test_artifact_curves_are_marked_in_progress_and_count_done_runs_only(study, tmp_path):
    store, *_ = study
    ctx = Context(store, reps=200, study_override="micro")
    motivation = load_all()["Motivation"]  # w/o DA and PadCrop curves: both cells have unfinished runs
    outcomes, extra = build(ctx, [motivation], str(tmp_path), index=True, code_version="test")
    (o,) = outcomes
    assert o.in_progress and o.has_data and IN_PROGRESS not in o.run_ids
    assert o.runs == 4 and o.run_ids == frozenset(study_data.load(store, "micro").counted.run_id)
    index = (tmp_path / "index.md").read_text()
    assert "## Progress of the unfinished studies (1)" in index and "### micro" in index
    assert "| augmentation=none | 2 / 3 | 5,000 / 6,000 (83%) |" in index
    assert "| augmentation=pad_crop | 2 / 3 | 4,000 / 6,000 (66%) |" in index and "| simulated, in progress |" in index
    assert f"| {PAD8} | 0 / 3 | 1,000 / 6,000 (16%) |" in index
    page = (tmp_path / "index.html").read_text()
    assert "id='progress'" in page and "<td>5,000 / 6,000 (83%)</td>" in page and "badge progress" in page


def test_a_finished_study_is_drawn_as_before(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'done.db'}", migrate=True)
    (tmp_path / "micro.yaml").write_text(MICRO)
    simulate_grids([tmp_path / "micro.yaml"], store.url, tmp_path / "runs", seeds=1, evaluations=3)
    data = study_data.load(store, "micro")
    curves = curves_by(data, ["cell"])
    assert data.partial.empty and (curves.unfinished == 0).all() and (curves.reached == curves.drawn).all()
    assert np.isfinite(curves["mean"]).all()
    index = build(Context(store, reps=50, study_override="micro"), [load_all()["Motivation"]], str(tmp_path / "r"),
                  index=True, code_version="test")[0][0]
    assert not index.in_progress and "Progress of the unfinished studies (0)" in (tmp_path / "r" / "index.md").read_text()
    store.close()
