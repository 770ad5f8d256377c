"""Drawing artifacts into files: figures (PNG, PDF), tables (CSV, Markdown, LaTeX), the index page."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from study.analysis import PROTOCOLS  # noqa: E402
from study.analysis.stats import DEFAULT_REPS  # noqa: E402
from study.reports import data as study_data  # noqa: E402
from study.reports import style  # noqa: E402
from study.reports.registry import Artifact  # noqa: E402
from study.store import reading  # noqa: E402

FLOAT_FORMAT = "%.6g"
NO_RUNS = "no runs yet"
SIMULATED = "SIMULATED DATA (study.simulate): not results of training"
IN_PROGRESS = "IN PROGRESS: unfinished runs drawn up to their latest evaluation"
"""A figure's note when a curve it draws has unfinished runs (data.POLICY: curves are not scores)."""
ILLUSTRATION = "<drawn without runs>"
"""What an artifact that needs no runs (an illustration) returns instead of run ids: ``True``."""
plt.rcParams.update({**style.PRINT_FONTS, "axes.spines.top": False, "axes.spines.right": False,
                     "svg.hashsalt": "augstudy", "axes.titley": 1.0})
# A title's height fixed above its panel: matplotlib's automatic one measures every y axis of the figure at each
# draw (a seventh of a report's time) to dodge tick labels on top, which no figure here has.


@dataclasses.dataclass
class Table:
    frame: pd.DataFrame
    """The numbers (written as CSV)."""
    display: pd.DataFrame | None = None
    """The same table as text for Markdown/LaTeX (default: ``frame`` formatted)."""
    bold: pd.DataFrame | None = None
    """Boolean mask over ``display``: cells set in bold (the best per row)."""
    note: str = ""


@dataclasses.dataclass
class Context:
    store: object
    reps: int = DEFAULT_REPS
    seed: int = 0
    protocol: str = PROTOCOLS[0]
    """episodes (the paper's: IQM over every final-evaluation episode of every seed) or runs (a run's
    score is the mean of its final episodes)."""
    bootstrap: str = "vectorised"
    study_override: str | None = None
    check_text: bool = False
    """Check every figure drawn for text over text or outside it (:mod:`study.reports.text_boxes`; one more
    draw per figure) and say so in its outcome."""
    current: Artifact | None = None
    """The artifact being drawn (its functions read ``ctx.study_name(ctx.current)``)."""
    _cache: dict = dataclasses.field(default_factory=dict)
    _digests: dict = dataclasses.field(default_factory=dict)

    def study_name(self, art: Artifact) -> str | None:
        return self.study_override or art.study

    def studies_of(self, art: Artifact) -> list[str]:
        """The studies ``art`` draws from: its own, then those of its ``also`` the database holds."""
        study = self.study_name(art)
        if study is None:
            return []
        held = set(self.store.studies()) if art.also and not self.study_override else set()
        return [study, *[s for s in art.also if s in held and s != study]]

    def counted(self, art: Artifact) -> pd.DataFrame:
        """The counted runs of every study ``art`` draws from (:meth:`studies_of`), each run once."""
        frames = [self.data(s).counted for s in self.studies_of(art)]
        return pd.concat(frames, ignore_index=True).drop_duplicates("run_id") if frames else self.data(None).counted

    def digest(self, study: str) -> tuple[pd.DataFrame, pd.DataFrame | None]:
        """What the index says of ``study``: its excluded runs and, when a run is not done, how far each cell has
        got (:func:`study.reports.common.progress_table`). Kept apart from :meth:`data` so that a process that
        drew the study hands it back (``_digests``) and the index does not read the study again."""
        if study not in self._digests:
            from study.reports.common import progress_table

            sd = self.data(study)
            self._digests[study] = (sd.excluded, progress_table(sd.runs) if sd.unfinished.any() else None)
        return self._digests[study]

    def data(self, study: str | None) -> study_data.StudyData:
        if study is None:
            return study_data.empty("")
        if study not in self._cache:
            self._cache[study] = study_data.load(self.store, study)
        return self._cache[study]


@dataclasses.dataclass
class Outcome:
    artifact: Artifact
    study: str | None
    files: list[Path]
    runs: int
    seeds: int
    episodes: int
    missing_cells: list[str]
    has_data: bool
    run_ids: frozenset = frozenset()
    """The counted runs behind it."""
    table: Table | None = None
    """A table artifact's table (shown inline on the report site)."""
    simulated: bool = False
    """Some of those runs have simulated results."""
    in_progress: bool = False
    """A curve it draws has unfinished runs (``IN_PROGRESS``)."""
    text_problems: tuple[str, ...] = ()
    """With ``Context.check_text``: the figure's texts that overlap another or leave it."""
    cpu_seconds: float = 0.0
    """CPU time this artifact took (including reading its study, when it was the first to need it)."""


def note_below(fig, text: str, color: str) -> None:
    """Write ``text`` below everything drawn on ``fig``, earlier notes included: no label or legend to cover."""
    lowest = fig.get_tightbbox(fig.canvas.get_renderer()).y0 / fig.get_figheight()  # inches -> figure fraction
    fig.text(0.005, min(lowest, 0.0), text, ha="left", va="top", fontsize=6.5, color=color)


SIMULATED_COLOR, IN_PROGRESS_COLOR = "#b00020", "#8a6100"


def mark_simulated(fig) -> None:
    """Say below ``fig`` that what it shows was simulated."""
    note_below(fig, SIMULATED, SIMULATED_COLOR)


def in_progress(fig) -> bool:
    """Whether a panel of ``fig`` draws a curve of unfinished runs (:func:`study.reports.common.plot_curve`
    marks its panel)."""
    return any(getattr(ax, "augstudy_in_progress", False) for ax in fig.axes)


def mark_in_progress(fig) -> None:
    """Say below ``fig`` (below a simulated mark too) that it draws unfinished runs."""
    note_below(fig, IN_PROGRESS, IN_PROGRESS_COLOR)


def simulated_runs(ctx: Context, study: str | None, run_ids) -> bool:
    """Whether any of ``run_ids`` (runs of ``study``) has simulated results."""
    if not study:
        return False
    runs = ctx.data(study).runs
    return bool(runs.runtime[runs.run_id.isin(set(run_ids))].map(study_data.is_simulated).any())


def no_runs(ax, what: str = "") -> None:
    ax.text(0.5, 0.5, NO_RUNS + (f"\n{what}" if what else ""), ha="center", va="center", fontsize=8,
            color="0.35", transform=ax.transAxes,
            bbox={"boxstyle": "round", "facecolor": "0.95", "edgecolor": "0.6"})


def draw_figure(ctx: Context, art: Artifact):
    """The figure of ``art``, laid out and marked, and the ids of the runs behind it (not saved, not closed)."""
    rows, cols = art.grid
    fig, axes = plt.subplots(rows, cols, figsize=style.print_size(art.paper_width, art.grid, art.panel), squeeze=False)
    result = art.func(ctx, axes)
    used = {ILLUSTRATION} if result is True else set(result or ())
    drawn_in_progress = in_progress(fig)
    if not used and not drawn_in_progress:  # curves of unfinished runs only are still data to show
        for ax in axes.flat:
            if not ax.texts and ax.get_visible():
                no_runs(ax, ctx.study_name(art) and f"study {ctx.study_name(art)!r}")
    style.fit_to_print(axes)
    notes = [(SIMULATED, SIMULATED_COLOR)] if simulated_runs(ctx, ctx.study_name(art), used) else []
    if drawn_in_progress:
        notes.append((IN_PROGRESS, IN_PROGRESS_COLOR))
        used.add(IN_PROGRESS)  # not a run id: nothing counts it; the outcome reads it
    lay_out(fig, art.title, art.label, notes)
    return fig, used


NOTE_IN, LABEL_IN, TITLE_IN = 0.13, 0.11, 0.22
"""Inches of a note line, of the paper's label and of the title (at their print sizes)."""


def lay_out(fig, title: str, label: str = "", notes: list[tuple[str, str]] = (), pad: float = 0.4) -> None:
    """Lay ``fig`` out with every text inside it: the paper's ``label`` in small grey at the top left, the
    ``title`` below it, the panels (tight_layout), any figure legend (:func:`style.figure_legend`) and, at the
    bottom, ``notes`` (text, colour) one a line. The figure grows by the room the label and notes take."""
    old = fig.get_figheight()
    below, label_in = NOTE_IN * len(notes), LABEL_IN if label else 0.0
    height = old + below + label_in
    fig.set_figheight(height)
    for legend in fig.legends:  # the figure legend sits at the bottom: lift it onto the notes
        legend.set_bbox_to_anchor((0.5, below / height), transform=fig.transFigure)
    if label:
        fig.text(0.005, 1 - 0.01 / height, label, ha="left", va="top", fontsize=5.5, color="0.55")
    fig.suptitle(title, y=1 - label_in / height, va="top")
    bottom = (getattr(fig, "augstudy_bottom", 0.0) * old + below) / height
    top = 1 - (TITLE_IN + label_in) / height
    fig.tight_layout(rect=(getattr(fig, "augstudy_left", 0.0), bottom, 1, top), pad=pad)
    for i, (text, color) in enumerate(notes):
        fig.text(0.005, (below - i * NOTE_IN) / height, text, ha="left", va="top", fontsize=6.5, color=color)


def save_figure(fig, path: Path, dpi: int = style.PNG_DPI) -> list[Path]:
    """``path`` as PNG and PDF, cropped to what is drawn (measured once for both formats), and close ``fig``."""
    box = fig.get_tightbbox(fig.canvas.get_renderer()).padded(0.08)
    files = []
    for ext in ("png", "pdf"):
        p = path.with_suffix(f".{ext}")
        fig.savefig(p, dpi=dpi, metadata={"CreationDate": None} if ext == "pdf" else None, bbox_inches=box)
        files.append(p)
    plt.close(fig)
    return files


def _figure(ctx: Context, art: Artifact, path: Path) -> tuple[list[Path], set[str], tuple[str, ...]]:
    fig, used = draw_figure(ctx, art)
    if ctx.check_text:
        from study.reports.text_boxes import text_problems

        problems = tuple(text_problems(fig))
    return save_figure(fig, path), used, problems if ctx.check_text else ()


def fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else FLOAT_FORMAT % v
    return "" if v is None else str(v)


def to_markdown(df: pd.DataFrame, bold: pd.DataFrame | None = None) -> str:
    cells = [[fmt(v) for v in row] for row in df.itertuples(index=False)]
    if bold is not None:
        cells = [[f"**{c}**" if bold.iat[i, j] and c else c for j, c in enumerate(r)] for i, r in enumerate(cells)]
    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "|".join("---" for _ in df.columns) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in cells]) + "\n"


def _tex(s: str) -> str:
    s = str(s)
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#")):
        s = s.replace(a, b)
    return s.replace("±", r"$\pm$")


def to_latex(df: pd.DataFrame, label: str, caption: str, bold: pd.DataFrame | None = None) -> str:
    cells = [[_tex(fmt(v)) for v in row] for row in df.itertuples(index=False)]
    if bold is not None:
        cells = [[rf"\textbf{{{c}}}" if bold.iat[i, j] and c else c for j, c in enumerate(r)]
                 for i, r in enumerate(cells)]
    body = [r"\begin{table}[htbp]", r"\centering", rf"\caption{{{_tex(caption)}}}", rf"\label{{{label}}}",
            r"\begin{tabular}{l" + "c" * (len(df.columns) - 1) + "}", r"\toprule",
            " & ".join(_tex(c) for c in df.columns) + r" \\", r"\midrule"]
    body += [" & ".join(r) + r" \\" for r in cells]
    body += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(body) + "\n"


def _table(ctx: Context, art: Artifact, path: Path) -> tuple[list[Path], set[str], Table]:
    table, result = art.func(ctx)
    used = {ILLUSTRATION} if result is True else set(result or ())
    display = table.display if table.display is not None else table.frame
    csv, md, tex = path.with_suffix(".csv"), path.with_suffix(".md"), path.with_suffix(".tex")
    table.frame.to_csv(csv, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    head = [f"# {art.label}", ""]
    if simulated_runs(ctx, ctx.study_name(art), used):
        head += [f"**{SIMULATED}**", ""]
    if not used and art.study:
        head += [f"**{NO_RUNS}** (study `{ctx.study_name(art)}`): only reference values are shown.", ""]
    if table.note:
        head += [table.note, ""]
    md.write_text("\n".join(head) + "\n" + to_markdown(display, table.bold))
    tex.write_text(to_latex(display, art.label, table.note or art.needs, table.bold))
    return [csv, md, tex], used, table


def render(ctx: Context, art: Artifact, out_dir: Path) -> Outcome:
    start = time.process_time()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / art.stem
    ctx.current = art
    table, problems = None, ()
    if art.kind == "figure":
        files, used, problems = _figure(ctx, art, path)
    else:
        files, used, table = _table(ctx, art, path)
    study = ctx.study_name(art)
    sd = ctx.data(study)
    counted = ctx.counted(art)
    behind = counted[counted.run_id.isin(used)]
    curves = pd.concat([sd.curves, *[ctx.data(s).curves for s in ctx.studies_of(art)[1:]]], ignore_index=True)
    curves = curves.drop_duplicates(["run_id", "frame"])
    episodes = int(curves[curves.run_id.isin(used)].episodes.sum()) if len(behind) else 0
    return Outcome(art, study, files, runs=len(behind), seeds=behind.seed.nunique(), episodes=episodes,
                   missing_cells=sd.missing_cells() if study else [], has_data=bool(used),
                   run_ids=frozenset(behind.run_id), simulated=simulated_runs(ctx, study, behind.run_id),
                   cpu_seconds=time.process_time() - start, table=table, in_progress=IN_PROGRESS in used,
                   text_problems=problems)


def exclusions(ctx: Context, studies: Iterable[str]) -> pd.DataFrame:
    frames = [ctx.digest(s)[0].assign(study=s) for s in sorted(set(studies))]
    frames = [f for f in frames if len(f)]
    cols = ["study", "cell", "task", "seed", "run_id", "reason"]
    return pd.concat(frames)[cols].reset_index(drop=True) if frames else pd.DataFrame(columns=cols)


def write_index(ctx: Context, outcomes: list[Outcome], out_dir: Path, code_version: str,
                own: dict[str, list[Path]] | None = None, empty: list[Artifact] = ()) -> list[Path]:
    """index.md and index.html of ``outcomes``; first the user's ``own`` studies (study -> its per-study report's
    files), and after the artifacts drawn, one line naming the ``empty`` ones (no runs yet, not drawn)."""
    rows = [{"artifact": o.artifact.label, "kind": o.artifact.kind, "study": o.study or "-",
             "finding": o.artifact.finding or "", "status": "ok" if o.has_data else NO_RUNS,
             "runs": o.runs, "seeds": o.seeds, "eval episodes": o.episodes,
             "missing cells": len(o.missing_cells),
             "files": " ".join(str(f.relative_to(out_dir)) for f in o.files)} for o in outcomes]
    index = pd.DataFrame(rows)
    excluded = exclusions(ctx, [o.study for o in outcomes if o.study])
    missing = sorted({(o.study, c) for o in outcomes for c in o.missing_cells})
    settings = (f"Code version: `{code_version}`. Database: `{ctx.store.url}`. Statistics: IQM of scores "
                f"normalised by 1000 (DMC), 95% stratified-bootstrap interval ({ctx.bootstrap}, {ctx.reps} "
                f"repetitions, seed {ctx.seed}); protocol: {ctx.protocol}.")
    simulated = any(o.simulated for o in outcomes)
    banner = [f"**{SIMULATED}**: artifacts marked simulated below are drawn from simulated runs.", ""] \
        if simulated else []
    index.insert(5, "data", [("simulated" if o.simulated else ("trained" if o.has_data and o.study else ""))
                             + (", in progress" if o.in_progress else "") for o in outcomes])
    md = ["# Report index", "", *banner, settings, ""]
    if own:
        md += [f"## Your studies ({len(own)})", ""]
        md += [f"- {s}: " + ", ".join(f"[{p.name}]({p.relative_to(out_dir).as_posix()})" for p in files)
               for s, files in own.items()] + [""]
    md += ["## Artifacts", "", to_markdown(index) if len(index) else "none drawn\n"]
    if empty:
        md += [f"No runs yet, not drawn ({len(empty)}): " + "; ".join(f"{a.label} (`{a.study}`)" for a in empty), ""]
    md += ["## What counts", ""]
    md += [f"{i}. {p}" for i, p in enumerate(study_data.POLICY, 1)]
    studies = reading.status_counts(ctx.store).pivot_table(index="study", columns="status", values="runs", aggfunc="sum",
                                                    fill_value=0)
    md += ["", "## Studies in the database (runs by status)", ""]
    md += [to_markdown(studies.reset_index()) if len(studies) else "none"]
    progress = progress_tables(ctx, [o.study for o in outcomes if o.study])
    md += ["", f"## Progress of the unfinished studies ({len(progress)})", ""]
    md += [part for s, table in progress.items() for part in (f"### {s}", "", to_markdown(table))] or ["none"]
    md += ["", f"## Excluded runs of the artifacts' studies ({len(excluded)})", ""]
    md += [to_markdown(excluded) if len(excluded) else "none", "", f"## Missing cells ({len(missing)})", ""]
    md += [f"- {s}: {c}" for s, c in missing] or ["none"]
    md_path, html_path = out_dir / "index.md", out_dir / "index.html"
    md_path.write_text("\n".join(md) + "\n")

    from study.reports import site

    site.write(html_path, ctx, outcomes, code_version=code_version, studies=studies.reset_index(),
               excluded=excluded, missing=missing, progress=progress, own=own, empty=empty)
    return [md_path, html_path]


def progress_tables(ctx: Context, studies: Iterable[str]) -> dict[str, pd.DataFrame]:
    """Per study of ``studies`` with a run not done: how far each of its cells has got
    (:func:`study.reports.common.progress_table`)."""
    tables = {s: ctx.digest(s)[1] for s in sorted(set(studies))}
    return {s: table for s, table in tables.items() if table is not None}
