"""The per-study report (study/reports/studies.py): files, numbers, exclusions, byte-identical tables."""

import numpy as np
import pytest

from study.grid import parse_grid
from study.journal import records
from study.read.stats import iqm, iqm_intervals
from study.reports.render import Context
from study.reports.studies import write_study_report
from study.store import Store
from tests.study.attempts import begin
from tests.study.grid.test_grid import MICRO


def write_report(store, study, out, reps=200, protocol="episodes"):
    return write_study_report(Context(store, reps=reps, protocol=protocol), study, out)


@pytest.fixture
def filled(tmp_path):
    """The micro grid with known results: run i returns 100 * (i + 1) + episode at every frame."""
    store = Store(f"sqlite:///{tmp_path / 'r.db'}", migrate=True)
    grid = parse_grid(MICRO, "micro.yaml")
    store.register(grid)
    for i, run in enumerate(grid.runs):
        a = begin(store, run.run_id, host="h", code_version="v")
        written = [records.evaluation(run.run_id, a, frame, [100.0 * (i + 1), 100.0 * (i + 1) + 1], [500, 500])
                   for frame in (0, 1000, 2000)]
        written.append(records.fail(run.run_id, a, error="boom") if i == 3
                       else records.finish(run.run_id, a, frames=2000, wall_seconds=1.0))
        store.ingest([("test", rec) for rec in written])
    yield store, grid
    store.close()


def test_report_files_numbers_and_exclusions(filled, tmp_path):
    store, grid = filled
    paths = write_report(store, "micro", tmp_path / "out", reps=500)
    names = sorted(p.name for p in paths)
    assert names == ["final_returns.csv", "final_returns.md", "learning_curves.pdf", "learning_curves.png"]
    import pandas as pd

    table = pd.read_csv(tmp_path / "out" / "final_returns.csv")
    none, pad = table.iloc[0], table.iloc[1]
    assert none.cell == "augmentation=none" and none.runs == 2 and none.frame == 2000
    assert none.mean_return == pytest.approx(np.mean([100.5, 200.5]))
    assert pad.runs == 1  # its second seed failed and is excluded
    assert pad.iqm_norm == pytest.approx(300.5 / 1000, rel=1e-5)
    md = (tmp_path / "out" / "final_returns.md").read_text()
    assert "Excluded runs" in md and "status failed" in md and grid.runs[3].run_id in md


def test_same_database_same_tables(filled, tmp_path):
    store, _ = filled
    write_report(store, "micro", tmp_path / "a", reps=300)
    write_report(store, "micro", tmp_path / "b", reps=300)
    for name in ("final_returns.csv", "final_returns.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_unknown_study_lists_known_ones(filled, tmp_path):
    store, _ = filled
    with pytest.raises(Exception, match="micro"):
        write_report(store, "nope", tmp_path)


def test_intervals_are_reproducible_and_leave_the_global_rng_alone():
    rng = np.random.default_rng(0)
    scores = {"a": rng.uniform(size=(10, 3)), "b": rng.uniform(size=(10, 3))}
    np.random.seed(123)
    expected_next = np.random.rand()
    np.random.seed(123)
    first = iqm_intervals(scores, reps=500, seed=1)
    assert np.random.rand() == expected_next
    assert iqm_intervals(scores, reps=500, seed=1) == first
    point, low, high = first["a"]
    assert point == pytest.approx(iqm(scores["a"])) and low <= point <= high
