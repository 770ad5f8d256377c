"""grids/fidelity.yaml and its verdict: the grid is DrQ-v2 as published under the paper's protocol, the tiny
overrides of the GPU proof derive from it, and `study report study fidelity` draws our curve against the
imported published one and says whether ours is within the band at 60k frames (real SQLite, real CLI)."""

from __future__ import annotations

import csv
import importlib.util
import subprocess

import pandas as pd
import pytest

from study.grid import load_grid
from study.reports.artifacts import fidelity
from tests.conftest import ROOT, study_cmd

GRID = ROOT / "grids" / "fidelity.yaml"
CURVE = ROOT.parent / "shared" / "reference" / "drqv2-curves" / "dmc_cartpole_balance.csv"


def proof_module():
    spec = importlib.util.spec_from_file_location("gpu_proof", ROOT / "docker" / "gpu_proof.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_grid_is_drqv2_as_published_under_the_papers_protocol():
    g = load_grid(GRID)
    assert (g.name, len(g.cells), g.tasks, g.seeds, len(g.runs)) == ("fidelity", 1, ("cartpole_balance",), (0, 1, 2), 3)
    for r in g.runs:
        c = r.config
        assert c.train_frames == fidelity.VERDICT_FRAME == 60_000 and c.task == fidelity.TASK
        assert (c.eval_every_frames, c.eval_episodes) == (10_000, 10)  # profiles/dmc_defaults.yaml
        assert c.eval_frames() == [0, 10_000, 20_000, 30_000, 40_000, 50_000, 60_000]
        assert c.augmentation["name"] == "pad_crop" and c.augmentation["pad"] == 4
        assert (c.agent.batch_size, c.agent.seed_frames, c.agent.lr) == (256, 4000, 1e-4)  # table:DMC
    assert (g.launcher.executor, g.launcher.runs_per_job, g.launcher.max_parallel) == ("local", 3, 1)


def test_tiny_is_the_fidelity_grid_with_a_few_overrides():
    proof = proof_module()
    full, tiny = load_grid(GRID), proof.fidelity_grid(tiny=True)
    assert tiny.name == full.name and len(tiny.runs) == 1 and tiny.runs[0].config.train_frames < fidelity.VERDICT_FRAME
    a, b = full.runs[0].config.to_dict(), tiny.runs[0].config.to_dict()
    changed = {k for k in a if a[k] != b[k]} | {f"{part}.{k}" for part in ("agent", "env") for k in a[part]
                                                 if a[part][k] != b[part][k]}
    assert changed == {"agent", "env", "train_frames", "eval_every_frames", "eval_episodes", "agent.seed_frames",
                       "agent.num_expl_steps", "agent.batch_size", "env.action_repeat", "env.image_size"}


def _verdict(mean: float, budget: int = 60_000) -> str:
    table = pd.DataFrame({"frame": [60_000], "runs": [3], "mean": [mean], "ci95_low": [mean - 5],
                          "ci95_high": [mean + 5], "published_runs": [10], "published_mean": [985.0],
                          "published_std": [10.0], "band_low": [975.0], "band_high": [995.0]})
    table["verdict"] = [fidelity._row_verdict(r, budget < 60_000) for r in table.itertuples()]
    return fidelity._verdict(table, budget, 3, budget < 60_000)


def test_the_verdict_passes_inside_the_band_only_and_a_tiny_run_is_no_test():
    assert "PASS: within the published band" in _verdict(980.0)
    assert "FAIL: below" in _verdict(960.0) and "FAIL: above" in _verdict(999.0)
    assert fidelity.TINY in _verdict(980.0, budget=1040)


@pytest.mark.skipif(not CURVE.exists(), reason=f"DrQ-v2's published curve is not at {CURVE}")
def test_report_of_a_simulated_fidelity_study_draws_both_curves_and_says_the_verdict(tmp_path, subprocess_env):
    db = f"sqlite:///{tmp_path / 'f.db'}"

    def study(*args):
        out = subprocess.run(study_cmd(*args), env=subprocess_env, capture_output=True, text=True, cwd=tmp_path,
                             timeout=600)
        assert out.returncode == 0, out.stdout + out.stderr
        return out.stdout

    study("launch", str(GRID), "--db", db, "--executor", "simulate", "--no-progress", "--run-root", "runs")
    out = study("report", "study", "fidelity", "--db", db, "--out", "rep", "--reps", "200")
    assert "no finished run of ours" not in out and "no published point at 60,000" in out  # not imported yet
    study("import", "drqv2-curves", str(CURVE), "--db", db)
    out = study("report", "study", "fidelity", "--db", db, "--out", "rep", "--reps", "200")
    verdict = next(line for line in out.splitlines() if line.startswith("fidelity verdict"))
    # the simulator plants returns far below DrQ-v2's on this task: a fidelity run would fail
    assert "3 counted runs" in verdict and "FAIL: below the published band at 60,000 frames" in verdict
    assert "published 985 ± 10" in verdict
    rows = list(csv.DictReader((tmp_path / "rep" / "fidelity.csv").read_text().splitlines()))
    frames = [int(r["frame"]) for r in rows]
    assert frames == list(range(0, 60_001, 10_000))  # ours every 10k; published every 20k among them
    assert [r["published_mean"] != "" for r in rows] == [f % 20_000 == 0 for f in frames]
    assert rows[-1]["verdict"] == "below band" and rows[1]["verdict"] == "no published point"
    assert (tmp_path / "rep" / "fidelity.png").read_bytes()[:4] == b"\x89PNG"
    assert verdict in (tmp_path / "rep" / "fidelity.md").read_text()
