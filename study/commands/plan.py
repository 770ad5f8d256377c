"""``study launch --dry-run``: what launching a grid would register, need of a machine and cost, and which of
its runs other studies already hold."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from study.commands.options import resolve_db
from study.store import Store, reading

# DrQ-v2 (Yarats et al., 2021): about 1M frames in 8 hours on one V100, i.e. ~35 frames/s; rounded up to
# 40 for a current GPU. An estimate only: measure yours and pass --fps.
DEFAULT_FPS = 40.0


def print_plan(grid, fps: float, console: Console, db_url: str | None = None) -> None:
    """The dry run: what launching ``grid`` would register and cost, and which of its runs other studies
    already registered in ``db_url`` (those are trained once, not again)."""
    from study.job import retention
    from study.launch import resources

    runs_per_cell: dict[str, int] = {}
    frames_per_cell: dict[str, int] = {}
    keep = retention.resolve(grid.launcher.keep, grid.probe is not None)
    needs = {run.run_id: resources.of_run(run.config, keep) for run in grid.runs}
    per_cell: dict[str, list] = {}
    for run in grid.runs:
        runs_per_cell[run.cell_key] = runs_per_cell.get(run.cell_key, 0) + 1
        frames_per_cell[run.cell_key] = frames_per_cell.get(run.cell_key, 0) + run.config.train_frames
        per_cell.setdefault(run.cell_key, []).append(needs[run.run_id])
    from study.grid.overrides import recorded

    assignments = recorded(grid.text, grid.path)[0]
    table = Table(title=f"study {grid.name}: {grid.path}" + (f" with {' '.join(assignments)}" if assignments else ""))
    for col in ("#", "cell", "runs", "frames", "updates/run", "peak RAM/run", "disk/run running", "disk/run done"):
        table.add_column(col, justify="left" if col == "cell" else "right")
    for i, cell in enumerate(grid.cells):
        cell_needs = per_cell[cell.key]
        low, high = min(n.updates for n in cell_needs), max(n.updates for n in cell_needs)
        table.add_row(str(i + 1), cell.label, str(runs_per_cell[cell.key]), f"{frames_per_cell[cell.key]:,}",
                      f"{low:,}" if low == high else f"{low:,}-{high:,}",
                      *(resources.fmt(max(getattr(n, field) for n in cell_needs))
                        for field in ("ram", "disk_running", "disk_done")))
    console.print(table)
    console.print(_task_settings(grid), soft_wrap=True)
    console.print(_resources(grid, list(needs.values()), keep, fps), soft_wrap=True)
    frames = sum(frames_per_cell.values())
    hours = frames / fps / 3600
    console.print(f"{grid.name}: {len(grid.cells)} cells x {len(grid.tasks)} tasks x {len(grid.seeds)} seeds = "
                  f"{len(grid.runs)} runs, {frames:,} frames, ~{hours:,.1f} GPU-hours at {fps:g} frames/s"
                  + (f"; probe: {len(grid.probe.augmentations)} augmentations x {grid.probe.episodes} episodes "
                     f"per run" if grid.probe else "") + " (dry run: nothing written)", soft_wrap=True)
    console.print(_shared(grid, fps, resolve_db(db_url)), soft_wrap=True)


def _resources(grid, needs: list, keep: str, fps: float) -> str:
    """The grid's needs of a machine (study.launch.resources): per run at its peak, per packed job, and in all."""
    from study.errors import LaunchError
    from study.launch import resources
    from study.launch.executors import executor_for

    fmt, settings = resources.fmt, grid.launcher
    big = max(needs, key=lambda n: n.ram)
    per_job = resources.job_memory([n.ram for n in needs], settings.runs_per_job)
    hours = [run.config.train_frames / fps / 3600 for run in grid.runs]
    ram_hours = sum(n.ram / resources.GB * h for n, h in zip(needs, hours, strict=True))
    try:
        resources.check_fits([("a run", n.ram) for n in needs], settings.runs_per_job, settings)
        node, where = resources.node_memory(settings) if settings.runs_per_job > 1 else (None, "")
        fits = f"fits a node's {fmt(node)} ({where})" if node else "node memory not known"
    except LaunchError as e:
        fits = f"REFUSED: {e}"
    mem = f"{settings.mem_gb} GB (launcher.mem_gb)" if settings.mem_gb else \
        f"{max(1, -(-per_job * 1.1 // resources.GB)):,.0f} GB (the plan, 10% over)"
    return (f"resources per run (keep {keep} once done): peak RAM up to {fmt(big.ram)} (replay {fmt(big.replay)}: "
            f"{big.transitions:,} transitions x {big.bytes_per_transition:,} B; networks, Adam and gradients "
            f"{fmt(big.models)}); disk up to {fmt(max(n.disk_running for n in needs))} while it runs, "
            f"{fmt(max(n.disk_done for n in needs))} once done\n"
            f"RAM per job of {settings.runs_per_job} run(s): {fmt(per_job)}, {fits}"
            + (f"; Slurm --mem {mem}" if executor_for(settings).requests_memory else "") + "\n"
            f"{grid.name} in all: {ram_hours:,.0f} RAM-GB-hours at {fps:g} frames/s; disk "
            f"{fmt(sum(n.disk_running for n in needs))} if every run's state stayed, "
            f"{fmt(sum(n.disk_done for n in needs))} left once all are done")


def _shared(grid, fps: float, db_url: str) -> str:
    """One line: how many of ``grid``'s runs other studies in the database hold, and the GPU-hours that
    saves (a run's identity is its resolved configuration: it is trained once, for every study)."""
    from study.errors import DatabaseError

    try:
        store = Store(db_url)
    except DatabaseError as e:
        return f"shared runs: none counted ({e})"
    try:
        held = reading.run_studies(store, [r.run_id for r in grid.runs])
    finally:
        store.close()
    held = held[held.study != grid.name]
    if held.empty:
        return f"shared runs: none of these runs is registered by another study in {store.url}"
    frames = {r.run_id: r.config.train_frames for r in grid.runs}
    per_study = ", ".join(f"{name} {len(group)}" for name, group in held.groupby("study"))
    shared = held.run_id.unique()
    hours = sum(frames[rid] for rid in shared) / fps / 3600
    return (f"shared runs: {len(shared)} of {len(grid.runs)} are already registered by other studies in "
            f"{store.url} ({per_study}): trained once, saving ~{hours:,.1f} GPU-hours")


def _task_settings(grid) -> str:
    """Per task, the agent settings its runs use that differ from AgentConfig's (DrQ-v2's per-task settings,
    then the grid's): one line each, with DrQ-v2's difficulty of the task."""
    import dataclasses

    from agent.carla import WEATHERS
    from agent.config import AgentConfig, difficulty

    defaults = dataclasses.asdict(AgentConfig())
    lines = []
    for task in grid.tasks:
        agent = next(dataclasses.asdict(r.config.agent) for r in grid.runs if r.config.task == task)
        changed = ", ".join(f"{k} {v}" for k, v in agent.items() if v != defaults[k])
        origin = "CARLA: the grid's" if task in WEATHERS else f"DrQ-v2: {difficulty(task)}"
        lines.append(f"  {task} ({origin}): {changed or 'the defaults (table:DMC)'}")
    return "agent settings per task (DrQ-v2's per-task settings under the grid's own):\n" + "\n".join(lines)
