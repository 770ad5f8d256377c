"""Is a run still executing somewhere? The rules a launcher plans by and ``study status`` recovers by, kept
apart from the launcher so that ``status`` reads them without importing torch or submitit.

A run is still running when a launcher's claim on it holds (renewed by its job's heartbeat), when Slurm still
holds its job, or, for a run never claimed (an older launcher's), when its pid is alive on this host or it
ran on another host with no scheduler to ask. Everything else not done is dead: marked preempted, to be
launched again (it resumes from its latest checkpoint). A run still pending whose Slurm job the scheduler no
longer holds never started: its job died before the run's first record (a broken node, a job killed before
Python ran), so it is marked failed with how the job ended and its log, for ``study retry --failed``.
"""

from __future__ import annotations

import os
import shutil
import socket

from study.errors import LaunchError
from study.store import Store, reading

TOKEN_HOST_CHARS = 38
"""How much of the host name a claim token ``host:pid:random`` keeps: with a pid of up to 7 digits and 16 random
hex digits it fits the 64 characters of runs.lease_owner and runs.claim whatever the host is called."""


def claim_token(host: str, pid: int, random_hex: str) -> str:
    return f"{host[:TOKEN_HOST_CHARS]}:{pid}:{random_hex[:16]}"


def _alive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def plan(store: Store, run_ids: list[str]) -> tuple[list[str], list[str], int]:
    """Split runs into (to launch, still running, done); mark dead 'running' runs preempted, and pending runs
    whose Slurm job ended without a record failed (:func:`sweep`)."""
    todo, running, done, _ = sweep(store, run_ids)
    return todo, running, done


def sweep(store: Store, run_ids: list[str]) -> tuple[list[str], list[str], int, list[str]]:
    """:func:`plan`'s split, and the runs it marked (preempted or failed).

    Still running: claimed by a launcher whose lease holds (renewed by its jobs' heartbeats), held by
    Slurm (queued, running or requeued), or, for a run that was never claimed (an older launcher's),
    alive on this host (pid) or on another host with no scheduler to ask. A claim whose launcher is gone
    lapses at once unless its job still runs here (a lease holds while the job beats). A claimed run whose
    lease lapsed is dead whatever its pid says (the pid may be another process's now). Everything else not
    done is launched (and resumes); :func:`claim` then takes it.
    """
    states = store.run_states(run_ids)
    host = socket.gethostname()
    job_ids = [s["job_id"] for s in states.values() if s["job_id"] and s["status"] != "done"]
    scheduled = _slurm_active(job_ids)
    todo, running, done, dead, unstarted = [], [], 0, [], []
    _release_orphaned(store, states, host)
    for rid in run_ids:
        state = states[rid]
        if state["status"] == "done":
            done += 1
        elif _held(state, host, scheduled):
            running.append(rid)
        else:
            if state["status"] == "running":
                dead.append(rid)
            elif state["status"] == "pending" and state["job_id"]:  # not held: the scheduler answered
                unstarted.append(rid)
            todo.append(rid)
    if dead:
        store.mark(dead, "preempted", error="its process died before it finished")
    if unstarted:
        _fail_unstarted(store, {rid: states[rid] for rid in unstarted})
    return todo, running, done, dead + unstarted


def _release_orphaned(store: Store, states: dict[str, dict], host: str) -> None:
    """Release a killed launcher's claims whose job is gone too (``states``: run_states entries): they lapse now."""
    orphaned: dict[str, list[str]] = {}
    for rid, s in states.items():
        if s["leased"] and _owner_gone(s["leased"], host) and not _job_alive_here(s, host):
            orphaned.setdefault(s["leased"], []).append(rid)
    for owner, rids in orphaned.items():
        store.release(owner, rids)


def _fail_unstarted(store: Store, states: dict[str, dict]) -> None:
    """Mark failed the pending runs (``{run_id: run_states entry}``) whose Slurm job ended without any record of
    theirs, each with how the job ended (Slurm's accounting) and its error log."""
    from study.launch import slurm

    ended = slurm.ended_states(sorted({s["job_id"] for s in states.values()}))
    for rid, state in states.items():
        how = ended.get(state["job_id"], "not in Slurm's accounting")
        log = state["log_path"] or "not recorded"
        if log.endswith("_log.out"):  # submitit's stdout; the stack of what killed the job is in its stderr
            log = log[: -len("_log.out")] + "_log.err"
        store.mark([rid], "failed", error=f"its Slurm job {state['job_id']} ended ({how}) before the run wrote any "
                                          f"record; see the job's log {log}")


def recover(store: Store, study: str | None = None) -> list[str]:
    """Mark the study's 'running' runs whose process is gone preempted (by :func:`plan`'s rule: a lapsed
    claim, a dead pid on this host, a Slurm job the scheduler no longer holds), and its pending runs whose Slurm
    job ended without a record failed, so that ``study status`` shows them as they are and ``study retry
    --preempted`` / ``--failed`` runs them again. Returns the ids it marked."""
    candidates = reading.run_ids(store, study, status="running") + reading.run_ids(store, study, status="pending")
    if not candidates:
        return []
    return sweep(store, candidates)[3]


def _held(state: dict, host: str, scheduled: set[str] | None) -> bool:
    """Is this unfinished run still executing (or queued) somewhere? ``job_id`` is set for Slurm jobs only."""
    dead_here = state["status"] == "running" and state["host"] == host and not _alive(state["pid"])
    if state["leased"] and not dead_here and (not _owner_gone(state["leased"], host) or _job_alive_here(state, host)):
        return True  # the claim holds (its job beats), even where the launcher that took it was killed
    if state["job_id"]:
        # No scheduler reachable from here: assume Slurm still holds it rather than run it twice.
        return scheduled is None or state["job_id"] in scheduled
    if state["status"] != "running":
        return False
    if state["claimed"]:
        return False  # claimed, and no heartbeat for a lease's length: its process is gone
    return not (state["host"] == host and not _alive(state["pid"]))


def _job_alive_here(state: dict, host: str) -> bool:
    """Whether the run's job runs on this host now (its pid lives): a claim it renews is never released, whatever
    became of the launcher that took it (killed alone, its controller and job live on)."""
    return state["status"] == "running" and state["host"] == host and _alive(state["pid"])


def _owner_gone(owner: str, host: str) -> bool:
    """Whether the launcher that took a lease (token ``host:pid:random``) is known to be gone: it ran on
    this host and its process is dead. Its claims lapse at once instead of after LEASE_SECONDS."""
    parts = owner.rsplit(":", 2)
    if len(parts) != 3 or not parts[1].isdigit():
        return False
    return parts[0] == host[:TOKEN_HOST_CHARS] and not _alive(int(parts[1]))


def _slurm_active(job_ids: list[str]) -> set[str] | None:
    """Job ids Slurm still holds; None when no Slurm is reachable from here (or no job id to ask about)."""
    if not job_ids or shutil.which("squeue") is None:
        return set() if not job_ids else None
    from study.launch import slurm

    try:
        return slurm.active_jobs(job_ids)
    except LaunchError:
        return None
