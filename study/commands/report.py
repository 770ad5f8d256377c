"""``study report`` and ``study bench report``."""

from __future__ import annotations

from pathlib import Path

import click

from study.analysis import DEFAULT_REPS
from study.commands.common import db_option, resolve_db, run_root_option, sync_first
from study.store import Store


@click.command()
@db_option
@click.option("--finding", type=click.IntRange(1, 4), default=None,
              help="Draw the figures (and tables) of one of the paper's findings 1-4 with their appendix figures.")
@click.option("--figure", "figures", multiple=True, metavar="NAME",
              help="Draw one figure by its LaTeX label or file stem (repeatable), e.g. 'Spatial Diversity'.")
@click.option("--table", "tables", multiple=True, metavar="NAME",
              help="Write one table by its LaTeX label or file stem (repeatable), e.g. 'DM Control Results'.")
@click.option("--all", "everything", is_flag=True,
              help="Draw every artifact of the paper and write the index page (Markdown and HTML).")
@click.option("--list", "list_only", is_flag=True,
              help="List every artifact, the study it is drawn from, what data it needs and how much is there.")
@click.option("--study", "study_name", default=None, metavar="NAME",
              help="Draw the selected artifacts from this study. Default: the study (grid stem) each belongs "
                   "to; without an artifact option, the per-study report of every study.")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Output folder for every file. Default: reports/<study>/ (per artifact's study; the index "
                   "goes to reports/). The per-study report of every study writes OUT/<study>/ for each.")
@click.option("--reps", default=DEFAULT_REPS, show_default=True, type=click.IntRange(min=100),
              help="Bootstrap repetitions for the 95% confidence intervals.")
@click.option("--seed", default=0, show_default=True, type=int,
              help="Seed of the bootstrap: the same database and seed give identical tables.")
@click.option("--protocol", type=click.Choice(["episodes", "runs"]), default="episodes", show_default=True,
              help="episodes: the paper's (IQM over every final evaluation episode of every seed); runs: a run's "
                   "score is the mean of its final evaluation episodes.")
@click.option("--bootstrap", type=click.Choice(["vectorised", "rliable"]), default="vectorised", show_default=True,
              help="Stratified bootstrap implementation: vectorised numpy (fast; tested against rliable) or "
                   "rliable itself.")
@click.option("--jobs", default=2, show_default=True, type=click.IntRange(min=1),
              help="Processes drawing artifacts at once (drawing is CPU-bound; results do not depend on it).")
@click.option("--compare", nargs=2, default=None, metavar="CELL_A CELL_B",
              help="With --study: IQMs, performance profiles and probability of improvement of two cells (labels).")
@click.option("--aggregate", is_flag=True,
              help="With --study: rliable's aggregate metrics (median, IQM, mean, optimality gap) with intervals, "
                   "performance profiles and probability of improvement over the baseline, for every cell.")
@run_root_option
def report(db_url, finding, figures, tables, everything, list_only, study_name, out_dir, reps, seed, protocol,
           bootstrap, jobs, compare, aggregate, run_root):
    """Regenerate the paper's figures (PNG, PDF) and tables (CSV, Markdown, LaTeX) from the database.

    Without an artifact option: per study, learning curves and a table of final returns with IQM and
    95% CIs. Artifacts without data say "no runs yet" (in the file and the index) and the command exits 0.
    """
    from study.reports import registry
    from study.reports.build import build, listing, summary
    from study.reports.render import Context, to_markdown
    from study.runner import code_version

    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
    ctx = Context(store, reps=reps, seed=seed, protocol=protocol, bootstrap=bootstrap, study_override=study_name)
    if list_only:
        click.echo(to_markdown(listing(ctx, list(registry.load_all().values()))))
        return
    if compare:
        from study.reports.compare import compare as compare_cells

        if not study_name:
            raise click.UsageError("--compare needs --study NAME")
        for path in compare_cells(ctx, study_name, *compare, Path(out_dir or f"reports/{study_name}")):
            click.echo(str(path))
        return
    if aggregate:
        from study.reports import aggregate as aggregates

        if not study_name:
            raise click.UsageError("--aggregate needs --study NAME")
        for path in aggregates.write(ctx, study_name, Path(out_dir or f"reports/{study_name}")):
            click.echo(str(path))
        return
    if everything:
        _everything(ctx, out_dir, jobs, code_version())
        return
    selected: list = []
    if finding:
        selected += registry.finding(finding)
    selected += [registry.lookup(n, "figure") for n in figures] + [registry.lookup(n, "table") for n in tables]
    if not selected:
        _per_study(ctx, study_name, out_dir)
        return
    selected = list({a.label: a for a in selected}.values())
    outcomes, extra = build(ctx, selected, out_dir, index=False, code_version=code_version(), jobs=jobs)
    for line in summary(ctx, outcomes):
        click.echo(line)
    for o in outcomes:
        for path in o.files:
            click.echo(str(path))
    for path in extra:
        click.echo(str(path))


def _everything(ctx, out_dir, jobs, version):
    from study.reports.build import not_drawn, report_all, summary

    done = report_all(ctx, out_dir, version, jobs=jobs)
    for study, files in done.own.items():
        click.echo(f"your study {study}: " + " ".join(str(f) for f in files))
    for line in [*done.lines, *summary(ctx, done.outcomes), not_drawn(done.empty)]:
        if line:
            click.echo(line)
    for o in done.outcomes:
        for path in o.files:
            click.echo(str(path))
    for path in done.index:
        click.echo(str(path))


def _per_study(ctx, study_name, out_dir):
    from study.names import study_name_problem
    from study.reports import data as study_data
    from study.reports.studies import study_report

    studies = [study_name] if study_name else ctx.store.studies()
    if not studies:
        raise click.ClickException(f"no studies in {ctx.store.url}: run `study launch GRID` first")
    click.echo("what counts: " + "; ".join(study_data.POLICY))
    for name in studies:
        problem = study_name_problem(name)
        if problem:  # a name from the database becomes a folder: the one rule, wherever it came from
            click.echo(f"warning: study {name!r} in {ctx.store.url} not reported: {problem}", err=True)
            continue
        # one study: into --out itself; every study: each into a folder of its own, never over another's
        out = out_dir if study_name and out_dir else Path(out_dir or "reports") / name
        paths, lines = study_report(ctx, name, out)  # with its own artifacts, e.g. the fidelity verdict
        for line in lines:
            click.echo(line)
        for path in paths:
            click.echo(str(path))


@click.command("report")
@click.option("--db", "db_path", default="bench/report_paper_scale.db", show_default=True,
              type=click.Path(dir_okay=False),
              help="SQLite file of the simulated paper-scale database (built when missing or with --rebuild).")
@click.option("--rebuild", is_flag=True, help="Rebuild the simulated database even if it exists.")
@click.option("--scale", default=1.0, show_default=True, type=click.FloatRange(min=0.0, min_open=True, max=1.0),
              help="Fraction of the grids' evaluations per run to simulate (1 = every 10k frames; smaller is quicker).")
@click.option("--seeds", default=None, type=click.IntRange(min=1),
              help="Seeds per cell and task. Default: the grids' own (10).")
@click.option("--reps", default=DEFAULT_REPS, show_default=True, type=click.IntRange(min=100),
              help="Bootstrap repetitions of the timed report.")
@click.option("--out", "out_dir", default="bench/report_paper_scale", show_default=True,
              type=click.Path(file_okay=False), help="Output folder of the timed `study report --all`.")
@click.option("--jobs", default=2, show_default=True, type=click.IntRange(min=1),
              help="Processes drawing artifacts at once.")
@click.option("--grids", "grids_dir", default="grids", show_default=True, type=click.Path(file_okay=False),
              help="Folder of grid files: every *.yaml there is simulated into the database.")
@click.option("--rliable", "rliable_studies", default="hardness", show_default=True, metavar="STUDIES",
              help="Comma-separated studies whose aggregate statistics are also timed through rliable's own "
                   "functions (minutes per large study), 'all' or 'none'.")
def bench_report(db_path, rebuild, scale, seeds, reps, out_dir, jobs, grids_dir, rliable_studies):
    """Simulate every grid at paper scale (study.simulate); time `study report --all`, `--aggregate` of every
    study, and the same aggregate statistics through rliable's own functions (prints figures)."""
    from study.reports.bench import run_bench

    studies = None if rliable_studies == "all" else set() if rliable_studies == "none" else \
        {s.strip() for s in rliable_studies.split(",") if s.strip()}
    for line in run_bench(db_path, rebuild=rebuild, scale=scale, seeds=seeds, reps=reps, out_dir=out_dir,
                          jobs=jobs, grids_dir=grids_dir, rliable_studies=studies):
        click.echo(line)


COMMANDS = [report]
BENCH_COMMANDS = [bench_report]
