"""A run two studies need is trained once: the paper's motivation grid after its dmc grids (dmc and the opt-in
dmc_without_da), at
micro scale (one task, one seed, a 200-frame budget, real runs), trains nothing new, and every reader of
either study (reports, notebook API, status, export) sees the shared runs under its own cells."""

from __future__ import annotations

import io
from pathlib import Path

from click.testing import CliRunner
from rich.console import Console

import study.launch.launcher  # noqa: F401  (submitit binds its log handlers at import: before CliRunner swaps streams)
from study import cli, results
from study.commands.plan import print_plan
from study.grid import load_grid
from study.launch.launcher import launch
from study.store import Store, reading
from tests.conftest import ROOT

MICRO_SCALE = {"tasks": ["walker_run"], "seeds": 1, "train_frames": 200, "eval": {"every_frames": 200, "episodes": 1},
               "env": {"image_size": 32, "action_repeat": 10}, "agent": {"seed_frames": 100},
               "launcher": {"executor": "debug", "device": "cpu"},
               "per_task": None}  # dmc's per-task cycling intervals name tasks this scale leaves out


def micro(name: str):
    return load_grid(ROOT / "grids" / f"{name}.yaml", MICRO_SCALE)


def test_motivation_after_dmc_trains_nothing_new(tmp_path):
    url, root = f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path / "runs"
    dmc, baseline, motivation = micro("dmc"), micro("dmc_without_da"), micro("motivation")
    shared = {r.run_id for r in motivation.runs}
    assert len(dmc.runs) == 3 and len(baseline.runs) == 1 and len(shared) == 2
    assert shared <= {r.run_id for r in dmc.runs + baseline.runs}

    cli.register_commands()
    dry = CliRunner().invoke(cli.cli, ["launch", str(ROOT / "grids" / "motivation.yaml"), "--dry-run", "--db", url])
    assert dry.exit_code == 0 and "shared runs: none counted (no results database" in dry.output, dry.output

    first = launch(dmc, url, run_root=root, progress=False)
    assert first.ok and first.done == 3
    assert launch(baseline, url, run_root=root, progress=False).done == 1
    store = Store(url)
    before = reading.runs(store, "dmc")

    second = launch(motivation, url, run_root=root, progress=False)
    assert second.ok and second.launched == 0 and second.already_done == 2
    assert store.row_counts()["runs"] == 4 and not (root / "motivation").exists()  # nothing trained or written
    assert reading.runs(store, "dmc").drop(columns="study").equals(before.drop(columns="study"))

    mine = reading.runs(store, "motivation")
    assert set(mine.run_id) == shared and (mine.status == "done").all()
    assert sorted(mine.cell) == ["augmentation=none", "augmentation=pad_crop"]
    states = store.run_states(sorted(shared))
    homes = {Path(s["run_dir"]).parent.name for s in states.values()}  # where each was trained first
    assert homes == {"dmc", "dmc_without_da"}

    # every reader, per study: status counts, the notebook API, episodes, the export
    counts = reading.status_counts(store, "motivation")
    assert counts.runs.sum() == 2 and set(counts.status) == {"done"}
    assert len(results.runs(url, study="motivation")) == 2 and len(results.runs(url, study="dmc")) == 3
    eps = results.episodes(url, study="motivation")
    assert set(eps.run_id) == shared and set(eps.study) == {"motivation"}
    assert len(results.episodes(url, study="dmc")) == 3 * 2  # frames 0 and 200, one episode each

    status = CliRunner().invoke(cli.cli, ["status", "--db", url, "--run-root", str(root)])
    assert status.exit_code == 0 and "motivation" in status.output and "dmc" in status.output, status.output

    # both studies' reports read the shared runs: the Motivation figure (study motivation) and dmc's own
    out = tmp_path / "reports"
    rep = CliRunner().invoke(cli.cli, ["report", "paper", "--db", url, "--figure", "Motivation", "--out", str(out),
                                       "--reps", "100", "--run-root", str(root)])
    assert rep.exit_code == 0 and "Motivation [motivation]: ok, 2 runs, 1 seeds" in rep.output, rep.output
    per_study = CliRunner().invoke(cli.cli, ["report", "study", "motivation", "--db", url, "--out",
                                             str(tmp_path / "motivation"), "--reps", "100", "--run-root", str(root)])
    assert per_study.exit_code == 0, per_study.output
    table = (tmp_path / "motivation" / "final_returns.md").read_text()
    assert "augmentation=none" in table and "augmentation=pad_crop" in table

    exported = tmp_path / "motivation.jsonl"
    assert CliRunner().invoke(cli.cli, ["db", "export", "--study", "motivation", "--out", str(exported),
                                       "--db", url]).exit_code == 0
    fresh = f"sqlite:///{tmp_path / 'fresh.sqlite'}"
    loaded = CliRunner().invoke(cli.cli, ["db", "load", str(exported), "--db", fresh])
    assert loaded.exit_code == 0, loaded.output
    assert set(reading.runs(Store(fresh), "motivation").run_id) == shared

    # the dry run of the (micro-scale) motivation grid says what it shares and saves
    console = Console(file=io.StringIO(), width=200)
    print_plan(motivation, 1.0, console, url)
    said = console.file.getvalue()
    assert "shared runs: 2 of 2 are already registered by other studies" in said, said
    assert "dmc 1" in said and "dmc_without_da 1" in said, said
    assert f"saving ~{400 / 3600:,.1f} GPU-hours" in said
