"""Reading a study's results as a user does, on the simulated micro study: the notebook API (each typo is an
error naming the valid values, never an empty table; its numbers are the report's) and `study report`'s
terminal (its table, the budget its runs had, an unknown study in one line before anything else)."""

from __future__ import annotations

import pandas as pd
import pytest
from click.testing import CliRunner

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from study import results
from study.cli import cli, register_commands
from study.errors import AugstudyError
from study.read import stats
from tests.conftest import ROOT, one_line_error, study_main

REPS = 200


@pytest.fixture(scope="module")
def micro(tmp_path_factory) -> tuple[str, str]:
    """The micro grid, simulated (seconds), and its per-study report's table: (database URL, run root)."""
    register_commands()
    tmp = tmp_path_factory.mktemp("micro")
    url, run_root = f"sqlite:///{tmp / 'study.db'}", str(tmp / "runs")
    launched = CliRunner().invoke(cli, ["launch", str(ROOT / "grids" / "micro.yaml"), "--executor", "simulate",
                                        "--db", url, "--run-root", run_root, "--no-progress"], catch_exceptions=False)
    assert launched.exit_code == 0, launched.output
    return url, run_root


@pytest.mark.parametrize("typo, valid", [
    ({"study": "mikro"}, "unknown study 'mikro'; valid: micro"),
    ({"task": "cartpole_balanse"}, "unknown task 'cartpole_balanse'; valid: cartpole_balance"),
    ({"augmentation": "padcrop"}, "unknown augmentation 'padcrop'; valid: none, pad_crop"),
    ({"augmentation": ["none", "padcrop"]}, "unknown augmentation 'padcrop'; valid: none, pad_crop"),
    ({"studdy": "micro"}, "unknown keyword 'studdy'; valid: agent, augmentation, "),
    ({"seed": 7}, "unknown seed 7; valid: 0, 1"),
    ({"status": "don"}, "unknown status 'don'; valid: done, failed, pending, preempted, running"),
    ({"params": {"agent.lrr": 1e-4}}, "unknown config key 'agent.lrr'; valid: agent.batch_size, "),
    ({"params": {"agent.lr": 3e-4}}, "unknown agent.lr 0.0003; valid: 0.0001"),
])
@pytest.mark.parametrize("call", ["runs", "curves", "final_scores"])
def test_each_typo_is_an_error_naming_the_valid_values(micro, typo, valid, call):
    with pytest.raises(AugstudyError) as refused:
        getattr(results, call)(micro[0], **typo)
    assert str(refused.value).startswith(valid), str(refused.value)


def test_a_filter_of_a_known_value_with_no_run_now_is_an_empty_table(micro):
    assert results.runs(micro[0], status="failed").empty  # a status the study has none of yet, not a typo
    assert len(results.runs(micro[0], augmentation=["none", "pad_crop"], task="cartpole_balance")) == 4


def test_the_notebook_gives_the_reports_numbers(micro, tmp_path):
    url, run_root = micro
    out = tmp_path / "report"
    reported = CliRunner().invoke(cli, ["report", "study", "micro", "--db", url, "--out", str(out),
                                        "--reps", str(REPS), "--run-root", run_root], catch_exceptions=False)
    assert reported.exit_code == 0, reported.output
    table = pd.read_csv(out / "final_returns.csv").set_index("cell")
    estimates = stats.interval_estimates(results.final_scores(url, study="micro"), reps=REPS, seed=0)
    assert set(estimates) == set(table.index)
    for cell, (iqm, low, high) in estimates.items():
        row = table.loc[cell]
        assert (iqm, low, high) == pytest.approx((row.iqm_norm, row.ci95_low_norm, row.ci95_high_norm), rel=1e-5)
    finals = results.final_returns(url, study="micro").groupby("cell").score.agg(["mean", "std"])
    assert finals["mean"].to_numpy() == pytest.approx(table.mean_return.to_numpy(), rel=1e-5)
    assert finals["std"].to_numpy() == pytest.approx(table.std_return.to_numpy(), rel=1e-5)


def test_report_of_a_study_prints_its_table(micro, tmp_path, monkeypatch, capsys):
    url, run_root = micro
    code, out = study_main(monkeypatch, capsys, "report", "study", "micro", "--db", url, "--out", str(tmp_path),
                           "--reps", str(REPS), "--run-root", run_root)
    assert code == 0, out
    policy = next(line for line in out.splitlines() if line.startswith("what counts: "))
    assert len(policy) < 200
    assert "micro (SIMULATED): final return at each run's frame budget (2k frames)" in out
    table = pd.read_csv(tmp_path / "final_returns.csv")
    for row in table.itertuples():  # every number of the table, as the file has it, on the terminal
        line = next(line for line in out.splitlines() if line.startswith(row.cell + " "))
        assert f"{row.mean_return:.1f} ± {row.std_return:.1f}" in line and f"{row.iqm_norm:.3f} [" in line, line


def test_report_of_an_unknown_study_is_one_line_and_nothing_else(micro, tmp_path, monkeypatch, capsys):
    code, out = study_main(monkeypatch, capsys, "report", "study", "mikro", "--db", micro[0], "--out",
                           str(tmp_path), "--run-root", micro[1])
    one_line_error(code, out, "no study 'mikro'", "studies there: micro")
    assert len(out.strip().splitlines()) == 1 and not any(tmp_path.iterdir())


def test_the_paper_table_names_the_budget_of_the_runs_it_holds(micro, tmp_path, monkeypatch, capsys):
    code, out = study_main(monkeypatch, capsys, "report", "paper", "--db", micro[0], "--table", "DM Control Results",
                           "--study", "micro", "--out", str(tmp_path), "--reps", str(REPS), "--run-root", micro[1])
    assert code == 0, out
    header = next(line for line in (tmp_path / "dm_control_results.md").read_text().splitlines()
                  if line.startswith("| Tasks |"))
    assert "DrQ-V2 (ours, n=2, 2k frames)" in header and "w/o DA (ours, n=2, 2k frames)" in header, header
    assert "DrQ-V2 (paper)" in header  # the paper's columns are its 1.5M frames, as its note says
