"""Launching an adaptive study (:mod:`study.launch.adaptive`) in its waves, on any executor.

Where the study stands is read from the database at every step (:func:`current`), so a launcher killed at any
moment loses nothing: started again, on any host, it continues. A local launcher runs each wave in turn. On
Slurm a launcher that waits (the default) submits the current wave, waits for Slurm to finish it (landing its
jobs' journals as it goes), looks, and submits the next; with ``wait=False`` (``study launch --no-wait``) it
submits one wave and returns (launch again once it has ended).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from study.launch.adaptive import Plan, plan
from study.launch.outcomes import LaunchReport, Outcome
from study.read.waves import registered_waves

POLL_FIRST_SECONDS, POLL_GROWTH, POLL_MAX_SECONDS = 1.0, 1.5, 10.0
"""How a waiting launcher polls a submitted wave: after 1 s, then 1.5 times longer each time, at most every 10 s
(each poll lands the journal lines written since the last and asks squeue once: at the paper's 3,370 runs a
stat per journal, well under the 10 s; a wave of a paper grid takes hours)."""


def current(db_url: str, grid, waves: Sequence[int], run_root) -> Plan:
    """The plan of ``grid`` now: registered (a study registered without waves records these), journals landed,
    judged (:func:`study.launch.adaptive.plan`), and its skipped runs stored as such (``Store.skip``: never one
    another launch holds)."""
    from study.store import Store

    store = Store(db_url, migrate=True)
    try:
        store.register(grid)
        if registered_waves(store, grid.name) is None:
            store.amend_grid_text(grid.name, waves_line(waves))
        store.sync(run_root)
        now = plan(store, grid, waves)
        store.skip(now.skipped)
        return now
    finally:
        store.close()


def waves_line(waves: Sequence[int]) -> str:
    """The grid key that ``study launch --adaptive`` adds to a grid (as registered) that has none."""
    return f"adaptive: {{waves: [{', '.join(map(str, waves))}]}}  # study launch --adaptive"


def launch(grid, db_url: str, settings, waves: Sequence[int], *, run_root="runs", console=None,
           progress: bool = True, wait: bool = True):
    """Launch ``grid`` in ``waves``: each wave's runs of the cells still running seeds, then the next look, until
    the last wave is done. On Slurm, with ``wait``, each wave is submitted as the previous one ends; without,
    one wave is submitted. Returns the last wave's :class:`study.launch.outcomes.LaunchReport` (None when nothing
    was left; its ``failed``: runs of a wave that ended without finishing) and the :class:`Plan` it stands at."""
    from study.launch import launcher
    from study.launch.executors import executor_for

    console = console or launcher.launcher_console()
    settings = settings or grid.launcher
    submits, report, said = executor_for(settings).submits, None, set()
    while True:
        now = current(db_url, grid, waves, run_root)
        _say_where(console, grid.name, waves, now, said)
        if now.complete or not now.run:
            return report, now
        report = launcher.launch(grid, db_url, settings, run_root=run_root, console=console, progress=progress,
                                 only=frozenset(now.run))
        if not submits and (not report.ok or report.still_running or not report.launched):
            return report, current(db_url, grid, waves, run_root)
        if submits and not wait:
            return report, current(db_url, grid, waves, run_root)
        if submits:
            unfinished = wait_for_wave(db_url, now.run, run_root, console, f"{grid.name} wave {now.wave + 1}")
            if unfinished:
                return unfinished, current(db_url, grid, waves, run_root)


def _say_where(console, study: str, waves: Sequence[int], now: Plan, said: set) -> None:
    """Each stop decision not said yet, then where the study stands, one line each."""
    from study.console import say

    for line in now.decisions:
        if line not in said:
            say(console, "adaptive ", (study, "bold"), f": {line}")
            said.add(line)
    say(console, "adaptive ", (study, "bold"), f": waves {'/'.join(map(str, waves))} seeds, per-look level "
        f"{now.level:.4g} (Bonferroni over {len(waves)} looks); " + (
            "every wave done" if now.complete else f"wave {now.wave + 1}: {len(now.run)} runs of "
            f"{now.running_cells} cells still running seeds") + f", {len(now.skipped)} runs skipped")


def wait_for_wave(db_url: str, run_ids: Sequence[str], run_root, console, what: str) -> LaunchReport | None:
    """Until no run of ``run_ids`` is held by Slurm or a launcher (the rule of :mod:`study.launch.liveness`),
    landing their journals at each poll. None when every one is done; else a report whose ``failed`` are those
    that are not (a job that died, a run that failed: ``study retry --failed``, then launch again)."""
    from study.console import say
    from study.launch import liveness
    from study.store import Store

    say(console, f"waiting for {what}: {len(run_ids)} runs submitted to Slurm (killed now, nothing is lost: launch "
                 "again)")
    delay = POLL_FIRST_SECONDS
    while True:
        store = Store(db_url)
        try:
            store.sync(run_root)
            _todo, running, _done = liveness.plan(store, list(run_ids))
            if not running:
                states = store.run_states(list(run_ids))
                break
        finally:
            store.close()
        time.sleep(delay)
        delay = min(delay * POLL_GROWTH, POLL_MAX_SECONDS)
    open_ = [rid for rid in run_ids if states[rid]["status"] != "done"]
    if not open_:
        return None
    say(console, (f"{what} ended with {len(open_)} runs not done (study status says why; study retry --failed, "
                  "then launch again)", "yellow"))
    return LaunchReport(total=len(run_ids), already_done=len(run_ids) - len(open_), held=0,
                        outcomes=tuple(Outcome(rid, "failed", error=states[rid]["status"]) for rid in open_))
