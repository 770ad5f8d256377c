"""Drawing a selection of artifacts, and ``--list``: what exists and how much data stands behind it."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

from study.read import study_data
from study.reports import catalogue
from study.reports.artifact import Artifact
from study.reports.index import exclusions, write_index
from study.reports.render import SIMULATED, Context, Outcome, render
from study.store import reading


def out_dir_for(ctx: Context, art: Artifact, out: str | None) -> Path:
    """``--out DIR`` puts every file in DIR; by default each artifact goes to reports/<its study>/."""
    if out:
        return Path(out)
    return Path("reports") / (ctx.study_name(art) or "illustrations")


_worker: dict = {}


def _init(options: dict) -> None:
    from study.store import Store

    _worker["ctx"] = Context(Store(options.pop("url")), **options)


def _draw(task: tuple[list[str], str | None]) -> tuple[list[Outcome], dict, tuple[int, float]]:
    """The outcomes of ``task``'s artifacts, the digests of the studies they drew (the index's, so that the
    parent does not read them again) and this worker's pid and CPU seconds so far."""
    labels, out = task
    ctx, arts = _worker["ctx"], catalogue.load_all()
    # Functions stay in the worker; labels travel back.
    outcomes = [dataclasses.replace(render(ctx, arts[label], out_dir_for(ctx, arts[label], out)), artifact=label)
                for label in labels]
    digests = {s: ctx.digest(s) for s in {o.study for o in outcomes if o.study}}
    return outcomes, digests, (os.getpid(), time.process_time())


def _workers_context():
    """Processes forked from a fresh server process that imported the artifacts once (not fork: the parent may
    hold threads; not spawn: each worker would import matplotlib, pandas, torch and every artifact again, a tenth
    of a report's CPU time). The server lives until this process ends, for the next report too."""
    context = mp.get_context("forkserver")
    context.set_forkserver_preload(["study.reports.catalogue"])  # read when the server starts, its first use
    return context


def build(ctx: Context, artifacts: list[Artifact], out: str | None, index: bool, code_version: str,
          jobs: int = 1) -> tuple[list[Outcome], list[Path]]:
    """Render ``artifacts``; with ``jobs`` > 1 in that many worker processes (figures are CPU-bound).

    Work is handed out a study at a time (largest first) so that each study is read by one process.
    """
    if jobs > 1 and len(artifacts) > 1:
        options = {"url": ctx.store.url, "reps": ctx.reps, "seed": ctx.seed, "protocol": ctx.protocol,
                   "bootstrap": ctx.bootstrap, "study_override": ctx.study_override, "check_text": ctx.check_text}
        groups: dict[str, list[str]] = {}
        for a in artifacts:
            groups.setdefault(ctx.study_name(a) or "", []).append(a.label)
        tasks = [(labels, out) for labels in sorted(groups.values(), key=len, reverse=True)]
        with ProcessPoolExecutor(jobs, mp_context=_workers_context(), initializer=_init,
                                 initargs=(options,)) as pool:
            done = {}
            for batch, digests, (pid, cpu) in pool.map(_draw, tasks):
                done.update({o.artifact: o for o in batch})
                ctx._digests.update(digests)
                ctx.worker_cpu[pid] = max(cpu, ctx.worker_cpu.get(pid, 0.0))
        outcomes = [dataclasses.replace(done[a.label], artifact=a) for a in artifacts]
    else:
        outcomes = [render(ctx, art, out_dir_for(ctx, art, out)) for art in artifacts]
    extra = write_index(ctx, outcomes, Path(out or "reports"), code_version) if index else []
    return outcomes, extra


def own_studies(ctx: Context, artifacts: list[Artifact]) -> list[str]:
    """The studies of the database that no paper artifact draws (a user's own grids): ``--all`` leads with them."""
    paper = {s for a in artifacts for s in (a.study, *a.also) if s}
    return [s for s in ctx.store.studies() if s not in paper]


def without_runs(ctx: Context, artifacts: list[Artifact]) -> list[Artifact]:
    """The artifacts whose studies hold no run past pending (none started: nothing to draw but "no runs yet");
    illustrations need none."""
    counts = reading.status_counts(ctx.store)
    started = set(counts.study[counts.status != "pending"]) if len(counts) else set()
    return [a for a in artifacts if a.study and not started & {ctx.study_name(a), *a.also}]


@dataclasses.dataclass
class Everything:
    """What ``study report paper`` wrote."""

    outcomes: list[Outcome]
    """The paper's artifacts drawn."""
    empty: list[Artifact]
    """The paper's artifacts not drawn: their studies have no runs yet."""
    own: dict[str, list[Path]]
    """A user's own study -> its per-study report's files."""
    lines: list[str]
    """What the own studies' reports say (fidelity verdicts, exclusions)."""
    index: list[Path]


def report_all(ctx: Context, out: str | None, code_version: str, jobs: int = 1) -> Everything:
    """``study report paper``: the per-study report of each of the user's own studies (first), every paper
    artifact whose studies have runs, and the index listing the rest in one line."""
    from study.names import study_name_problem
    from study.reports.studies import study_report

    artifacts = list(catalogue.load_all().values())
    empty = without_runs(ctx, artifacts)
    own, lines = {}, []
    for study in own_studies(ctx, artifacts):
        if study_name_problem(study):  # a name from the database becomes a folder: never one outside --out
            lines.append(f"warning: study {study!r} not reported: {study_name_problem(study)}")
            continue
        own[study], said = study_report(ctx, study, Path(out or "reports") / study)
        lines += said
    skipped = {a.label for a in empty}
    outcomes, _ = build(ctx, [a for a in artifacts if a.label not in skipped], out, index=False,
                        code_version=code_version, jobs=jobs)
    index = write_index(ctx, outcomes, Path(out or "reports"), code_version, own=own, empty=empty)
    return Everything(outcomes, empty, own, lines, index)


def not_drawn(empty: list[Artifact]) -> str:
    """One line for the artifacts ``--all`` did not draw."""
    return (f"no runs yet, not drawn ({len(empty)}): "
            + "; ".join(f"{a.label} [{a.study}]" for a in empty)) if empty else ""


def summary(ctx: Context, outcomes: list[Outcome]) -> list[str]:
    """What the report printed on the terminal: the policy, then what was excluded and why."""
    lines = ["what counts: " + study_data.POLICY_LINE]
    if any(o.simulated for o in outcomes):
        lines.append(SIMULATED + ": the artifacts marked simulated are drawn from simulated runs")
    excluded = exclusions(ctx, [o.study for o in outcomes if o.study])
    if len(excluded):
        counts = excluded.groupby(["study", "reason"]).size().reset_index(name="runs")
        lines += [f"excluded {r.runs} run(s) of {r.study}: {r.reason}" for r in counts.itertuples()]
    else:
        lines.append("excluded: none")
    for o in outcomes:
        state = ("ok" if o.has_data else "no runs yet") + (" (simulated)" if o.simulated else "") + \
            (" (in progress)" if o.in_progress else "")
        lines.append(f"{o.artifact.label} [{o.study or '-'}]: {state}, {o.runs} runs, {o.seeds} seeds, "
                     f"{o.episodes} eval episodes, {len(o.missing_cells)} missing cells")
    return lines


def listing(ctx: Context, artifacts: list[Artifact]) -> pd.DataFrame:
    """Per artifact: its study and, among the runs its declaration selects, how many count and how many cells
    have data (the numbers behind the figure once it is drawn)."""
    from study.reports.selection import declared

    rows = []
    for a in artifacts:
        study = ctx.study_name(a)
        data = ctx.data(study)
        drawn = [ctx.data(s) for s in ctx.studies_of(a)]
        mine = (pd.concat([d.runs[declared(a, d)] for d in drawn], ignore_index=True).drop_duplicates("run_id")
                if study else data.runs)
        counted = mine[mine.counted]
        rows.append({"artifact": a.label, "kind": a.kind, "finding": a.finding or "", "study": study or "-",
                     "runs (counted/all)": f"{len(counted)}/{len(mine)}" if study else "-",
                     "cells (with data/all)": f"{counted.cell.nunique()}/{mine.cell.nunique()}" if study else "-",
                     "needs": a.needs})
    return pd.DataFrame(rows)
