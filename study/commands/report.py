"""``study report``: one subcommand per kind of report, each with only its own options.

``paper`` (the paper's artifacts, all or a selection), ``study`` (one study's curves and final table, or every
study's), ``compare`` (two cells of a study), ``aggregate`` (rliable's metrics for every cell of a study),
``list`` (the catalogue of artifacts) and ``claims`` (the verdict on each claim of the paper). The spellings of
before (``study report --study S --aggregate``...) still work for one release: :mod:`study.commands.report_old`.
"""

from __future__ import annotations

from pathlib import Path

import click

from study.commands import report_old
from study.commands.journals import sync_first
from study.commands.options import db_option, resolve_db, run_root_option
from study.read import DEFAULT_REPS, PROTOCOLS
from study.store import Store

_STATISTICS = (
    click.option("--reps", default=DEFAULT_REPS, show_default=True, type=click.IntRange(min=100),
                 help="Bootstrap repetitions for the 95% confidence intervals."),
    click.option("--seed", default=0, show_default=True, type=int,
                 help="Seed of the bootstrap: the same database and seed give identical tables."),
    click.option("--protocol", type=click.Choice(PROTOCOLS), default=PROTOCOLS[0], show_default=True,
                 help="episodes: the paper's (IQM over every final evaluation episode of every seed); runs: a "
                      "run's score is the mean of its final evaluation episodes."),
    click.option("--bootstrap", type=click.Choice(["vectorised", "rliable"]), default="vectorised",
                 show_default=True, help="Stratified bootstrap implementation: vectorised numpy (fast; tested "
                                         "against rliable) or rliable itself."),
)
_FINDING = click.option("--finding", type=click.IntRange(1, 4), default=None, metavar="1..4",
                        help="Draw the figures (and tables) of one of the paper's findings 1-4 with their appendix "
                             "figures, after printing its claims' verdicts.")
_LEVEL = click.option("--level", default=0.05, show_default=True,
                      type=click.FloatRange(0, 1, min_open=True, max_open=True),
                      help="Level of the claim verdicts: each part's interval is 1 - LEVEL (docs/reports.md).")
_OUT = click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
                    help="Output folder. Default: reports/STUDY/.")


def _options(*options):
    """``options``, then ``--db`` and ``--run-root`` (every report reads the database, landing journals first)."""
    def decorate(command):
        for option in reversed((*options, db_option, run_root_option)):
            command = option(command)
        return command
    return decorate


def _context(db_url, run_root, study_override=None, **statistics):
    """What every artifact is drawn with: the database (its journals landed first) and the statistics' options."""
    from study.reports.render import Context

    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
    return Context(store, study_override=study_override, **statistics)


@click.group(cls=report_old.ReportGroup)
def report() -> None:
    """Regenerate the paper's figures (PNG, PDF) and tables (CSV, Markdown, LaTeX) from the database, or report
    on one study. Artifacts without data say "no runs yet" (in the file and the index) and the command exits 0."""


@report.command()
@click.option("--figure", "figures", multiple=True, metavar="NAME",
              help="Draw one figure by its LaTeX label or file stem (repeatable), e.g. 'Spatial Diversity'.")
@click.option("--table", "tables", multiple=True, metavar="NAME",
              help="Write one table by its LaTeX label or file stem (repeatable), e.g. 'DM Control Results'.")
@_FINDING
@click.option("--study", "study_name", default=None, metavar="NAME",
              help="Draw the artifacts from this study. Default: the study (grid stem) each belongs to.")
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Output folder for every file. Default: reports/<study>/ (per artifact's study; the index goes "
                   "to reports/).")
@click.option("--jobs", default=2, show_default=True, type=click.IntRange(min=1),
              help="Processes drawing artifacts at once (drawing is CPU-bound; results do not depend on it).")
@_LEVEL
@_options(*_STATISTICS)
def paper(figures, tables, finding, study_name, out_dir, jobs, level, db_url, run_root, **statistics):
    """Draw the paper's artifacts: without --figure, --table or --finding every one of them with runs (your own
    studies' reports first) and the index page (Markdown and HTML); else only those named."""
    from study.job.runner import code_version
    from study.reports import catalogue
    from study.reports.build import build, summary

    ctx = _context(db_url, run_root, study_name, **statistics)
    if finding:
        _verdicts(ctx.store, finding, level, statistics["reps"], statistics["seed"])
    if not (figures or tables or finding):
        _everything(ctx, out_dir, jobs, code_version())
        return
    selected = catalogue.finding(finding) if finding else []
    selected += [catalogue.lookup(n, "figure") for n in figures] + [catalogue.lookup(n, "table") for n in tables]
    selected = list({a.label: a for a in selected}.values())
    outcomes, extra = build(ctx, selected, out_dir, index=False, code_version=code_version(), jobs=jobs)
    _echo(*summary(ctx, outcomes), *(path for o in outcomes for path in o.files), *extra)


@report.command(name="study")
@click.argument("study_name", metavar="[NAME]", required=False)
@click.option("--out", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Output folder. Default: reports/NAME/; without NAME, OUT/<study>/ for each study "
                   "(OUT: reports).")
@_options(*_STATISTICS)
def per_study(study_name, out_dir, db_url, run_root, **statistics):
    """Per study NAME (default: every study), learning curves and a table of final returns with IQM and 95%
    CIs, with the study's own artifacts (e.g. the fidelity verdict)."""
    from study.errors import ConfigError
    from study.names import study_name_problem
    from study.read import study_data
    from study.reports.studies import study_report

    ctx = _context(db_url, run_root, **statistics)
    known = ctx.store.studies()
    studies = [study_name] if study_name else known
    if not studies:
        raise click.ClickException(f"no studies in {ctx.store.url}: run `study launch GRID` first")
    if study_name and study_name not in known:  # said before anything else is printed
        raise ConfigError(f"no study {study_name!r} in {ctx.store.url}; studies there: {', '.join(known) or '(none)'}")
    click.echo("what counts: " + study_data.POLICY_LINE)
    for name in studies:
        problem = study_name_problem(name)
        if problem:  # a name from the database becomes a folder: the one rule, wherever it came from
            click.echo(f"warning: study {name!r} in {ctx.store.url} not reported: {problem}", err=True)
            continue
        # one study: into --out itself; every study: each into a folder of its own, never over another's
        out = out_dir if study_name and out_dir else Path(out_dir or "reports") / name
        paths, lines = study_report(ctx, name, out)  # with its own artifacts, e.g. the fidelity verdict
        _echo(*lines, *paths)


@report.command()
@click.argument("study_name", metavar="STUDY")
@click.argument("cells", metavar="CELL_A CELL_B", nargs=2)
@_OUT
@_options(*_STATISTICS)
def compare(study_name, cells, out_dir, db_url, run_root, **statistics):
    """IQMs, performance profiles and probability of improvement of two cells (by their labels) of STUDY."""
    from study.reports.compare import compare as compare_cells

    ctx = _context(db_url, run_root, **statistics)
    _echo(*compare_cells(ctx, study_name, *cells, Path(out_dir or f"reports/{study_name}")))


@report.command()
@click.argument("study_name", metavar="STUDY")
@_OUT
@_options(*_STATISTICS)
def aggregate(study_name, out_dir, db_url, run_root, **statistics):
    """rliable's aggregate metrics (median, IQM, mean, optimality gap) with intervals, performance profiles and
    probability of improvement over the baseline, for every cell of STUDY."""
    from study.reports import aggregate as aggregates

    ctx = _context(db_url, run_root, **statistics)
    _echo(*aggregates.write(ctx, study_name, Path(out_dir or f"reports/{study_name}")))


@report.command(name="list")
@click.option("--study", "study_name", default=None, metavar="NAME",
              help="Count the runs of this study for every artifact. Default: each artifact's own study.")
@_options()
def list_artifacts(study_name, db_url, run_root):
    """List every artifact, the study it is drawn from, what data it needs and how much is there."""
    from study.reports import catalogue
    from study.reports.build import listing
    from study.reports.formats import to_markdown

    ctx = _context(db_url, run_root, study_name)
    click.echo(to_markdown(listing(ctx, list(catalogue.load_all().values()))))


@report.command()
@click.option("--finding", type=click.IntRange(1, 4), default=None, metavar="1..4",
              help="Print the claims of this finding first.")
@_LEVEL
@click.option("--reps", default=DEFAULT_REPS, show_default=True, type=click.IntRange(min=100),
              help="Bootstrap repetitions for the verdicts' intervals.")
@click.option("--seed", default=0, show_default=True, type=int,
              help="Seed of the bootstrap: the same database and seed give the same verdicts.")
@_options()
def claims(finding, level, reps, seed, db_url, run_root):
    """Print the verdict on every claim of the paper (HOLDS, CONTRADICTED, UNDECIDED, MISSING) with its effect
    and interval, per claim and per part; then your claims: the paper's rules on the ops of your plugins."""
    store = Store(resolve_db(db_url))
    sync_first(store, run_root)
    _verdicts(store, finding, level, reps, seed)


def _echo(*lines) -> None:
    for line in lines:
        click.echo(str(line))


def _verdicts(store, finding, level, reps, seed):
    from study.read.claim_verdicts import StoreSource, verdicts
    from study.read.user_claims import every_claim
    from study.reports.verdicts import lines

    source = StoreSource(store)
    by_claim, by_part = verdicts(source, every_claim(source, finding), level, reps, seed)
    _echo(*lines(by_claim, by_part, level))


def _everything(ctx, out_dir, jobs, version):
    from study.reports.build import not_drawn, report_all, summary

    done = report_all(ctx, out_dir, version, jobs=jobs)
    for study, files in done.own.items():
        click.echo(f"your study {study}: " + " ".join(str(f) for f in files))
    _echo(*(line for line in [*done.lines, *summary(ctx, done.outcomes), not_drawn(done.empty)] if line))
    _echo(*(path for o in done.outcomes for path in o.files), *done.index)


report_old.add_old_spellings(report)
COMMANDS = [report]
