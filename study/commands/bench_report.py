"""``study bench report``, ``study bench verdicts`` and ``study bench adaptive``: the reports and the claim
verdicts timed and calibrated on simulated studies of the grids (they print figures, never assert them)."""

from __future__ import annotations

from pathlib import Path

import click

from study.read import DEFAULT_REPS


@click.command("report")
@click.option("--db", "db_path", default="bench/report_paper_scale.db", show_default=True, metavar="PATH|URL",
              help="SQLite file of the simulated paper-scale database (built when missing or with --rebuild): its "
                   "path or sqlite:/// URL, as every --db.")
@click.option("--rebuild", is_flag=True, help="Rebuild the simulated database even if it exists.")
@click.option("--scale", default=1.0, show_default=True, type=click.FloatRange(min=0.0, min_open=True, max=1.0),
              help="Fraction of the grids' evaluations per run to simulate (1 = every 10k frames; smaller is quicker).")
@click.option("--seeds", default=None, type=click.IntRange(min=1),
              help="Seeds per cell and task. Default: the grids' own (10).")
@click.option("--reps", default=DEFAULT_REPS, show_default=True, type=click.IntRange(min=100),
              help="Bootstrap repetitions of the timed report.")
@click.option("--out", "out_dir", default="bench/report_paper_scale", show_default=True,
              type=click.Path(file_okay=False), help="Output folder of the timed `study report paper`.")
@click.option("--jobs", default=2, show_default=True, type=click.IntRange(min=1),
              help="Processes drawing artifacts at once.")
@click.option("--grids", "grids_dir", default="grids", show_default=True, type=click.Path(file_okay=False),
              help="Folder of grid files: every *.yaml there is simulated into the database.")
@click.option("--rliable", "rliable_studies", default="hardness", show_default=True, metavar="STUDIES",
              help="Comma-separated studies whose aggregate statistics are also timed through rliable's own "
                   "functions (minutes per large study), 'all' or 'none'.")
def bench_report(db_path, rebuild, scale, seeds, reps, out_dir, jobs, grids_dir, rliable_studies):
    """Simulate every grid at paper scale (study.job.simulate); time `study report paper`, `study report
    aggregate` of every study, the claim verdicts, and the same aggregate statistics through rliable's own
    functions (prints figures)."""
    from study.errors import ConfigError
    from study.launch.placement import sqlite_path
    from study.reports.bench import run_bench
    from study.store import database_url

    db_path = sqlite_path(database_url(db_path))
    if db_path is None:
        raise ConfigError("--db: the bench builds an SQLite file of its own; give its path (or a sqlite:/// URL)")
    studies = None if rliable_studies == "all" else set() if rliable_studies == "none" else \
        {s.strip() for s in rliable_studies.split(",") if s.strip()}
    for line in run_bench(db_path, rebuild=rebuild, scale=scale, seeds=seeds, reps=reps, out_dir=out_dir,
                          jobs=jobs, grids_dir=grids_dir, rliable_studies=studies):
        click.echo(line)


def _simulation_options(sims: int, least: int, per: str):
    """The options every bench over simulated studies of the grids takes: ``--grids``, ``--sims`` (default
    ``sims``, at least ``least``, simulated studies ``per`` what) and ``--reps``."""
    def decorate(command):
        for option in reversed([
                click.option("--grids", "grids_dir", default="grids", show_default=True,
                             type=click.Path(file_okay=False), help="Folder of the grid files whose studies are simulated."),
                click.option("--sims", default=sims, show_default=True, type=click.IntRange(min=least),
                             help=f"Simulated studies per {per}."),
                click.option("--reps", default=1000, show_default=True, type=click.IntRange(min=100),
                             help="Bootstrap repetitions per verdict.")]):
            command = option(command)
        return command
    return decorate


@click.command("verdicts")
@_simulation_options(200, 10, "profile and number of seeds")
@click.option("--level", default=0.05, show_default=True, type=click.FloatRange(0, 1, min_open=True, max_open=True),
              help="Level of the claim verdicts: each part's interval is 1 - LEVEL (docs/reports.md).")
@click.option("--seeds", "seed_counts", default="3,5,10", show_default=True, metavar="N,N,...",
              help="Seeds per cell and task at which the power is measured.")
def bench_verdicts(grids_dir, sims, reps, level, seed_counts):
    """Calibrate the claim verdicts on simulated studies of the grids (study.job.simulate's plant, drawn as arrays):
    the rate of wrong HOLDS or CONTRADICTED per claim and part under the null profile (at the grids' seeds), and
    the power, how often each claim HOLDS under as_paper, at each number of seeds (prints figures)."""
    import time

    import pandas as pd

    from study.launch import calibration
    from study.reports.formats import to_markdown

    t = time.perf_counter()
    by_claim, by_part = calibration.wrong_rates(grids_dir, sims, reps=reps, level=level)
    click.echo(f"null profile, {sims} simulated studies at the grids' seeds, {reps} repetitions, level {level:g}: "
               f"{time.perf_counter() - t:.1f} s; wrong verdicts per part: mean {by_part.wrong.mean():.3f}, "
               f"max {by_part.wrong.max():.3f} over {len(by_part)} parts")
    click.echo(to_markdown(by_claim[["claim", "wrong", "holds", "contradicted", "sims"]]))
    click.echo(to_markdown(by_part[["claim", "part", "wrong", "holds", "contradicted"]]))
    rows = []
    for n in (int(x) for x in seed_counts.split(",") if x.strip()):
        t = time.perf_counter()
        got = calibration.power(grids_dir, sims, n, reps=reps, level=level)
        click.echo(f"as_paper at {n} seeds: {time.perf_counter() - t:.1f} s")
        rows.append(got.set_index("claim").holds.rename(f"HOLDS at {n} seeds"))
    click.echo("power: how often each claim HOLDS under as_paper")
    click.echo(to_markdown(pd.concat(rows, axis=1).reset_index()))


@click.command("adaptive")
@_simulation_options(50, 1, "grid and profile")
@click.option("--waves", default="3,5,10", show_default=True, metavar="N,N,...",
              help="Seed counts of the waves (a grid of fewer seeds: those under its count, then its count).")
@click.option("--plant", "plants", default="as_paper,null", show_default=True, metavar="NAME,...",
              help="Plant profiles simulated (study.job.simulate).")
def bench_adaptive(grids_dir, sims, reps, waves, plants):
    """Rehearse adaptive studies on simulated paper grids (study.launch.adaptive): per grid and plant, how often the
    adaptive study's verdict of a claim part equals the full study's, how often either decides (wrong under
    null: the adaptive one at any look), and the share of the full grid's GPU-hours it uses (prints figures)."""
    import time

    import pandas as pd

    from study.launch import adaptive
    from study.launch.calibration import grid_file
    from study.read.claims import CLAIMS
    from study.reports.formats import to_markdown

    asked = [int(x) for x in waves.split(",") if x.strip()]
    rows = []
    for study in sorted({c.study for c in CLAIMS.values()}):
        path = Path(grids_dir) / f"{study}.yaml"
        if not path.exists():
            continue
        seeds = len(grid_file(path).seeds)
        own = tuple([w for w in asked if w < seeds] + [seeds])
        for plant in plants.split(","):
            t = time.perf_counter()
            got = adaptive.rehearse(grids_dir, study, plant.strip(), sims, own, reps=reps)
            rows.append({**got, "waves": "/".join(map(str, own)), "seconds": round(time.perf_counter() - t, 1)})
    table = pd.DataFrame(rows)
    click.echo(to_markdown(table[["study", "plant", "waves", "parts", "sims", "agreement", "decided_any_look",
                                  "decided_full", "gpu_share", "seconds"]]))
    for plant, group in table.groupby("plant", sort=False):
        weight = group.parts * group.sims
        click.echo(f"{plant}: agreement {(group.agreement * weight).sum() / weight.sum():.3f} of claim parts, "
                   f"GPU-hours {(group.gpu_share * group.frames).sum() / group.frames.sum():.3f} of the full "
                   f"grids' ({len(group)} grids, {sims} studies each)")


BENCH_COMMANDS = [bench_report, bench_verdicts, bench_adaptive]
