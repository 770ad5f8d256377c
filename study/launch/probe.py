"""Probing a grid: a :class:`study.job.probe.ProbeJob` (the hardness probe) for every finished run of the grid,
handed to the launcher's executors like training jobs."""

from __future__ import annotations

from pathlib import Path

from study.console import say
from study.job.probe import ProbeJob
from study.job.simulate import SimulatedProbeJob
from study.launch import placement
from study.launch.executors import executor_for
from study.launch.launcher import recorded_dirs, run_jobs
from study.launch.outcomes import LaunchReport
from study.store import Store


def probe_grid(grid, db_url: str, settings, console, run_root: str | Path = "runs"):
    """Probe every finished run of ``grid`` under its ``probe:`` augmentations on the executor of ``settings``
    (:func:`study.launch.launcher.run_jobs`; ``simulate``: :class:`study.job.simulate.SimulatedProbeJob`, in this process),
    each in its recorded directory inside ``run_root`` (where its checkpoint is). Probe jobs write the database
    directly or their journals only as training jobs do (:func:`study.launch.placement.direct_writes`); the journals
    of the jobs that end here are landed before it returns. Returns the launch report, or None when no run of the
    grid is finished yet."""
    store = Store(db_url)
    try:
        store.sync(run_root)  # a journal-only run is done once its journal has landed
        states = store.run_states([r.run_id for r in grid.runs])
        done = [rid for rid, s in states.items() if s["status"] == "done" and s["run_dir"]]
        if not done:
            return None
        dirs = recorded_dirs(store, done, run_root, console)
        executor = executor_for(settings)
        jobs = _probe_jobs(grid, store, {rid: dirs[rid] for rid in done if dirs[rid] is not None}, settings, executor)
        if jobs and not placement.is_quiet(settings, store.url, run_root):
            say(console, placement.writes_line(settings, store.url, run_root)[1])
        outcomes = run_jobs(jobs, settings, console=console, store=store)
        if not executor.submits:  # their journals, in full: the results are in the database when this returns
            store.sync(run_root)
    finally:
        store.close()
    return LaunchReport(total=len(done), already_done=0, held=0, outcomes=tuple(outcomes))


def _probe_jobs(grid, store: Store, run_dirs: dict, settings, executor) -> list[ProbeJob]:
    """One probe job per run of ``run_dirs`` on ``executor`` (``settings``'), a :class:`SimulatedProbeJob` for the
    simulate executor."""
    kind = SimulatedProbeJob if executor.simulated else ProbeJob
    direct, configs = placement.carried_configs(settings, store, list(run_dirs))
    return [kind(run_id=rid, db_url=store.url, run_dir=str(run_dir), augmentations=list(grid.probe.augmentations),
                 episodes=grid.probe.episodes, device="cpu" if settings.device == "auto" else settings.device,
                 threads=executor.threads_per_job(), plugins=[p.to_dict() for p in grid.plugins],
                 direct_db=direct, config=configs.get(rid), database=store.database_id)
            for rid, run_dir in run_dirs.items()]
