"""The report site: ``index.html``, one self-contained page a co-author can open from ``file://``.

Per artifact: its title, the paper's label and caption, the figure (a link to the full-size PNG) or the
table inline, the runs, seeds and evaluation episodes behind it, its missing cells, and its files. At the
top: the code version, the database and the statistics used, and a banner when any of it is simulated or a
study is not finished. No script, no network: every image is a relative link next to the page.
"""

from __future__ import annotations

import datetime as dt
import html
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

STYLE = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1200px;
     padding:1.5em;color:#222;line-height:1.45}
h1{margin:0 0 .2em}h2{margin:1.6em 0 .2em;font-size:1.25em}h3{margin:1em 0 .2em}
code{background:#f3f3f3;padding:0 .25em;border-radius:3px;overflow-wrap:anywhere}
.meta,.label,.behind,.files{color:#555;font-size:.9em;overflow-wrap:anywhere}
.caption{font-size:.95em;max-width:60em}
.banner{padding:.6em .9em;border-radius:4px;margin:.6em 0}
.banner.simulated{background:#fde7ea;color:#8a0016;border:1px solid #b00020}
.banner.incomplete{background:#fff5d6;color:#6b4e00;border:1px solid #c79a00}
.badge{display:inline-block;padding:0 .5em;border-radius:3px;font-size:.8em;font-weight:600}
.badge.trained{background:#e3f4e6;color:#1b5e20}.badge.simulated{background:#fde7ea;color:#8a0016}
.badge.empty{background:#eee;color:#555}.badge.drawn{background:#e8eefc;color:#1a3d8f}
.badge.progress{background:#fff5d6;color:#6b4e00}
nav ol{columns:2;font-size:.9em}
.artifact{border-top:1px solid #ddd;margin-top:1.5em}
.artifact img{max-width:100%;height:auto;border:1px solid #eee}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.85em}
td,th{padding:2px 8px;text-align:left;border-bottom:1px solid #eee;vertical-align:top}
"""


def write(path: Path, ctx, outcomes: Sequence, *, code_version: str, studies: pd.DataFrame,
          excluded: pd.DataFrame, missing: list[tuple[str, str]],
          progress: Mapping[str, pd.DataFrame] | None = None, own: Mapping[str, Sequence[Path]] | None = None,
          empty: Sequence = ()) -> None:
    """Write the site's page ``path`` (``index.html``) for the rendered ``outcomes``; ``progress``: per unfinished
    study, how far each cell has got (:func:`study.reports.index.progress_tables`); ``own``: the user's own
    studies (study -> its per-study report's files), first; ``empty``: the artifacts not drawn (no runs yet),
    in one line."""
    out_dir = path.parent
    parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'>"
             "<meta name='viewport' content='width=device-width, initial-scale=1'>"
             f"<title>augstudy report</title><style>{STYLE}</style></head><body>",
             "<header><h1>Report</h1>",
             f"<p class='meta'>Code version <code>{_e(code_version)}</code> · database <code>{_e(ctx.store.url)}</code>"
             f" · written {_e(dt.datetime.now().strftime('%Y-%m-%d %H:%M'))}</p>",
             f"<p class='meta'>Statistics: IQM of scores normalised by 1000 (DMC), 95% stratified-bootstrap interval "
             f"({_e(ctx.bootstrap)}, {ctx.reps} repetitions, seed {ctx.seed}); protocol: {_e(ctx.protocol)}.</p>"
             "</header>"]
    parts += _banners(outcomes, studies)
    parts.append(_verdicts(ctx, outcomes, out_dir))
    parts += [_own(study, files, out_dir) for study, files in (own or {}).items()]
    parts.append("<nav><h2>Artifacts</h2><ol>" + "".join(
        f"<li><a href='#{_e(o.artifact.stem)}'>{_e(o.artifact.title)}</a> {_badge(o)}</li>" for o in outcomes)
        + "<li><a href='#aggregates'>rliable's aggregate metrics per study</a></li></ol>"
        + (f"<p class='behind' id='not-drawn'>No runs yet, not drawn ({len(empty)}): "
           + "; ".join(f"{_e(a.title)} (<code>{_e(a.study)}</code>)" for a in empty) + "</p>" if empty else "")
        + "</nav>")
    parts += [_section(o, out_dir) for o in outcomes]
    parts.append(_aggregates(sorted({o.study for o in outcomes if o.study}), out_dir))
    from study.read import study_data

    parts.append("<h2>What counts</h2><ol>" + "".join(f"<li>{_e(p)}</li>" for p in study_data.POLICY) + "</ol>")
    parts.append("<h2>Studies in the database (runs by status)</h2>" + _frame(studies))
    parts.append(_progress(progress or {}))
    parts.append(f"<h2>Excluded runs of the artifacts' studies ({len(excluded)})</h2>" + _frame(excluded))
    parts.append(f"<h2>Missing cells ({len(missing)})</h2>"
                 + ("<ul>" + "".join(f"<li>{_e(s)}: {_e(c)}</li>" for s, c in missing) + "</ul>" if missing
                    else "<p>none</p>"))
    parts.append("</body></html>\n")
    path.write_text("".join(parts), encoding="utf-8")


def _verdicts(ctx, outcomes: Sequence, out_dir: Path) -> str:
    """The verdict panel (:func:`study.reports.verdicts.panel_html`), each claim linked to its figure's PNG."""
    from study.reports import verdicts

    figures = {o.artifact.label: f.relative_to(out_dir).as_posix() for o in outcomes for f in o.files
               if f.suffix == ".png"}
    return verdicts.panel_html(ctx.store, ctx.reps, ctx.seed, figures)


def _own(study: str, files: Sequence[Path], out_dir: Path) -> str:
    """A study of the user's own (no paper artifact draws it): its learning curves and its table's files."""
    body = [f"<section class='artifact' id='study-{_e(study)}'><h2>Your study {_e(study)}</h2>"]
    for f in files:
        if f.suffix == ".png":
            rel = _e(f.relative_to(out_dir).as_posix())
            body.append(f"<p><a href='{rel}' title='full size'><img src='{rel}' alt='{_e(study)}: {_e(f.stem)}'></a></p>")
    links = " ".join(f"<a href='{_e(f.relative_to(out_dir).as_posix())}'>{_e(f.name)}</a>" for f in files)
    return "".join(body) + f"<p class='files'>Files: {links}</p></section>"


def _banners(outcomes: Sequence, studies: pd.DataFrame) -> list[str]:
    out = []
    simulated = [o.artifact.title for o in outcomes if o.simulated]
    if simulated:
        from study.reports.render import SIMULATED

        out.append(f"<p class='banner simulated' id='simulated'><b>{_e(SIMULATED)}.</b> {len(simulated)} of the "
                   f"{len(outcomes)} artifacts are drawn from simulated runs (study.job.simulate), not results of "
                   "training: they rehearse the reports, they are not findings.</p>")
    shown = {o.study for o in outcomes if o.study}
    unfinished = []
    if len(studies) and "study" in studies:
        for row in studies.to_dict("records"):
            total = sum(v for k, v in row.items() if k != "study")
            if row["study"] in shown and row.get("done", 0) < total:
                unfinished.append(f"{row['study']} ({row.get('done', 0):,} of {total:,} runs done)")
    if unfinished:
        out.append("<p class='banner incomplete' id='incomplete'><b>Incomplete.</b> Not every run of these studies "
                   f"has finished, so their artifacts may change: {_e(', '.join(unfinished))}. Curves draw the "
                   "unfinished runs so far, marked in progress; scores count done runs only. "
                   "<a href='#progress'>How far each cell has got</a>.</p>")
    return out


def _progress(progress: Mapping[str, pd.DataFrame]) -> str:
    """Per unfinished study, its cells' runs done and frames done (the index's Progress section)."""
    body = [f"<h2 id='progress'>Progress of the unfinished studies ({len(progress)})</h2>"]
    body += [f"<h3>{_e(study)}</h3>" + _frame(table) for study, table in progress.items()]
    return "".join(body) if progress else body[0] + "<p>none</p>"


def _badge(o) -> str:
    if not o.has_data:
        return "<span class='badge empty'>no runs yet</span>"
    progress = " <span class='badge progress'>in progress</span>" if o.in_progress else ""  # simulated or not
    if o.simulated:
        return "<span class='badge simulated'>simulated</span>" + progress
    if not o.study:
        return "<span class='badge drawn'>illustration</span>"
    return "<span class='badge trained'>trained</span>" + progress


def _section(o, out_dir: Path) -> str:
    art = o.artifact
    where = " · ".join(x for x in (f"label <code>{_e(art.label)}</code>",
                                   f"study <code>{_e(o.study)}</code>" if o.study else "",
                                   f"finding {art.finding}" if art.finding else "") if x)
    body = [f"<section class='artifact' id='{_e(art.stem)}'><h2>{_e(art.title)} {_badge(o)}</h2>",
            f"<p class='label'>{where}</p>"]
    if art.caption:
        body.append(f"<p class='caption'>{_e(art.caption)}</p>")
    for f in o.files:
        if f.suffix == ".png":
            rel = _e(str(f.relative_to(out_dir)))
            body.append(f"<p><a href='{rel}' title='full size'><img src='{rel}' alt='{_e(art.title)}'></a></p>")
    if o.table is not None:
        body.append(_table(o.table))
    if o.study:
        body.append(f"<p class='behind'>Behind it: {o.runs:,} runs, {o.seeds:,} seeds, {o.episodes:,} evaluation "
                    f"episodes" + (f"; missing cells: {_e(', '.join(o.missing_cells))}" if o.missing_cells else "")
                    + f". Needs: {_e(art.needs)}.</p>")
    links = " ".join(f"<a href='{_e(str(f.relative_to(out_dir)))}'>{_e(f.suffix[1:])}</a>" for f in o.files)
    body.append(f"<p class='files'>Files: {links}</p></section>")
    return "".join(body)


AGGREGATE = "aggregate.png"
"""What ``study report aggregate S --out DIR/S`` writes beside the index in ``DIR``."""


def _aggregates(studies: Sequence[str], out_dir: Path) -> str:
    """rliable's aggregate figure of each study, where ``study report aggregate`` has written one beside the
    page (it bootstraps every cell, minutes per large study, so ``study report paper`` does not draw it), with
    its date; for the others, the command that draws it."""
    body = ["<section class='artifact' id='aggregates'><h2>rliable's aggregate metrics per study</h2>"
            "<p class='caption'>Median, IQM, mean and optimality gap with 95% intervals, performance profiles and "
            "each cell's probability of improvement over w/o DA, for every cell of a study.</p>"]
    for study in studies:
        png = out_dir / study / AGGREGATE
        if png.is_file():
            rel = _e(png.relative_to(out_dir).as_posix())
            written = dt.datetime.fromtimestamp(png.stat().st_mtime).strftime("%Y-%m-%d %H:%M")
            body.append(f"<h3>{_e(study)}</h3><p class='behind'>drawn {_e(written)}; "
                        f"<a href='{_e((png.parent / 'aggregate.md').relative_to(out_dir).as_posix())}'>table</a></p>"
                        f"<p><a href='{rel}' title='full size'><img src='{rel}' alt='aggregate metrics of "
                        f"{_e(study)}'></a></p>")
        else:
            body.append(f"<p class='behind'>{_e(study)}: not drawn yet: <code>study report aggregate {_e(study)} "
                        f"--out {_e((out_dir / study).as_posix())}</code></p>")
    return "".join(body) + "</section>"


def _table(table) -> str:
    from study.reports.formats import fmt

    display = table.display if table.display is not None else table.frame
    head = "".join(f"<th>{_e(c)}</th>" for c in display.columns)
    rows = []
    for i, row in enumerate(display.itertuples(index=False)):
        cells = []
        for j, v in enumerate(row):
            text = _e(fmt(v))
            bold = table.bold is not None and bool(table.bold.iat[i, j]) and text
            cells.append(f"<td>{f'<b>{text}</b>' if bold else text}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    note = f"<p class='behind'>{_e(table.note)}</p>" if table.note else ""
    return f"<div class='scroll'><table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table></div>{note}"


def _frame(df: pd.DataFrame) -> str:
    if not len(df):
        return "<p>none</p>"
    return "<div class='scroll'>" + df.to_html(index=False, border=0) + "</div>"


def _e(value) -> str:
    return html.escape(str(value), quote=True)
