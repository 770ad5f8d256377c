"""The report's index: ``index.md`` and the site's ``index.html`` (:mod:`study.reports.site`) of the artifacts
drawn, the studies in the database, their progress, excluded runs and missing cells."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from study.read import study_data
from study.reports import site
from study.reports.artifact import Artifact
from study.reports.formats import to_markdown
from study.reports.render import NO_RUNS, SIMULATED, Context, Outcome
from study.store import reading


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

    site.write(html_path, ctx, outcomes, code_version=code_version, studies=studies.reset_index(),
               excluded=excluded, missing=missing, progress=progress, own=own, empty=empty)
    return [md_path, html_path]


def progress_tables(ctx: Context, studies: Iterable[str]) -> dict[str, pd.DataFrame]:
    """Per study of ``studies`` with a run not done: how far each of its cells has got
    (:func:`study.reports.progress.progress_table`)."""
    tables = {s: ctx.digest(s)[1] for s in sorted(set(studies))}
    return {s: table for s, table in tables.items() if table is not None}
