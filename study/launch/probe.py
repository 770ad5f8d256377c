"""Probing a grid: a :class:`study.job.probe.ProbeJob` (the hardness probe) for every finished run of the grid,
handed to the launcher's executors like training jobs."""

from __future__ import annotations

from pathlib import Path

from study.job.probe import ProbeJob
from study.job.simulate import SimulatedProbeJob
from study.launch.executors import executor_for
from study.launch.launcher import recorded_dirs, run_jobs
from study.launch.outcomes import LaunchReport
from study.store import Store


def probe_grid(grid, db_url: str, settings, console, run_root: str | Path = "runs"):
    """Probe every finished run of ``grid`` under its ``probe:`` augmentations on the executor of ``settings``
    (:func:`study.launch.launcher.run_jobs`; ``simulate``: :class:`study.job.simulate.SimulatedProbeJob`, in this process),
    each in its recorded directory inside ``run_root`` (where its checkpoint is). Returns the launch report, or
    None when no run of the grid is finished yet."""
    store = Store(db_url)
    try:
        store.sync(run_root)  # a journal-only run is done once its journal has landed
        states = store.run_states([r.run_id for r in grid.runs])
        done = [rid for rid, s in states.items() if s["status"] == "done" and s["run_dir"]]
        if not done:
            return None
        dirs = recorded_dirs(store, done, run_root, console)
        executor = executor_for(settings)
        kind = SimulatedProbeJob if executor.simulated else ProbeJob
        jobs = [kind(run_id=rid, db_url=db_url, run_dir=str(dirs[rid]), augmentations=list(grid.probe.augmentations),
                     episodes=grid.probe.episodes, device="cpu" if settings.device == "auto" else settings.device,
                     threads=executor.threads_per_job(), plugins=[p.to_dict() for p in grid.plugins])
                for rid in done if dirs[rid] is not None]
        outcomes = run_jobs(jobs, settings, console=console, store=store)
    finally:
        store.close()
    return LaunchReport(total=len(done), already_done=0, held=0, outcomes=tuple(outcomes))
