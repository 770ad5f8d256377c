"""``study bench report``: it simulates the grids it is given, times the report, and its index lists the artifacts
and the numbers behind each as a ``study report paper`` of the same database does. (A file of its own: the slowest of the report tests, so that
``pytest -n 2 --dist loadfile`` runs it beside tests/study/reports/test_reports.py rather than after it.)"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under, not a CliRunner's
from study.cli import cli, register_commands
from tests.conftest import ROOT
from tests.study.reports.test_reports import invoke


@pytest.fixture(scope="module")
def runner():
    register_commands()
    return CliRunner()


def test_bench_simulates_the_grids_it_is_given_and_reports_as_the_command_does(runner, tmp_path):
    grids = tmp_path / "grids"
    grids.mkdir()
    for name in ("motivation", "hardness_probe"):  # real grids, loaded where they are (no copy)
        (grids / f"{name}.yaml").symlink_to(ROOT / "grids" / f"{name}.yaml")
    (grids / "profiles").symlink_to(ROOT / "grids" / "profiles")
    db = tmp_path / "paper.db"
    bench = runner.invoke(cli, ["bench", "report", "--db", str(db), "--scale", "0.02", "--seeds", "2", "--reps", "100",
                                "--out", str(tmp_path / "a"), "--jobs", "2", "--grids", str(grids), "--rliable", "motivation"],
                          catch_exceptions=False)
    assert bench.exit_code == 0, bench.output
    assert "simulated 2 grids" in bench.output and "(18 runs, 3 cells)" in bench.output
    assert "study report paper:" in bench.output and "CPU time of the report" in bench.output
    assert re.search(r"claim verdicts: [\d.]+ s \(CPU [\d.]+ s\) for \d+ claims", bench.output), bench.output
    assert re.search(r"study report aggregate motivation \(2 cells\): .* rliable's own functions on the same 2 matrices: "
                     r".* s \(CPU .* s\): report aggregate [\d.]+x faster, its statistics [\d.]+x", bench.output), bench.output
    assert (tmp_path / "a" / "aggregate" / "motivation" / "aggregate.csv").exists()
    invoke(runner, "paper", "--db", f"sqlite:///{db}", "--out", str(tmp_path / "b"), "--reps", "100", "--jobs", "1")
    a, b = tmp_path / "a", tmp_path / "b"

    def artifacts(out: Path) -> str:  # the index's table of artifacts drawn, the numbers behind each, and the rest
        text = (out / "index.md").read_text()
        return text[text.index("## Artifacts"):text.index("## What counts")]

    assert artifacts(a) == artifacts(b) and "No runs yet, not drawn (" in artifacts(a)
    index = (b / "index.md").read_text()
    with_data = {line.split(" | ")[0].lstrip("| ") for line in index.splitlines() if "| ok | simulated |" in line}
    assert with_data == {"Motivation", "PadResize", "Hardness and Strength"}
