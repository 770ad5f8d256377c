"""Command-line overrides of a grid (`study launch GRID KEY=VALUE...`): checked by the grid's own rules, each
refusal one line naming the override, and recorded with the study so that `study retry` runs as launched."""

from __future__ import annotations

import pytest

from study.grid import load_grid, parse_grid
from study.launch.launcher import registered_settings
from study.store import Store, reading
from tests.conftest import ROOT, one_line_error, study_main
from tests.study.tiny_grids import tiny_grid

MICRO = str(ROOT / "grids" / "micro.yaml")


def test_overrides_set_keys_of_the_grid_and_sections_key_by_key():
    grid = load_grid(MICRO, assignments=["seeds=1", "train_frames=4000", "agent.batch_size=64",
                                         "axes.augmentation=[none]", "launcher.max_parallel=1"])
    assert [r.config.seed for r in grid.runs] == [0] and len(grid.cells) == 1
    config = grid.runs[0].config
    assert (config.train_frames, config.agent.batch_size, config.agent.seed_frames) == (4000, 64, 1000)
    assert grid.launcher.max_parallel == 1 and grid.launcher.executor == "local"  # the rest as the file says
    again = parse_grid(grid.text, grid.path)  # the text a study registers reads back as launched
    assert [r.run_id for r in again.runs] == [r.run_id for r in grid.runs] and again.launcher == grid.launcher


def test_a_dry_run_with_overrides_shows_them_and_the_plan_they_give(monkeypatch, capsys, tmp_path):
    code, out = study_main(monkeypatch, capsys, "launch", MICRO, "seeds=1", "train_frames=4000",
                           "agent.batch_size=64", "--dry-run", "--db", f"sqlite:///{tmp_path / 'd.db'}")
    assert code == 0, out
    flat = " ".join(out.split())  # the plan's title holds the grid's path: a long checkout's folds it over lines
    assert "with seeds=1 train_frames=4000 agent.batch_size=64" in flat
    assert "2 cells x 1 tasks x 1 seeds = 2 runs, 8,000 frames" in flat and not (tmp_path / "d.db").exists()


@pytest.mark.parametrize(("assignment", "fragments"), [
    ("train_frames=400", ["'train_frames=400'", "train_frames: 400 is at or below agent.seed_frames 1,000"]),
    ("agent.batch_size=abc", ["'agent.batch_size=abc'", "must be int"]),
    ("agent.batch_sise=64", ["'agent.batch_sise=64'", "unknown key 'batch_sise'", "valid: batch_size"]),
    ("sedes=1", ["'sedes=1'", "unknown key 'sedes'", "valid: adaptive, agent, augmentation"]),
    ("seeds", ["'seeds'", "an override is KEY=VALUE"]),
    ("eval.episodes=[1", ["'eval.episodes=[1'", "not a YAML value"]),
    ("axes.augmentation=[none, padcrop]", ["unknown augmentation 'padcrop'", "valid: "]),
])
def test_a_bad_override_is_one_line_naming_it(monkeypatch, capsys, assignment, fragments):
    code, out = study_main(monkeypatch, capsys, "launch", MICRO, assignment, "--dry-run")
    line = one_line_error(code, out, "command-line override", *fragments)
    assert "micro.yaml:" not in line  # the override is named, not a line of the file


def test_a_study_keeps_its_overrides_and_retry_runs_with_them(monkeypatch, capsys, tmp_path):
    path = tmp_path / "kept.yaml"
    path.write_text(tiny_grid("kept", launcher="{executor: local, device: cpu}"))
    grid = load_grid(path, assignments=["launcher.executor=simulate"])  # what `study launch` registers
    url = f"sqlite:///{tmp_path / 'k.db'}"
    store = Store(url, migrate=True)
    store.register(grid)
    store.mark([r.run_id for r in grid.runs], "failed", error="as if its first launch had failed")
    assert store.study_grid("kept")[1].startswith('#! overrides: ["launcher.executor=simulate"]\n')
    assert registered_settings(store, "kept").executor == "simulate"
    monkeypatch.chdir(tmp_path)
    code, out = study_main(monkeypatch, capsys, "retry", "--db", url, "--no-progress")
    assert code == 0 and "simulated 1 runs" in out and "retried 1: 1 done" in out, out  # not trained locally
    assert reading.runs(store, "kept").status.tolist() == ["done"]
