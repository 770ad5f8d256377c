"""Paths are resolved before anything is written: a run folder that is a link out of the run root is refused
at launch in one line, before any file is made (its journal, checkpoints and job files would land outside,
where sync never looks), and sync names the link instead of counting no journals without a word."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from study.errors import LaunchError
from study.grid import parse_grid
from study.grid.launcher_settings import LauncherSettings
from study.launch.launcher import launch
from study.store import Store
from tests.study.tiny_grids import tiny_grid

GRID = tiny_grid("links", seeds="[1, 2]")


def test_a_run_folder_linked_out_of_the_run_root_is_refused_before_anything_is_written(tmp_path):
    grid = parse_grid(GRID, "links.yaml")
    linked = grid.runs[0].run_id
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (tmp_path / "runs" / "links").mkdir(parents=True)
    (tmp_path / "runs" / "links" / linked).symlink_to(outside)
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    with pytest.raises(LaunchError, match=rf"run {linked}: its folder .* is a link to {outside} \(1 such runs\)"):
        launch(grid, url, LauncherSettings(executor="simulate"), run_root=tmp_path / "runs",
               console=Console(file=io.StringIO()), progress=False)
    assert list(outside.iterdir()) == []  # nothing written through the link
    store = Store(url)
    states = store.run_states([r.run_id for r in grid.runs])
    assert {s["status"] for s in states.values()} == {"pending"} and not any(s["claimed"] for s in states.values())
    counts = store.sync(tmp_path / "runs")
    assert len(counts.set_aside) == 1 and counts.set_aside[0].startswith(str(tmp_path / "runs" / "links" / linked))
    assert f"a link to {outside}" in counts.set_aside[0]
