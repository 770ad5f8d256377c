"""A dress rehearsal: every grid of a set registered and run on the simulate executor (:mod:`study.job.simulate`:
planted, seeded results, no training), probes included, at a chosen number of seeds and evaluations per run:
what ``study bench report`` and tests/study/test_rehearsal.py draw every artifact from."""

from __future__ import annotations

import os
from typing import Any

from rich.console import Console

from study.grid import load_grid
from study.job import simulate
from study.launch.launcher import launch
from study.launch.probe import probe_grid


def rehearsal_overrides(path, seeds: int | None = None, evaluations: int | None = None) -> dict[str, Any]:
    """Grid overrides for a rehearsal: ``seeds`` seeds, and about ``evaluations`` evaluations per run (the
    grid's own schedule where it has fewer)."""
    out: dict[str, Any] = {} if seeds is None else {"seeds": seeds}
    if evaluations:
        config = load_grid(path, out).runs[0].config
        every = max(config.eval_every_frames, config.final_frame // evaluations)
        out["eval"] = {"every_frames": -(-every // 1000) * 1000}
    return out


def simulate_grids(paths, db_url: str, run_root, *, seeds: int | None = None, evaluations: int | None = None,
                   console=None, plant: str | None = None) -> list:
    """Register and simulate every grid of ``paths`` (probes included, for grids with a ``probe:``) into
    ``db_url``, as ``study launch GRID --executor simulate`` and ``study probe GRID --executor simulate``
    do, optionally at ``seeds`` seeds and about ``evaluations`` evaluations per run, under the plant profile
    ``plant`` (default: ``$AUGSTUDY_SIMULATE_PROFILE``, else ``planted``). Returns the grids."""
    name = simulate.profile(plant).name
    before = os.environ.get(simulate.PROFILE_ENV)
    os.environ[simulate.PROFILE_ENV] = name  # the executor's jobs read it (in this process or a child)
    try:
        return _simulate_grids(paths, db_url, run_root, seeds, evaluations, console)
    finally:
        if before is None:
            os.environ.pop(simulate.PROFILE_ENV, None)
        else:
            os.environ[simulate.PROFILE_ENV] = before


def _simulate_grids(paths, db_url: str, run_root, seeds, evaluations, console) -> list:
    console = console or Console(stderr=True, quiet=True)
    grids = []
    for path in paths:
        grid = load_grid(path, rehearsal_overrides(path, seeds, evaluations))
        settings = grid.launcher.with_overrides(executor="simulate")
        report = launch(grid, db_url, run_root=run_root, console=console, progress=False, settings=settings)
        if report.failed:
            raise RuntimeError(f"{path}: {len(report.failed)} simulated runs failed: {report.failed[:3]}")
        if grid.probe is not None:
            probe_grid(grid, db_url, settings, console, run_root=run_root)
        grids.append(grid)
    return grids
