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


def partition_memory(partition: str) -> tuple[int | None, str]:
    """Bytes of memory of a node of ``partition`` (empty: the default one), the smallest RealMemory of its nodes
    (``scontrol show partition`` / ``show node``), and where that figure comes from; None where unknown."""
    try:
        text = _run(["scontrol", "show", "partition", "-o", *([partition] if partition else [])],
                    "reading the partition's nodes")
        lines = [line for line in text.splitlines() if line.strip()]
        line = next((ln for ln in lines if partition or "Default=YES" in ln), lines[0] if lines else "")
        name = re.search(r"PartitionName=(\S+)", line)
        nodes = re.search(r"\bNodes=(\S+)", line)
        if not nodes or nodes.group(1) in ("(null)", ""):
            return None, "the Slurm partition's RealMemory (no nodes)"
        hosts = _run(["scontrol", "show", "hostnames", nodes.group(1)], "expanding the partition's nodes").split()
        memory = [m for m in map(_real_memory, hosts[:64]) if m]  # a partition's nodes are alike: 64 is plenty
        where = f"partition {name.group(1) if name else partition or '(default)'} RealMemory"
        return (min(memory), where) if memory else (None, where + " (not set in slurm.conf)")
    except LaunchError:
        return None, "the Slurm partition's RealMemory (scontrol not available)"


def _real_memory(host: str) -> int | None:
    """A node's RealMemory in bytes; None where slurm.conf sets none (Slurm's default, 1)."""
    m = re.search(r"\bRealMemory=(\d+)", _run(["scontrol", "show", "node", "-o", host], "reading a node"))
    return int(m.group(1)) * 1024 * 1024 if m and int(m.group(1)) > 1 else None  # MB (MiB) in Slurm's units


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
