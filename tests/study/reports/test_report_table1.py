"""Table 1 (DM Control Results) computed from runs whose results equal the paper's numbers reproduces them."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from click.testing import CliRunner

from agent.config import RunConfig
from study.cli import cli, register_commands
from study.grid import Cell, Grid, LauncherSettings, RunSpec, run_id
from study.journal import records
from study.reports.paper import paper_csv
from study.store import Store
from tests.study.attempts import begin

METHODS = {"DrQ-V2": {"name": "pad_crop", "pad": 4}, "Rand PR": {"name": "rand_pr", "strength": [0, 16]},
           "CycAug": {"name": "cycling", "ops": ["pad_crop", "rand_pr"], "interval_steps": 100_000}}
SEEDS = 10
FRAMES = 1_500_000


def z(seed: int) -> float:
    """Ten values with mean 0 and sample std 1: +-sqrt(0.9) alternating."""
    return (1 if seed % 2 else -1) * math.sqrt(0.9)


def test_table1_from_paper_valued_runs_reproduces_the_paper(tmp_path):
    paper = paper_csv("table1_dmc.csv")
    paper = paper[paper.method.isin(METHODS)]
    tasks = {t: t.lower().replace(" ", "_") for t in paper.task.unique()}
    cells = [Cell(key=f"k{i}", label=f"augmentation={spec['name']}", params={"augmentation": spec})
             for i, spec in enumerate(METHODS.values())]
    runs, values = [], {}
    for cell, method in zip(cells, METHODS, strict=True):
        for title, task in tasks.items():
            row = paper[(paper.task == title) & (paper.method == method)].iloc[0]
            for seed in range(SEEDS):
                config = RunConfig(task=task, seed=seed, augmentation=cell.params["augmentation"], train_frames=FRAMES)
                spec = RunSpec(run_id=run_id(config), cell_key=cell.key, config=config)
                runs.append(spec)
                values[spec.run_id] = row["mean"] + row["std"] * z(seed)
    grid = Grid(name="t1", path="inline", text="", description="", tasks=tuple(tasks.values()),
                seeds=tuple(range(SEEDS)), cells=tuple(cells), runs=tuple(runs), launcher=LauncherSettings())
    url = f"sqlite:///{tmp_path / 't1.db'}"
    store = Store(url, migrate=True)
    store.register(grid)
    for spec in runs:
        attempt = begin(store, spec.run_id, host="t", code_version="t")
        store.ingest([("test", records.evaluation(spec.run_id, attempt, FRAMES, [values[spec.run_id]] * 10,
                                                  [500] * 10)),
                      ("test", records.finish(spec.run_id, attempt, frames=FRAMES, wall_seconds=1.0))])

    register_commands()
    result = CliRunner().invoke(cli, ["report", "paper", "--table", "DM Control Results", "--study", "t1", "--db", url,
                                      "--out", str(tmp_path / "out"), "--jobs", "1"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    table = pd.read_csv(tmp_path / "out" / "dm_control_results.csv")
    ours = table[(table.source == "ours") & (table.task != "Average score")].set_index(["task", "method"])
    want = paper.set_index(["task", "method"])
    assert len(ours) == len(want) == 36
    pd.testing.assert_series_equal(ours["mean"].sort_index(), want["mean"].sort_index().astype(float),
                                   check_exact=False, rtol=1e-5)
    pd.testing.assert_series_equal(ours["std"].sort_index(), want["std"].sort_index().astype(float),
                                   check_exact=False, rtol=1e-5, atol=1e-6)
    assert set(ours.runs) == {SEEDS}
    md = (tmp_path / "out" / "dm_control_results.md").read_text()
    for r in paper.itertuples():
        assert f"| {r.mean} ± {r.std} |" in md or f"| **{r.mean} ± {r.std}** |" in md
    # every column of ours has 10 runs per task: said once, in its header, not in every cell
    assert "(n=" not in md.split("\n| Tasks |")[1].split("\n", 2)[2] and "CycAug (ours, n=10, 1.5M frames)" in md
    assert "| w/o DA (ours" not in md  # the opt-in column only where its runs are (grids/dmc_without_da.yaml)
    average = table[(table.task == "Average score") & (table.source == "ours")].set_index("method")["mean"]
    for method in METHODS:
        assert average[method] == pytest.approx(paper[paper.method == method]["mean"].mean(), rel=1e-5)
    # Best of the row in bold, the paper's methods and ours each on their own: CycAug on Finger Turn Hard in both.
    row = next(line for line in md.splitlines() if line.startswith("| Finger Turn Hard |"))
    assert row.count("**829 ± 217**") == 2 and row.count("**") == 4, row
    tex = (tmp_path / "out" / "dm_control_results.tex").read_text()
    assert r"\label{DM Control Results}" in tex and r"\textbf{829 $\pm$ 217}" in tex
