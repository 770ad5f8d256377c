"""``study bench report``: the paper-scale database of every grid in ``grids/``, simulated (study.simulate),
and the time of ``study report --all`` on it.

The database holds exactly the studies, cells, tasks and seeds the grids define, with results from the
simulate executor through the real recorder, journal and ingest path; ``--scale`` keeps that fraction of
each run's evaluations (1: every 10k frames, as the paper).
"""

from __future__ import annotations

import os
import resource
import shutil
import time
from pathlib import Path


def _cpu_seconds() -> float:
    """User + system CPU of this process and its finished children (the drawing workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def build_database(db_path: Path, grids_dir: str | Path, seeds: int | None, scale: float) -> list[str]:
    """Simulate every grid of ``grids_dir`` into a fresh ``db_path``; returns the lines to print."""
    from study.simulate import simulate_grids
    from study.store import Store

    for suffix in ("", "-wal", "-shm"):
        Path(f"{db_path}{suffix}").unlink(missing_ok=True)
    run_root = db_path.with_name(db_path.stem + "_runs")
    shutil.rmtree(run_root, ignore_errors=True)
    paths = sorted(Path(grids_dir).glob("*.yaml"))
    t = time.perf_counter()
    url = f"sqlite:///{db_path.resolve()}"
    evaluations = None if scale >= 1 else max(1, round(50 * scale))  # the paper: 50-150 evaluations per run
    grids = simulate_grids(paths, url, run_root, seeds=seeds, evaluations=evaluations)
    counts = Store(url).row_counts()
    return [f"simulated {len(grids)} grids of {grids_dir} ({sum(len(g.runs) for g in grids):,} runs, "
            f"{sum(len(g.cells) for g in grids)} cells) into {db_path} in {time.perf_counter() - t:.1f} s: "
            + ", ".join(f"{k} {v:,}" for k, v in counts.items() if v)]


def run_bench(db_path: str, *, rebuild: bool, scale: float, seeds: int | None, reps: int, out_dir: str,
              jobs: int = 2, grids_dir: str = "grids") -> list[str]:
    """Build (if needed) and time; returns the lines to print."""
    from study.reports import registry
    from study.reports.build import build as build_report
    from study.reports.render import Context
    from study.store import Store

    path = Path(db_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = build_database(path, grids_dir, seeds, scale) if rebuild or not path.exists() else []
    store = Store(f"sqlite:///{path.resolve()}")
    t, cpu = time.perf_counter(), _cpu_seconds()
    ctx = Context(store, reps=reps)
    outcomes, _ = build_report(ctx, list(registry.load_all().values()), out_dir, index=True, code_version="bench",
                               jobs=jobs)
    total, cpu = time.perf_counter() - t, _cpu_seconds() - cpu
    load = os.getloadavg()[0]
    drawn = sum(o.has_data for o in outcomes)
    lines.append(f"study report --all: {total:.1f} s for {len(outcomes)} artifacts ({drawn} with data), "
                 f"{reps} bootstrap repetitions, {jobs} processes; target < 60 s on 2 cores")
    per_study: dict[str, float] = {}
    for o in outcomes:
        per_study[o.study or "-"] = per_study.get(o.study or "-", 0.0) + o.cpu_seconds
    busiest = max(per_study, key=per_study.get)
    bound = max(cpu / jobs, per_study[busiest])
    lines.append(f"CPU time of the report (all processes): {cpu:.1f} s; busiest study {busiest!r} "
                 f"{per_study[busiest]:.1f} s; so about {bound:.1f} s wall on {jobs} idle cores "
                 f"(load average during this run: {load:.1f} on {os.cpu_count()} cores)")
    lines.append("CPU seconds per study: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(per_study.items())))
    without = [o.artifact.label for o in outcomes if not o.has_data]
    lines.append("artifacts without data: " + (", ".join(without) or "none"))
    return lines
