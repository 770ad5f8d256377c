"""Importing DrQ-v2's published curves (the real files, from ../shared/reference/drqv2-curves)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from study import results
from study.cli import cli, register_commands
from study.errors import ConfigError, JournalConflictError
from study.store import Store
from study.store.importers import drqv2_curves
from tests.conftest import ROOT, one_line_error, study_main

# ../shared beside the repository (as CI clones it); AUGSTUDY_SHARED points elsewhere (e.g. a git worktree).
SHARED = Path(os.environ.get("AUGSTUDY_SHARED") or Path(__file__).resolve().parents[3] / ".." / "shared")
CURVES = SHARED / "reference" / "drqv2-curves"
FILES = sorted(CURVES.glob("dmc_*.csv"))
pytestmark = pytest.mark.skipif(len(FILES) != 24, reason=f"the 24 DrQ-v2 curve CSVs are not in {CURVES} "
                                                         "(CI clones the repository with shared/ beside it)")
TRAINING = ("finger_turn_hard", "hopper_hop", "quadruped_run", "walker_run")  # the paper's training-curve tasks


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    """All 24 published files imported through the command line."""
    url = f"sqlite:///{tmp_path_factory.mktemp('pub') / 'pub.db'}"
    register_commands()
    out = CliRunner().invoke(cli, ["import", "drqv2-curves", *map(str, FILES), "--db", url],
                             catch_exceptions=False).output
    return url, out


def test_import_the_24_published_files(published):
    url, out = published
    csv = pd.concat([pd.read_csv(f, index_col=0) for f in FILES])
    n_runs = len(csv.groupby(["task", "seed"]))
    assert f"drqv2-published: {n_runs} runs" in out and f"{len(csv) + 2 * n_runs} records added" in out

    runs = results.runs(url, study="drqv2-published")
    assert len(runs) == n_runs and set(runs.status) == {"done"} and set(runs.host) == {"imported"}
    assert runs.code_version.str.startswith("imported:dmc_").all() and runs.task.nunique() == 24
    assert len(results.episodes(url, study="drqv2-published")) == len(csv)

    # Every seed counts, on every task (several tasks have 8 or 9 seeds, not 10): none is dropped.
    finals = results.final_returns(url, study="drqv2-published")
    assert len(finals) == n_runs
    api = finals.groupby("task").score.mean()
    last = csv[csv.frame == csv.groupby("task").frame.transform("max")]
    direct = last.groupby("task").episode_reward.mean()
    pd.testing.assert_series_equal(api.sort_index(), direct.sort_index(), check_names=False, rtol=0, atol=1e-9)
    assert api["walker_walk"] == pytest.approx(766.87, abs=0.01)  # all 10 seeds, not the 8 common to every task
    scores = results.final_scores(url, study="drqv2-published")["agent=DrQ-v2"]
    assert scores.shape == (10, 24) and np.isfinite(scores).sum() == n_runs  # NaN-padded, no seed dropped
    assert np.allclose(np.nanmean(scores, axis=0), direct.sort_index().to_numpy() / 1000)


def test_a_copy_without_the_index_column_imports_the_same(published, tmp_path):
    url, _ = published
    plain = tmp_path / FILES[0].name
    lines = FILES[0].read_text().splitlines(keepends=True)
    plain.write_text("".join(line.split(",", 1)[1] for line in lines))  # the same text, without the index column
    assert plain.read_text().startswith("agent,task,seed,frame,episode_reward,hour")
    again = drqv2_curves(Store(url), [plain])
    assert again.inserted == 0 and again.present > 0  # the same records as the file with the index


def test_published_curves_stand_beside_ours_in_dmc_training_and_table_1(published, tmp_path):
    from study.reports.build import build
    from study.reports.catalogue import lookup
    from study.reports.render import Context

    url, _ = published
    ctx = Context(Store(url), reps=100)
    table1, training = lookup("DM Control Results"), lookup("DMC Training")
    (out,) = build(ctx, [table1], str(tmp_path), index=False, code_version="test")[0]
    rows = pd.read_csv(tmp_path / "dm_control_results.csv")
    ref = rows[(rows.source == "published") & (rows.task != "Average score")].set_index("task")
    assert set(ref.method) == {"DrQ-v2"} and len(ref) == 12 and set(ref.frame) == {1_500_000}
    csv = pd.read_csv(CURVES / "dmc_walker_run.csv", index_col=0)
    at = csv[csv.frame == 1_500_000].episode_reward
    assert ref.loc["Walker Run", "mean"] == pytest.approx(at.mean()) and ref.loc["Walker Run", "runs"] == len(at)
    assert "DrQ-v2 (published)" in (tmp_path / "dm_control_results.md").read_text()
    # Drawn from the published study itself, the curves are labelled as what they are.
    ctx = Context(Store(url), reps=100, study_override="drqv2-published")
    (drawn,) = build(ctx, [training], str(tmp_path), index=False, code_version="test")[0]
    assert drawn.has_data and drawn.runs == len(results.runs(url, study="drqv2-published", task=list(TRAINING)))



def test_importing_again_adds_nothing(published):
    url, _ = published
    store = Store(url)
    before = store.row_counts()
    again = drqv2_curves(store, FILES[:3])
    assert again.inserted == 0 and again.present > 0 and store.row_counts() == before


def test_a_disagreeing_file_is_refused(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'pub.db'}", migrate=True)
    drqv2_curves(store, FILES[:1])
    changed = pd.read_csv(FILES[0], index_col=0)
    changed.loc[changed.index[3], "episode_reward"] += 1
    forged = tmp_path / FILES[0].name
    changed.to_csv(forged)
    with pytest.raises(JournalConflictError, match="episode 0 return"):
        drqv2_curves(store, [forged])


def test_a_file_missing_columns_names_them(tmp_path):
    bad = tmp_path / "bad.csv"
    pd.read_csv(FILES[0], index_col=0).drop(columns=["seed"]).to_csv(bad)
    with pytest.raises(ConfigError, match="bad.csv: missing columns seed"):
        drqv2_curves(Store(f"sqlite:///{tmp_path / 'x.db'}", migrate=True), [bad])


@pytest.mark.parametrize(("row", "fragment"), [
    ({"frame": 1.5}, "frame must be an integer in [0, 1,000,000,000]; got 1.5"),
    ({"seed": 1e30}, "seed must be an integer in [0, 2,147,483,647]"),
    ({"agent": None}, "agent must be a name of 1 to 100 characters"),
    ({"episode_reward": "abc"}, "episode_reward must be a number; got 'abc'"),
], ids=["fractional-frame", "huge-seed", "missing-agent", "word-reward"])
def test_a_curve_file_with_a_bad_value_is_refused_naming_its_line(tmp_path, row, fragment):
    """One line for every damaged file: no traceback (ValueError, OverflowError), no row dropped silently."""
    table = pd.read_csv(FILES[0], index_col=0).astype(object)
    for column, value in row.items():
        table.iloc[5, table.columns.get_loc(column)] = value  # the 7th line of the file
    bad = tmp_path / "bad.csv"
    table.to_csv(bad)
    store = Store(f"sqlite:///{tmp_path / 'x.db'}", migrate=True)
    with pytest.raises(ConfigError) as refused:
        drqv2_curves(store, [bad])
    assert str(refused.value).startswith(f"{bad}:7: ") and fragment in str(refused.value), refused.value
    assert store.row_counts()["runs"] == 0


@pytest.mark.parametrize(("text", "fragment"), [
    (None, "missing columns agent, task, seed, frame, episode_reward, hour; a DrQ-v2 curve file is a CSV"),
    ("agent,task,seed,frame,episode_reward,hour\na,b,1,2\na,b,1,2,3,4,5,6\n", "line 3 has 8 fields, the header 6"),
    ("agent,task,seed,frame,episode_reward,hour\na,b,1,2,3,4,5\n", "a row has more fields than the header"),
    (b"\xff\xfe\x00", "not UTF-8"),
], ids=["the-readme", "uneven-rows", "one-field-too-many", "binary"])
def test_a_file_that_is_no_curve_csv_is_one_line(tmp_path, monkeypatch, capsys, text, fragment):
    path = ROOT / "README.md" if text is None else tmp_path / "given.csv"
    if text is not None:
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    code, out = study_main(monkeypatch, capsys, "import", "drqv2-curves", str(path), "--db", str(tmp_path / "x.db"))
    one_line_error(code, out, str(path), fragment)
