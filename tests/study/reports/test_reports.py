"""``study report`` (study/reports/): every artifact on a micro-grid database, --finding selection, byte-identical tables,
the rule of what counts, and the default per-study report (study/reports/studies.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under, not a CliRunner's
from agent.augment.vocabulary import cell_attributes
from study.cli import cli, register_commands
from study.grid import parse_grid
from study.journal import records
from study.read import study_data
from study.reports.catalogue import load_all
from study.store import Store
from tests.study.attempts import begin

MICRO = """
study: {name}
tasks: [cartpole_balance]
seeds: 3
train_frames: 2000
eval: {{every_frames: 1000, episodes: 2}}
agent: {{seed_frames: 1000, num_expl_steps: 500, batch_size: 32}}
axes:
  augmentation:
    - none
    - {{name: pad_crop, pad: 4}}
"""
PNG = b"\x89PNG\r\n\x1a\n"


def fill(store: Store, grid, returns=lambda run, frame: 100.0 + frame / 10 + run.config.seed, skip=(),
         episodes=lambda run, frame: 2) -> None:
    """Run every run of ``grid`` through the store as a job would: start, evaluate at 0/1000/2000 (``episodes``
    episodes, returning ``returns`` and 2 more), finish."""
    for run in grid.runs:
        if run.config.seed in skip:
            continue
        attempt = begin(store, run.run_id)
        written = []
        for frame in range(0, run.config.train_frames + 1, run.config.eval_every_frames):
            value, n = returns(run, frame), episodes(run, frame)
            written.append(records.evaluation(run.run_id, attempt, frame, [value, value + 2][:n], [500] * n))
        written.append(records.finish(run.run_id, attempt, frames=run.config.train_frames, wall_seconds=1.0))
        store.ingest([("test", rec) for rec in written])


@pytest.fixture(scope="module")
def micro_db(tmp_path_factory) -> str:
    """The micro grid with one failed run, one run short of its budget and one pending run."""
    url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'micro.db'}"
    store = Store(url, migrate=True)
    grid = parse_grid(MICRO.format(name="micro"), "micro.yaml")
    store.register(grid)
    fill(store, grid, skip=(2,))
    by_seed = {(r.config.augmentation["name"], r.config.seed): r for r in grid.runs}
    failed, short = by_seed[("none", 2)], by_seed[("pad_crop", 2)]
    attempt = begin(store, failed.run_id)
    store.ingest([("test", records.fail(failed.run_id, attempt, error="boom"))])
    attempt = begin(store, short.run_id)
    store.ingest([("test", records.evaluation(short.run_id, attempt, 1000, [5.0, 6.0], [500, 500])),
                  ("test", records.finish(short.run_id, attempt, frames=1000, wall_seconds=1.0))])
    # a registered study with no run done (seed 7: runs of its own, not micro's, which it would share)
    store.register(parse_grid(MICRO.format(name="motivation").replace("seeds: 3", "seeds: [7]"), "motivation.yaml"))
    store.close()
    return url


@pytest.fixture(scope="module")
def runner():
    register_commands()
    return CliRunner()


def invoke(runner, *args):
    result = runner.invoke(cli, ["report", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


def expected_files(arts) -> set[str]:
    exts = {"figure": ("png", "pdf"), "table": ("csv", "md", "tex")}
    return {f"{a.stem}.{e}" for a in arts for e in exts[a.kind]}


def test_all_leads_with_the_users_own_study_and_lists_artifacts_without_runs_in_one_line(micro_db, runner, tmp_path):
    """On a database of a user's own grid (micro) and a paper study with no run started (motivation), ``--all``
    reports micro first (its curves and table), draws the illustrations, and names every other artifact in one
    line instead of drawing "no runs yet"."""
    out = invoke(runner, "paper", "--db", micro_db, "--out", str(tmp_path), "--reps", "200", "--jobs", "2").output
    a = tmp_path
    drawn = [x for x in load_all().values() if x.study is None]
    names = {p.name for p in a.iterdir()}
    assert names == expected_files(drawn) | {"index.md", "index.html", "micro"}
    assert {p.name for p in (a / "micro").iterdir()} == {"learning_curves.png", "learning_curves.pdf",
                                                          "final_returns.csv", "final_returns.md"}
    assert all(p.read_bytes().startswith(PNG) for p in a.rglob("*.png"))
    empty = [x for x in load_all().values() if x.study]
    assert out.splitlines()[0] == f"your study micro: {a / 'micro' / 'learning_curves.png'} " \
        f"{a / 'micro' / 'learning_curves.pdf'} {a / 'micro' / 'final_returns.csv'} {a / 'micro' / 'final_returns.md'}"
    assert f"no runs yet, not drawn ({len(empty)}): DM Control Results [dmc]; " in out and "; Motivation [motivation];" in out
    index = (a / "index.md").read_text()
    assert index.index("## Your studies (1)") < index.index("## Artifacts")
    assert "- micro: [learning_curves.png](micro/learning_curves.png)" in index
    assert f"No runs yet, not drawn ({len(empty)}): " in index and "Motivation (`motivation`)" in index
    assert micro_db in index and "What counts" in index
    assert "| micro | 5 | 1 | 0 |" in index  # done, failed, pending runs of a study no paper artifact uses
    page = (a / "index.html").read_text()
    assert page.index("id='study-micro'") < page.index("<nav>") and "<img src='micro/learning_curves.png'" in page
    assert f"No runs yet, not drawn ({len(empty)}): " in page


def test_study_override_draws_micro_runs_into_an_artifact(micro_db, runner, tmp_path):
    invoke(runner, "paper", "--figure", "Motivation", "--study", "micro", "--db", micro_db, "--out", str(tmp_path), "--jobs", "1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motivation.pdf", "motivation.png"]
    out = invoke(runner, "paper", "--table", "table:DMC", "--study", "micro", "--db", micro_db, "--out", str(tmp_path),
                 "--jobs", "1").output
    assert "table:DMC [micro]: ok, 4 runs, 2 seeds" in out
    assert "excluded 1 run(s) of micro: status failed" in out
    assert "excluded 1 run(s) of micro: incomplete: no evaluation at its budget (last at 1000 of 2000 frames)" in out
    md = (tmp_path / "table_dmc.md").read_text()
    assert "| Mini-batch size | agent.batch_size | 32 | 256 |" in md  # from runs.config, not retyped


def test_finding_3_writes_the_spatial_figures_and_nothing_else(micro_db, runner, tmp_path):
    invoke(runner, "paper", "--finding", "3", "--db", micro_db, "--out", str(tmp_path), "--reps", "100", "--jobs", "1")
    stems = ["spatial_diversity", "fig_spatial_cup", "fig_spatial_finger", "fig_spatial_cheetah"]
    assert {p.name for p in tmp_path.iterdir()} == {f"{s}.{e}" for s in stems for e in ("png", "pdf")}


def test_default_out_is_reports_per_study(micro_db, runner, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    invoke(runner, "paper", "--figure", "spatial diversity", "--db", micro_db, "--jobs", "1")
    assert (tmp_path / "reports" / "spatial" / "spatial_diversity.png").exists()


def test_per_study_report_is_kept(micro_db, runner, tmp_path):
    out = invoke(runner, "study", "micro", "--db", micro_db, "--out", str(tmp_path), "--reps", "100").output
    assert {p.name for p in tmp_path.iterdir()} >= {"learning_curves.png", "final_returns.csv"}
    assert "final_returns.md" in out


def test_list_says_what_each_artifact_needs_and_has(micro_db, runner):
    out = invoke(runner, "list", "--db", micro_db).output
    assert "| Spatial Diversity | figure | 3 | spatial | 0/0 | 0/0 |" in out
    assert "| Motivation | figure |  | motivation | 0/2 | 0/2 |" in out


def test_unknown_names_are_errors_that_list_the_valid_ones(micro_db, runner):
    result = runner.invoke(cli, ["report", "paper", "--figure", "Nope", "--db", micro_db])
    assert result.exit_code != 0
    assert "no figure 'Nope'; valid:" in str(result.exception) and "Spatial Diversity" in str(result.exception)


def test_missing_data_policy(micro_db):
    data = study_data.load(Store(micro_db), "micro")
    reasons = dict(zip(data.excluded.seed.astype(str) + data.excluded.cell, data.excluded.reason, strict=True))
    assert reasons == {"2augmentation=none": "status failed",
                       "2augmentation=pad_crop": "incomplete: no evaluation at its budget (last at 1000 of 2000 frames)"}
    assert len(data.counted) == 4 and set(data.finals.frame) == {2000}
    assert data.missing_cells() == []
    # A run on a task where the others have fewer runs is kept: the matrix is NaN-padded, no seed dropped.
    finals = data.finals._append(data.finals.iloc[:2].assign(task="other", seed=99, run_id="x"))
    m = study_data.matrix(finals, "runs")
    assert m.shape == (4, 2) and np.isfinite(m).sum() == 5  # cartpole_balance: 4 runs; other: 1
    for protocol in ("runs", "episodes"):  # a cell with no counted run: an empty matrix, not an error
        assert study_data.matrix(data.finals.iloc[:0], protocol).shape == (0, 0)


def test_a_done_run_with_fewer_final_episodes_than_its_config_asked_for_does_not_count(tmp_path):
    """A run that finished but whose last evaluation, at its budget, holds one of the two episodes its config asks
    for is excluded as incomplete: its score would be a mean over fewer episodes than its cell's other runs."""
    store = Store(f"sqlite:///{tmp_path / 'short.db'}", migrate=True)
    grid = parse_grid(MICRO.format(name="short").replace("seeds: 3", "seeds: 2"), "short.yaml")
    store.register(grid)
    fill(store, grid, episodes=lambda run, frame: 1 if frame == 2000 and run.config.seed == 1 else 2)
    data = study_data.load(store, "short")
    assert set(data.excluded.reason) == {"incomplete: 1 of 2 final evaluation episodes"}
    assert set(data.excluded.seed) == {1} and set(data.counted.seed) == {0} and len(data.counted) == 2
    assert set(data.run_scores().episodes) == {2}  # every counted score is a mean of two episodes


def test_a_done_run_without_any_evaluation_does_not_count(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'none.db'}", migrate=True)
    grid = parse_grid(MICRO.format(name="none").replace("seeds: 3", "seeds: 2"), "none.yaml")
    store.register(grid)
    fill(store, grid, skip=(1,))
    for run in (r for r in grid.runs if r.config.seed == 1):  # finished, but no evaluation ever landed
        store.ingest([("test", records.finish(run.run_id, begin(store, run.run_id), frames=2000, wall_seconds=1.0))])
    data = study_data.load(store, "none")
    assert set(data.excluded.reason) == {"incomplete: no evaluation"} and set(data.excluded.seed) == {1}
    assert set(data.counted.seed) == {0} and len(data.counted) == 2


def test_a_nan_in_the_final_evaluation_excludes_the_run_and_curves_keep_nan(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'nan.db'}", migrate=True)
    grid = parse_grid(MICRO.format(name="nan").replace("seeds: 3", "seeds: 2"), "nan.yaml")
    store.register(grid)
    nan = float("nan")
    fill(store, grid, returns=lambda run, frame: nan if frame == 1000 or (frame == 2000 and run.config.seed) else 1.0)
    data = study_data.load(store, "nan")
    assert set(data.excluded.reason) == {"incomplete: a non-finite return in its final evaluation"}
    assert set(data.excluded.seed) == {1} and set(data.counted.seed) == {0}
    points = data.curves.set_index("frame").mean_return
    assert points[1000].isna().all() and (points[2000] == 2.0).all()  # a NaN episode makes its point NaN


def test_cell_attributes_read_a_resolved_augmentation_through_the_ops_vocabulary():
    a = cell_attributes({"name": "translate_hd", "strength": [4, 12], "diversity": None})
    assert (a["op"], a["strength"], a["strength_range"], a["diversity"]) == ("translate_hd", 8.0, 8.0, float("inf"))
    f = cell_attributes({"name": "mixing", "ops": ["pad_crop", {"name": "rotate"}]})
    assert (f["scheme"], f["ops"]) == ("mixing", "PC+Ro")
    assert json.dumps(cell_attributes("none")["op"]) == '"none"'
    for spec, strength in (({"name": "rotate", "degrees": 10.0}, 10.0), ({"name": "cutout", "size": [8, 24]}, 16.0),
                           ({"name": "pad_crop", "pad": 4}, 4.0), ({"name": "color_jitter", "strength": 0.3}, 0.3)):
        assert cell_attributes(spec)["strength"] == strength, spec


def test_paper_data_is_packaged():
    from study.reports.paper import PAPER_DATA

    assert {p.name for p in Path(PAPER_DATA).glob("*.csv")} >= {"table1_dmc.csv", "table2_carla.csv",
                                                              "table_fusion_quadruped_run.csv"}


def test_compare_two_cells(micro_db, runner, tmp_path):
    out = invoke(runner, "compare", "micro", "augmentation=pad_crop", "augmentation=none", "--db",
                 micro_db, "--out", str(tmp_path), "--reps", "100").output
    assert "compare_augmentation_pad_crop_vs_augmentation_none.png" in out
    md = (tmp_path / "compare_augmentation_pad_crop_vs_augmentation_none.md").read_text()
    assert "| P(augmentation=pad_crop > augmentation=none) | 4 | 1 | 0.5 |" in md  # --protocol episodes: a row per episode
    bad = runner.invoke(cli, ["report", "compare", "micro", "x", "augmentation=none", "--db", micro_db])
    assert bad.exit_code != 0 and "no cell 'x' in study 'micro'" in str(bad.exception)


def test_aggregate_metrics_of_every_cell(micro_db, runner, tmp_path):
    """``report aggregate``: rliable's four metrics with intervals for every cell, profiles, and improvement over w/o DA;
    the IQM is the value worked out by hand from the scores the fixture wrote."""
    import pandas as pd

    out = invoke(runner, "aggregate", "micro", "--db", micro_db, "--out", str(tmp_path), "--reps",
                 "100").output
    assert "aggregate.png" in out and (tmp_path / "aggregate.pdf").exists()
    table = pd.read_csv(tmp_path / "aggregate.csv")
    cells = set(table.cell)
    assert cells == {"augmentation=none", "augmentation=pad_crop"}
    for cell in cells:
        assert set(table[table.cell == cell].metric) >= {"Median", "IQM", "Mean", "Optimality gap"}
    assert list(table[table.metric.str.startswith("P(")].cell) == ["augmentation=pad_crop"]  # over w/o DA
    # written out: PadCrop's counted runs are seeds 0 and 1 (seed 2 stopped short), whose final episodes return
    # 300, 302 and 301, 303 (fill: 100 + 2000/10 + seed, and 2 more); on the 0-1 scale the IQM of those four
    # episodes (the paper's protocol) is the mean of the middle two, (0.301 + 0.302) / 2
    got = table[(table.cell == "augmentation=pad_crop") & (table.metric == "IQM")].iloc[0]
    assert got.value == pytest.approx(0.3015) and got.low <= got.value <= got.high
    assert np.isfinite(table.value).all()
