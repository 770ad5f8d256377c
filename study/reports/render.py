"""Drawing artifacts into files: figures (PNG, PDF), tables (CSV, Markdown, LaTeX), the index page."""

from __future__ import annotations

import contextlib
import dataclasses
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.layout_engine import ConstrainedLayoutEngine  # noqa: E402

from study.read import PROTOCOLS, study_data  # noqa: E402
from study.read.stats import DEFAULT_REPS  # noqa: E402
from study.reports import style  # noqa: E402
from study.reports.artifact import Artifact  # noqa: E402
from study.reports.formats import FLOAT_FORMAT, to_latex, to_markdown  # noqa: E402

NO_RUNS = "no runs yet"
SIMULATED = "SIMULATED DATA (simulator): not results of training"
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
    text_found: dict = dataclasses.field(default_factory=dict)
    """With ``check_text``: a figure's path (no suffix) -> its texts that overlap another or leave it, for the
    figures saved with :func:`save_checked` (the per-study, aggregate and compare figures)."""
    worker_cpu: dict = dataclasses.field(default_factory=dict)
    """pid -> CPU seconds of each worker process that drew artifacts for this context (:func:`build.build`)."""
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
        got (:func:`study.reports.progress.progress_table`). Kept apart from :meth:`data` so that a process that
        drew the study hands it back (``_digests``) and the index does not read the study again."""
        if study not in self._digests:
            from study.reports.progress import progress_table

            data = self.data(study)
            self._digests[study] = (data.excluded, progress_table(data.runs) if data.unfinished.any() else None)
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


SIMULATED_COLOR, IN_PROGRESS_COLOR = "#b00020", "#8a6100"


def in_progress(fig) -> bool:
    """Whether a panel of ``fig`` draws a curve of unfinished runs (:func:`study.reports.curves.plot_curve`
    marks its panel)."""
    return any(getattr(ax, "augstudy_in_progress", False) for ax in fig.axes)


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


@contextlib.contextmanager
def _measured_once(axes):
    """Each panel's extent measured once while the block runs: tight_layout given a rect measures every panel
    twice (a second pass for the rect's margins) with nothing moved between, a fifth of a figure's time."""
    for ax in axes:
        measured: dict = {}

        def once(*args, _ax=ax, _measured=measured, **kwargs):
            key = (tuple(map(id, args)), tuple(sorted((k, id(v)) for k, v in kwargs.items())))
            if key not in _measured:
                _measured[key] = type(_ax).get_tightbbox(_ax, *args, **kwargs)
            return _measured[key]

        ax.get_tightbbox = once
    try:
        yield
    finally:
        for ax in axes:
            del ax.get_tightbbox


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
    heading = fig.suptitle(title, y=1 - label_in / height, va="top")
    bottom = (getattr(fig, "augstudy_bottom", 0.0) * old + below) / height
    rect = (getattr(fig, "augstudy_left", 0.0), bottom, 1, 1 - (TITLE_IN + label_in) / height)
    engine = fig.get_layout_engine()
    if isinstance(engine, ConstrainedLayoutEngine):  # subfigures (tight_layout lays out one grid of panels)
        heading.set_in_layout(False)  # its room is the rect's
        engine.set(rect=(rect[0], rect[1], rect[2] - rect[0], rect[3] - rect[1]))  # left, bottom, width, height
        engine.execute(fig)
        fig.set_layout_engine("none")  # laid out once: not again at each draw
        heading.set_in_layout(True)  # in the crop of save_figure
    else:
        with _measured_once(fig.axes):
            fig.tight_layout(rect=rect, pad=pad)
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


def save_checked(ctx: Context, fig, path: Path, dpi: int = style.PNG_DPI) -> list[Path]:
    """:func:`save_figure`, with ``ctx.check_text`` its text problems measured first (``ctx.text_found``)."""
    if ctx.check_text:
        from study.reports.text_boxes import text_problems

        ctx.text_found[str(path)] = tuple(text_problems(fig))
    return save_figure(fig, path, dpi)


def _figure(ctx: Context, art: Artifact, path: Path) -> tuple[list[Path], set[str], tuple[str, ...]]:
    fig, used = draw_figure(ctx, art)
    if ctx.check_text:
        from study.reports.text_boxes import text_problems

        problems = tuple(text_problems(fig))
    return save_figure(fig, path), used, problems if ctx.check_text else ()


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
    data = ctx.data(study)
    counted = ctx.counted(art)
    behind = counted[counted.run_id.isin(used)]
    curves = pd.concat([data.curves, *[ctx.data(s).curves for s in ctx.studies_of(art)[1:]]], ignore_index=True)
    curves = curves.drop_duplicates(["run_id", "frame"])
    episodes = int(curves[curves.run_id.isin(used)].episodes.sum()) if len(behind) else 0
    return Outcome(art, study, files, runs=len(behind), seeds=behind.seed.nunique(), episodes=episodes,
                   missing_cells=data.missing_cells() if study else [], has_data=bool(used),
                   run_ids=frozenset(behind.run_id), simulated=simulated_runs(ctx, study, behind.run_id),
                   cpu_seconds=time.process_time() - start, table=table, in_progress=IN_PROGRESS in used,
                   text_problems=problems)
