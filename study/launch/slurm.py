"""The Slurm side of the launcher: job arrays through submitit, the scheduler's view of submitted runs.

Arrays are chunked to the cluster's MaxArraySize (``scontrol show config``). Each array element is
one :class:`study.job.runner.RunJob` (or several packed by ``runs_per_job``); submitit pickles it, runs
it on a node and, on USR2 (sent ``signal_delay_s`` before the time limit, or by a preempting
scheduler / ``scancel --signal=USR2``), calls its ``checkpoint()``, which requeues the same job: it
resumes from its run's latest checkpoint. No shell command is built from user input: every call is
an argument list.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Sequence
from pathlib import Path

import submitit

from study.errors import LaunchError
from study.grid import LauncherSettings
from study.job.runner import RunJob
from study.launch import packing

ACTIVE_STATES = ("PENDING", "RUNNING", "REQUEUED", "REQUEUE_HOLD", "REQUEUE_FED", "SUSPENDED", "CONFIGURING",
                 "COMPLETING", "RESIZING", "SIGNALING", "STAGE_OUT", "PREEMPTED")


def _run(argv: list[str], what: str) -> str:
    try:
        out = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    except FileNotFoundError:
        raise LaunchError(f"{what}: {argv[0]} not found; is this a Slurm login node?") from None
    except subprocess.TimeoutExpired:
        raise LaunchError(f"{what}: {argv[0]} did not answer in 60 s") from None
    if out.returncode != 0:
        raise LaunchError(f"{what}: {' '.join(argv)} failed: {out.stderr.strip()}")
    return out.stdout


def max_array_size() -> int:
    """Jobs one array may hold on this cluster (indices 0..MaxArraySize-1)."""
    text = _run(["scontrol", "show", "config"], "reading the cluster's MaxArraySize")
    m = re.search(r"^MaxArraySize\s*=\s*(\d+)", text, re.MULTILINE)
    return int(m.group(1)) if m else 1001  # Slurm's default


def executor(settings: LauncherSettings, folder: Path) -> submitit.AutoExecutor:
    ex = submitit.AutoExecutor(folder=folder, cluster="slurm")
    params: dict = {"timeout_min": settings.timeout_min, "slurm_array_parallelism": settings.array_parallelism,
                    "slurm_signal_delay_s": settings.signal_delay_s, "name": "augstudy"}
    if settings.partition:
        params["slurm_partition"] = settings.partition
    if settings.cpus_per_task:
        params["cpus_per_task"] = settings.cpus_per_task
    if settings.mem_gb:
        params["mem_gb"] = settings.mem_gb
    if settings.gpus_per_node:
        params["gpus_per_node"] = settings.gpus_per_node
    if settings.sbatch:
        params["slurm_additional_parameters"] = {k.replace("-", "_"): v for k, v in settings.sbatch.items()}
    try:
        ex.update_parameters(**params)
    except ValueError as e:  # submitit names the unknown parameter and the valid ones
        raise LaunchError(f"launcher settings: {e}") from None
    return ex


def submit(jobs: Sequence[RunJob], settings: LauncherSettings, folder: Path) -> dict[str, tuple[str, str]]:
    """Submit ``jobs`` as job arrays; return ``{run_id: (scheduler job id, the job's stdout log)}``. Does not
    wait."""
    units = packing.units(jobs, settings.runs_per_job)
    calls = [packing.submission(u) for u in units]  # a pack takes the job's CPUs
    ex = executor(settings, folder)
    size = max_array_size()
    ids: dict[str, str] = {}
    for start in range(0, len(calls), size):
        chunk, chunk_units = calls[start:start + size], units[start:start + size]
        try:
            with ex.batch():
                handles = [ex.submit(c) for c in chunk]
        except Exception as e:  # sbatch refused (partition, limits, ...): say so, nothing half-recorded
            raise LaunchError(f"sbatch refused the array: {e}") from None
        for handle, unit in zip(handles, chunk_units, strict=True):
            for job in unit:
                ids[job.run_id] = (str(handle.job_id), str(handle.paths.stdout))
    return ids


def active_jobs(job_ids: Sequence[str]) -> set[str]:
    """Which of ``job_ids`` (``123_4`` array elements or plain ids) the scheduler still holds."""
    if not job_ids:
        return set()
    out = _run(["squeue", "-h", "-r", "-o", "%i %T"], "listing queued jobs")
    active = {line.split()[0] for line in out.splitlines()
              if len(line.split()) == 2 and line.split()[1] in ACTIVE_STATES}
    return {j for j in job_ids if j in active}


def ended_states(job_ids: Sequence[str]) -> dict[str, str]:
    """How each of ``job_ids`` ended, as Slurm's accounting says (``FAILED, exit code 1:0``); a job it does not
    know (no accounting, or purged) is missing. An element of an array is asked for as ``123_4``."""
    if not job_ids:
        return {}
    try:
        out = _run(["sacct", "-n", "-X", "-P", "-o", "JobID,State,ExitCode", "-j", ",".join(job_ids)],
                   "reading how jobs ended")
    except LaunchError:
        return {}
    states: dict[str, str] = {}
    for line in out.splitlines():  # a requeued job has a line per run of it: the last one is how it ended
        parts = line.split("|")
        if len(parts) == 3 and parts[0] in job_ids:
            states[parts[0]] = f"{parts[1]}, exit code {parts[2]}"
    return states


def cancel(job_ids: Sequence[str]) -> None:
    if job_ids:
        _run(["scancel", *job_ids], "cancelling jobs")
