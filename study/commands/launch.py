"""``study launch``, ``study retry``, ``study cancel`` and ``study probe``: runs (and probes) handed to an
executor."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from study.commands.options import db_option, launcher_options, resolve_db, run_root_option
from study.commands.plan import DEFAULT_FPS, print_plan
from study.console import data_console
from study.store import Store


@click.command()
@click.argument("grid_path", metavar="GRID", type=click.Path(dir_okay=False))
@click.argument("assignments", metavar="[KEY=VALUE]...", nargs=-1)
@db_option
@launcher_options
@click.option("--run-root", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Folder holding one directory per run (named by run id), with its logs.")
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
@click.option("--dry-run", is_flag=True,
              help="Validate GRID and print its cells, runs, total frames, estimated GPU-hours and the runs other "
                   "studies in the database already hold (trained once for all); write nothing.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=DEFAULT_FPS, show_default=True,
              help="Training speed in environment frames per second per run, for the --dry-run GPU-hour "
                   "estimate (default: DrQ-v2's reported speed on one GPU).")
@click.option("--adaptive", "waves", default=None, metavar="N,N,...|off",
              help="Run seeds in waves of these seed counts (the last: the grid's seeds); a cell gets the next wave "
                   "only while a claim on it is undecided (docs/reports.md, Adaptive studies). Overrides the grid's "
                   "adaptive: key; off: every seed, the skipped ones included.")
@click.option("--no-wait", is_flag=True,
              help="An adaptive study on Slurm: submit the current wave and return (launch again once it has "
                   "ended). Without it the launcher waits and submits each wave as the previous one ends.")
def launch(grid_path, assignments, db_url, overrides, run_root, no_progress, dry_run, fps, waves, no_wait):
    """Run every run of GRID that is not finished yet, recording results in the database.

    KEY=VALUE overrides set keys of GRID as Hydra's do (seeds=1 train_frames=400 agent.batch_size=64), checked
    by the grid's own rules and recorded with the study (study retry uses them). Runs already done are
    skipped and none is registered twice; an interrupted run resumes from its latest checkpoint. Local
    executors wait for the runs; slurm returns once the jobs are submitted. Exits 1 if any run failed.
    """
    from study.grid import load_grid

    grid = load_grid(grid_path, assignments=assignments)  # validated before anything is written
    if dry_run:
        console = data_console(width=None if sys.stdout.isatty() else 160)
        print_plan(grid, fps, console, db_url)
        planned = grid.waves if waves is None else None if waves.strip() == "off" else _waves(waves, grid, "")
        if planned:  # the grid's or the option's waves (the database is not opened: a dry run writes nothing)
            from study.launch.adaptive import dry_run_line

            console.print(dry_run_line(grid, planned, fps), soft_wrap=True)
        return
    from study.launch.executors import executor_for
    from study.launch.launcher import launch as run_launch

    settings = grid.launcher.with_overrides(**overrides)
    waves = _waves(waves, grid, resolve_db(db_url))
    if waves:
        import dataclasses

        from study.launch import in_waves

        if grid.waves is None:  # the grid as registered says it was adaptive (its report states the rule)
            grid = dataclasses.replace(grid, waves=waves,
                                       text=grid.text.rstrip("\n") + "\n" + in_waves.waves_line(waves) + "\n")

        report, now = in_waves.launch(grid, resolve_db(db_url), settings, waves, run_root=run_root,
                                      progress=not no_progress, wait=not no_wait)
        click.echo(f"{grid.name}: adaptive, {now.done}/{len(grid.runs)} runs done, {len(now.skipped)} skipped"
                   + (", every wave done" if now.complete else f", in wave {now.wave + 1} of {len(waves)}")
                   + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report and report.failed else ""))
        if report is None or report.ok:
            return
        sys.exit(1)
    else:
        report = run_launch(grid, resolve_db(db_url), settings, run_root=run_root, progress=not no_progress)
    if executor_for(settings).submits:
        click.echo(f"{grid.name}: {report.already_done}/{report.total} runs done, {report.submitted} submitted"
                   + (f", {report.still_running} already queued or running" if report.still_running else ""))
        return
    click.echo(f"{grid.name}: {report.already_done + report.done}/{report.total} runs done"
               + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report.failed else "")
               + (f", {report.still_running} still running elsewhere" if report.still_running else ""))
    if not report.ok:
        sys.exit(1)


def _waves(text: str | None, grid, db_url: str) -> tuple[int, ...] | None:
    """The waves of ``--adaptive`` (``off``: none), else the grid's own, else those the study was registered
    with (a relaunch without the option continues as it began); a bad list is one line."""
    if text is None:
        return grid.waves or _registered_waves(db_url, grid)
    if text.strip() == "off":
        return None
    from study.grid.settings import check_waves

    try:
        waves = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"a comma-separated list of seed counts or off; got {text!r}",
                                 param_hint="--adaptive") from None
    problem = check_waves(waves, len(grid.seeds))
    if problem:
        raise click.BadParameter(problem, param_hint="--adaptive")
    if grid.waves and grid.waves != waves:
        raise click.BadParameter(f"{grid.path} says adaptive waves {list(grid.waves)}: change them there (the "
                                 "database keeps the grid as registered), or give --adaptive off", param_hint="--adaptive")
    return waves


def _registered_waves(db_url: str, grid) -> tuple[int, ...] | None:
    from sqlalchemy.engine import make_url

    from study.read.waves import registered_waves

    url = make_url(db_url)
    if url.get_backend_name() == "sqlite" and not (url.database and Path(url.database).is_file()):
        return None  # no database yet, so no study registered in it: never create one before the launch's checks
    store = Store(db_url, migrate=True)  # the launch writes it next in any case
    try:
        waves = registered_waves(store, grid.name)
    finally:
        store.close()
    return waves if waves and waves[-1] == len(grid.seeds) else None


@click.command()
@db_option
@click.option("--failed", "statuses", flag_value="failed", default=True,
              help="Retry the failed runs (the default).")
@click.option("--preempted", "statuses", flag_value="preempted",
              help="Retry the preempted runs (their process died and nothing requeued them).")
@click.option("--study", "study_name", default=None, metavar="NAME", help="Only this study. Default: every study.")
@launcher_options
@click.option("--from-scratch", is_flag=True,
              help="Start each run over as a new attempt without reading its checkpoint (one that cannot be read "
                   "fails every resume; the earlier attempts' results stay in the database).")
@run_root_option
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
def retry(db_url, statuses, study_name, overrides, from_scratch, run_root, no_progress):
    """Launch the failed (or preempted) runs again; each resumes from its latest checkpoint.

    Each run gets the launcher settings of its study's grid as registered (its Slurm resources too), under
    the options given here. Runs handed to Slurm are pending until their job starts them. Give the --run-root
    the runs were launched under: a recorded run directory outside it is not followed. Exits 1 if any run failed.
    """
    from study.launch.launcher import retry as run_retry

    report = run_retry(resolve_db(db_url), statuses=(statuses,), study=study_name, overrides=overrides,
                       progress=not no_progress, run_root=run_root, from_scratch=from_scratch)
    click.echo(f"retried {report.launched}: "
               + (f"{report.submitted} submitted to Slurm, " if report.submitted else "") + f"{report.done} done"
               + (f", {len(report.failed)} failed: {' '.join(report.failed)}" if report.failed else "")
               + (f", {report.still_running} still held elsewhere" if report.still_running else ""))
    if not report.ok:
        sys.exit(1)


@click.command()
@db_option
@click.option("--study", "study_name", required=True, metavar="NAME", help="The study whose Slurm jobs to cancel.")
def cancel(db_url, study_name):
    """Cancel the Slurm jobs of a study's unfinished runs (scancel) and mark those runs failed."""
    from study.launch.launcher import cancel as run_cancel

    job_ids = run_cancel(resolve_db(db_url), study_name)
    click.echo(f"{study_name}: cancelled {len(job_ids)} jobs" + (f": {' '.join(job_ids)}" if job_ids else ""))


@click.command()
@click.argument("grid_path", metavar="GRID", type=click.Path(dir_okay=False))
@db_option
@launcher_options
@run_root_option
@click.option("--no-progress", is_flag=True, help="Do not draw the progress bar.")
def probe(grid_path, db_url, overrides, run_root, no_progress):
    """Evaluate the final policy of every finished run of GRID under each augmentation of its `probe:`
    section (hardness = clean return / augmented return); results go to the database (probe_results) and
    probe.json in each run's directory under --run-root. Slurm probes return once submitted (on a SQLite
    database they write their journals only: `study sync`, `status` or `report` land them)."""
    from study.grid import load_grid
    from study.launch.launcher import launcher_console
    from study.launch.probe import probe_grid

    grid = load_grid(grid_path)
    if grid.probe is None:
        raise click.UsageError(f"{grid_path} has no probe: section")
    settings = grid.launcher.with_overrides(**overrides)
    report = probe_grid(grid, resolve_db(db_url), settings, launcher_console(), run_root=run_root)
    if report is None:
        click.echo(f"{grid.name}: no finished run to probe yet (launch the grid first)")
        return
    click.echo(f"{grid.name}: " + (f"submitted {report.submitted} probe jobs to Slurm for {report.total} runs"
                                   if report.submitted else f"probed {report.done}/{report.total} runs")
               + (f", {len(report.failed)} failed" if report.failed else ""))
    if not report.ok:
        sys.exit(1)


COMMANDS = [launch, retry, cancel, probe]
