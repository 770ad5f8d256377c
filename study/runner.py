"""What one job executes: a single run, from its row in the database to its results there.

``RunJob`` is pickled by submitit and called in the job's process (or in-process for debug).
"""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import traceback
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path

from study.store import Store


@cache
def code_version() -> str:
    """``git describe`` of the checkout this code runs from (``-dirty`` if modified), else the package version."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"],
                             cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"augstudy-{version('augstudy')}"
    except PackageNotFoundError:
        return "unknown"


def resolve_device(device: str, index: int = 0) -> str:
    """``auto`` -> ``cuda:<index mod GPUs>`` when CUDA is available, else ``cpu``."""
    import torch

    if device != "auto":
        return device
    if torch.cuda.is_available():
        return f"cuda:{index % torch.cuda.device_count()}"
    return "cpu"


class DatabaseRecorder:
    """The agent's :class:`agent.train.Recorder`, writing to the results database as results come."""

    def __init__(self, store: Store, run_id: str, attempt: int):
        self.store, self.run_id, self.attempt = store, run_id, attempt

    def evaluation(self, frame: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        self.store.record_evaluation(self.run_id, self.attempt, frame, returns, lengths)

    def metrics(self, frame: int, values: Mapping[str, float]) -> None:
        self.store.record_metrics(self.run_id, self.attempt, frame, values)

    def schedule(self, step: int, op: str) -> None:
        self.store.record_schedule(self.run_id, self.attempt, step, op)


@dataclasses.dataclass
class RunJob:
    run_id: str
    db_url: str
    run_dir: str
    device: str = "auto"
    device_index: int = 0
    threads: int = 1
    code_version: str = "unknown"
    checkpointing: bool = True
    """Checkpoint after each evaluation and resume from the latest checkpoint of the current attempt."""

    def __call__(self) -> dict:
        import torch

        from agent import rendering
        from agent.config import RunConfig
        from agent.train import train

        torch.set_num_threads(self.threads)
        device = resolve_device(self.device, self.device_index)
        rendering.configure(gpu=torch.device(device).index if device.startswith("cuda") else None)
        store = Store(self.db_url)
        config = RunConfig.from_dict(store.run_config(self.run_id))
        Path(self.run_dir).mkdir(parents=True, exist_ok=True)
        attempt, checkpoint = self._start(store)
        try:
            summary = train(config, DatabaseRecorder(store, self.run_id, attempt), device=device,
                            checkpoint=checkpoint)
        except BaseException as e:
            # SystemExit: submitit's preemption/timeout handler requeued the job and exits this process.
            status = "preempted" if isinstance(e, (KeyboardInterrupt, SystemExit)) else "failed"
            store.fail_run(self.run_id, attempt, f"{type(e).__name__}: {e}\n{traceback.format_exc()}", status)
            raise
        finally:
            store.close()
        store.finish_run(self.run_id, attempt, frames=summary.frames, wall_seconds=summary.wall_seconds)
        store.close()
        return dataclasses.asdict(summary)


    def _start(self, store: Store):
        """Resume the current attempt from its checkpoint if there is one, else start a new attempt."""
        from agent.checkpoint import Checkpoint

        job_id, log_path = _job_info()
        where = dict(host=socket.gethostname(), pid=os.getpid(), device=resolve_device(self.device, self.device_index),
                     job_id=job_id, code_version=self.code_version, run_dir=self.run_dir, log_path=log_path)
        checkpoint = Checkpoint(Path(self.run_dir) / "checkpoint")
        info = checkpoint.info() if self.checkpointing else None
        state = store.run_states([self.run_id])[self.run_id]
        if info is not None and info.get("attempt") == state["attempt"]:
            attempt = store.resume_run(self.run_id, state["attempt"], frame=info["frame"], step=info["step"], **where)
            print(f"augstudy: run {self.run_id} resumes attempt {attempt} from its checkpoint at frame "
                  f"{info['frame']}", flush=True)
        else:
            checkpoint.clear()  # another attempt's (or none): this attempt starts from scratch
            attempt = store.start_run(self.run_id, **where)
        checkpoint.tag = {"run_id": self.run_id, "attempt": attempt}
        return attempt, (checkpoint if self.checkpointing else None)

    def checkpoint(self, *args, **kwargs):
        """submitit's preemption/timeout hook: requeue this same job; it resumes from its latest checkpoint.

        The run's state is already on disk (checkpoints are taken after every evaluation), so nothing
        is saved here; the run is marked preempted until the requeued job starts it again.
        """
        import submitit

        try:
            store = Store(self.db_url)
            store.mark([self.run_id], "preempted", error="preempted or timed out; requeued to resume")
            store.close()
        except Exception:  # the requeue matters more than the status line
            pass
        return submitit.helpers.DelayedSubmission(self)


def _job_info() -> tuple[str | None, str | None]:
    """Scheduler job id and log file of the submitit job we run in, if any."""
    import submitit

    try:
        env = submitit.JobEnvironment()
        # Only scheduler job ids are recorded: the launcher asks Slurm about them (local ids are pids).
        return (str(env.job_id) if env.cluster == "slurm" else None), str(env.paths.stdout)
    except (RuntimeError, KeyError):  # not inside a submitit job (debug executor, direct call)
        return None, None
