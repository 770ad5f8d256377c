"""Importing DrQ-v2's published curves (the real files, from ../shared/reference/drqv2-curves)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from study import results
from study.cli import _register, cli
from study.errors import ConfigError, JournalConflictError
from study.importers import drqv2_curves
from study.store import Store

# ../shared beside the repository (as CI clones it); AUGSTUDY_SHARED points elsewhere (e.g. a git worktree).
SHARED = Path(os.environ.get("AUGSTUDY_SHARED") or Path(__file__).resolve().parents[2] / ".." / "shared")
CURVES = SHARED / "reference" / "drqv2-curves"
FILES = sorted(CURVES.glob("dmc_*.csv"))
pytestmark = pytest.mark.skipif(len(FILES) != 4, reason=f"the four DrQ-v2 curve CSVs are not in {CURVES} "
                                                        "(CI clones the repository with shared/ beside it)")


def test_import_the_four_published_files(tmp_path):
    url = f"sqlite:///{tmp_path / 'pub.db'}"
    _register()
    out = CliRunner().invoke(cli, ["import", "drqv2-curves", *map(str, FILES), "--db", url],
                             catch_exceptions=False).output
    csv = pd.concat([pd.read_csv(f, index_col=0) for f in FILES])
    n_runs = len(csv.groupby(["task", "seed"]))
    assert f"drqv2-published: {n_runs} runs" in out and f"{len(csv) + 2 * n_runs} records added" in out

    runs = results.runs(url, study="drqv2-published")
    assert len(runs) == n_runs == 40 and set(runs.status) == {"done"} and set(runs.host) == {"imported"}
    assert runs.code_version.str.startswith("imported:dmc_").all()
    assert len(results.episodes(url, study="drqv2-published")) == len(csv) == 4010

    finals = results.final_returns(url, study="drqv2-published")
    api = finals.groupby("task").score.mean()
    last = csv[csv.frame == csv.groupby("task").frame.transform("max")]
    direct = last.groupby("task").episode_reward.mean()
    pd.testing.assert_series_equal(api.sort_index(), direct.sort_index(), check_names=False, rtol=0, atol=1e-9)
    scores = results.final_scores(url, study="drqv2-published")
    assert list(scores) == ["agent=DrQ-v2"] and scores["agent=DrQ-v2"].shape == (10, 4)
    assert np.allclose(scores["agent=DrQ-v2"].mean(axis=0), direct.sort_index().to_numpy() / 1000)

    store = Store(url)
    before = store.row_counts()
    again = drqv2_curves(store, FILES)
    assert again.inserted == 0 and again.present == len(csv) + 2 * n_runs
    assert store.row_counts() == before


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
