"""``study bench report``: the paper-scale database of every grid in ``grids/``, simulated (study.job.simulate),
the time of ``study report paper`` on it, of ``study report aggregate S`` for every study, and of the
same aggregate computations through rliable's own functions (``get_interval_estimates`` per cell and metric
function, as rliable is meant to be called), on the same matrices in the same run.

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

import numpy as np


def _cpu_seconds() -> float:
    """User + system CPU of this process and its finished children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _forkserver_cpu() -> float:
    """CPU seconds of multiprocessing's fork server (it imports the artifacts once for the drawing workers, which
    are its children, not this process's), from /proc; 0 where it has not started."""
    from multiprocessing import forkserver

    pid = getattr(forkserver._forkserver, "_forkserver_pid", None)  # no public way to its pid
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def build_database(db_path: Path, grids_dir: str | Path, seeds: int | None, scale: float) -> list[str]:
    """Simulate every grid of ``grids_dir`` into a fresh ``db_path``; returns the lines to print."""
    from study.launch.rehearsal import simulate_grids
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


def _timed(function, *args, **kwargs) -> tuple[object, float, float]:
    """``function(*args, **kwargs)``'s result, wall seconds and CPU seconds of this process."""
    t, cpu = time.perf_counter(), _cpu_seconds()
    result = function(*args, **kwargs)
    return result, time.perf_counter() - t, _cpu_seconds() - cpu


def _statistics(cells: dict, base: str | None, reps: int, seed: int, method: str) -> None:
    """What ``study report aggregate`` computes: rliable's four metrics of every cell and each one's improvement
    over base."""
    from study.reports import aggregate

    aggregate.estimates(cells, reps, seed, method)
    aggregate.improvements(cells, base, reps, seed, method)


def time_aggregates(store, reps: int, out_dir: Path, rliable_studies: set[str] | None) -> list[str]:
    """Per study: ``study report aggregate`` end to end (reading the database, the estimator, the figure), its
    statistics alone, and, for ``rliable_studies`` (None: every study), the same statistics through rliable's
    functions."""
    from study.reports import aggregate
    from study.reports.render import Context

    lines = []
    for study in store.studies():
        ctx = Context(store, reps=reps)
        _, whole, whole_cpu = _timed(aggregate.write, ctx, study, out_dir / study)
        scores, keys, _ = aggregate.score_matrices(ctx, study)
        base = aggregate.baseline(keys)
        rectangular = {c: m for c, m in scores.items() if not np.isnan(m).any()}  # what rliable can take
        _, stats, _ = _timed(_statistics, rectangular, base, reps, ctx.seed, "vectorised")
        line = (f"study report aggregate {study} ({len(scores)} cells): {whole:.1f} s (CPU {whole_cpu:.1f} s), "
                f"of which statistics {stats:.2f} s")
        if rliable_studies is None or study in rliable_studies:
            _, slow, slow_cpu = _timed(_statistics, rectangular, base, reps, ctx.seed, "rliable")
            line += (f"; rliable's own functions on the same {len(rectangular)} matrices: {slow:.1f} s (CPU "
                     f"{slow_cpu:.1f} s): report aggregate {slow / whole:.1f}x faster, its statistics "
                     f"{slow / max(stats, 1e-9):.1f}x")
        lines.append(line)
    return lines


def time_verdicts(store, reps: int) -> str:
    """The verdict on every claim (``study report claims``), from reading the database to the table."""
    from study.read import claim_verdicts

    (by_claim, by_part), wall, cpu = _timed(claim_verdicts.verdicts, claim_verdicts.StoreSource(store), None,
                                            reps=reps)
    counts = by_claim.verdict.value_counts()
    return (f"claim verdicts: {wall:.1f} s (CPU {cpu:.1f} s) for {len(by_claim)} claims, {len(by_part)} parts, "
            f"{reps} repetitions (" + ", ".join(f"{k} {n}" for k, n in counts.items()) + "); target < 10 s")


def run_bench(db_path: str, *, rebuild: bool, scale: float, seeds: int | None, reps: int, out_dir: str,
              jobs: int = 2, grids_dir: str = "grids", rliable_studies: set[str] | None = frozenset({"hardness"}),
              ) -> list[str]:
    """Build (if needed) and time; returns the lines to print."""
    from study.reports.build import report_all
    from study.reports.render import Context
    from study.store import Store

    path = Path(db_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = build_database(path, grids_dir, seeds, scale) if rebuild or not path.exists() else []
    store = Store(f"sqlite:///{path.resolve()}")
    t, cpu = time.perf_counter(), _cpu_seconds() + _forkserver_cpu()
    ctx = Context(store, reps=reps)
    done = report_all(ctx, out_dir, "bench", jobs=jobs)
    outcomes = done.outcomes
    total = time.perf_counter() - t
    cpu = _cpu_seconds() + _forkserver_cpu() + sum(ctx.worker_cpu.values()) - cpu
    load = os.getloadavg()[0]
    drawn = sum(o.has_data for o in outcomes)
    lines.append(f"study report paper: {total:.1f} s for {len(outcomes)} artifacts ({drawn} with data; "
                 f"{len(done.empty)} without runs not drawn) and {len(done.own)} studies of no artifact, "
                 f"{reps} bootstrap repetitions, {jobs} processes; target < 30 s on 2 cores")
    per_study: dict[str, float] = {}
    for o in outcomes:
        per_study[o.study or "-"] = per_study.get(o.study or "-", 0.0) + o.cpu_seconds
    busiest = max(per_study, key=per_study.get)
    bound = max(cpu / jobs, per_study[busiest])
    lines.append(f"CPU time of the report (all processes): {cpu:.1f} s; busiest study {busiest!r} "
                 f"{per_study[busiest]:.1f} s; so about {bound:.1f} s wall on {jobs} idle cores "
                 f"(load average during this run: {load:.1f} on {os.cpu_count()} cores)")
    lines.append("CPU seconds per study: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(per_study.items())))
    without = [o.artifact.label for o in outcomes if not o.has_data] + [a.label for a in done.empty]
    lines.append("artifacts without data: " + (", ".join(without) or "none"))
    lines.append(time_verdicts(store, reps))
    lines += time_aggregates(store, reps, Path(out_dir) / "aggregate", rliable_studies)
    lines.append(f"load average after the aggregates: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
                 f"targets: report aggregate hardness < 30 s and >= 20x faster than rliable's functions")
    return lines
