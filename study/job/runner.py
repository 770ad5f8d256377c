"""What one job executes: a single run, from its row in the database to its results in its journal and there.

``RunJob`` is pickled by submitit and called in the job's process (or in-process for debug).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from functools import cache
from pathlib import Path

from study.errors import ClaimLostError, RunClaimedError
from study.job.recorder import JournaledRecorder
from study.store import Store
from study.store.leases import HEARTBEAT_SECONDS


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


class Heartbeat:
    """Renews a launcher's claims every HEARTBEAT_SECONDS from a daemon thread, until :meth:`stop`,
    which drops the claim on the job's own run (done, failed or preempted: it is free to be run again).

    A claim is held or the job stops: each renewal checks that it still hit the job's own row, and
    :meth:`check` (called before every record the job writes) raises :class:`ClaimLostError` once it did
    not. A beat that is late (the process was frozen, e.g. SIGSTOP, past the lease) is made there and then,
    before the record, so a job woken after another launcher took its run writes nothing more."""

    def __init__(self, store: Store, owner: str, run_id: str):
        self.store, self.owner, self.run_id = store, owner, run_id
        self._confirmed = time.monotonic()  # the claim was just taken
        self._lost = threading.Event()
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="augstudy-lease", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stopped.wait(HEARTBEAT_SECONDS):
            with contextlib.suppress(Exception):  # a missed beat is retried; a lapsed lease is recovered later
                self._renew()

    def _renew(self) -> None:
        if self.store.renew_leases(self.owner, run_id=self.run_id):
            self._confirmed = time.monotonic()
        else:
            self._lost.set()

    def check(self) -> None:
        """Raise ClaimLostError if another launcher holds the run now (checked afresh if the beats are late)."""
        if not self._lost.is_set() and time.monotonic() - self._confirmed > 2 * HEARTBEAT_SECONDS:
            with contextlib.suppress(Exception):  # the database unreachable: the claim tokens decide at ingest
                self._renew()
        if self._lost.is_set():
            raise ClaimLostError(f"run {self.run_id} lost its claim (no heartbeat for the lease's length) and "
                                 "is claimed by another launcher now: this job stops and writes nothing more")

    def stop(self) -> None:
        self._stopped.set()
        self._thread.join(timeout=5)
        with contextlib.suppress(Exception):  # a lapsed lease frees the run all the same
            self.store.release(self.owner, [self.run_id])
        self.store.close()


@dataclasses.dataclass
class RunJob:
    run_id: str
    db_url: str
    run_dir: str
    device: str = "auto"
    device_index: int = 0
    threads: int = 1
    code_version: str = "unknown"
    config: dict | None = None
    """The run's resolved RunConfig (to_dict); None: read it from the database."""
    direct_db: bool = True
    """Write results to the database as they come (one machine); False: journal only, ``study sync`` lands them."""
    checkpointing: bool = True
    """Checkpoint after each evaluation and resume from the latest checkpoint of the current attempt."""
    speed: dict = dataclasses.field(default_factory=dict)
    """SpeedConfig settings (the launcher's ``speed``); the defaults for the rest."""
    lease: str | None = None
    """The token of the launcher that claimed this run (``Store.claim``): the job takes the claim again
    before it trains, and stops without running if another launcher holds it; None: no claim to check."""

    from_scratch: bool = False
    """Start a new attempt without reading the run's checkpoint (``study retry --from-scratch``: one that cannot
    be read, truncated or refused, would fail every resume)."""
    database: str | None = None
    """The id of the run's database (``Store.database_id``), written into the journal: a journal-only run
    cannot read it from the database, and ``study sync`` lands a journal only in its own database."""
    tensorboard: bool = False
    """Also write TensorBoard events to ``<run_dir>/tensorboard/`` as it trains (the launcher's ``tensorboard``)."""
    plugins: list = dataclasses.field(default_factory=list)
    """The plugin modules its launcher read from the grid (``agent.plugins.Plugin.to_dict``: module, where its file
    is, its hash): the only ones the job imports, and only those the run's config records, with the same hash."""
    keep: str = "resume"
    """What the run keeps on disk once done (``study.job.retention``, resolved: nothing, policy or resume); the
    launcher resolves its grid's ``launcher.keep``. Everything unless told."""
    _heartbeat: Heartbeat | None = dataclasses.field(default=None, init=False, repr=False, compare=False)
    """The job's claim while it runs (:meth:`_claim`); its recorder checks it before every record."""

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_heartbeat": None}  # a live claim (a thread) never travels with a requeued job

    def __call__(self) -> dict:
        stop_on_sigterm()
        heartbeat = self._claim()
        recorder = None
        try:
            # Journal first, database directly when it can: a locked or unreachable database loses nothing.
            recorder = self._recorder()
            device, config_dict, config, speed, runtime = self._prepare(recorder)
            checkpoint = self._start(recorder, device, config_dict, runtime)
            try:
                summary = self._train(config, recorder, device, checkpoint, speed)
                if checkpoint is not None:  # it wrote its final policy (agent.train)
                    self._record_policy(recorder, summary.frames, config.env.action_repeat)
                recorder.finish(frames=summary.frames, wall_seconds=summary.wall_seconds)
            except BaseException as e:
                recorder.fail(*_failure(e))
                raise
            self._release(recorder)
        finally:
            if recorder is not None:
                recorder.close()
            if heartbeat is not None:
                heartbeat.stop()
        return dataclasses.asdict(summary)

    def _prepare(self, recorder: JournaledRecorder):
        """What can fail before the run's first record: the heavy imports, the device, the rendering backend
        (a frame rendered), the config. A failure here is recorded as the run's, with its reason
        (:meth:`JournaledRecorder.fail_unstarted`), before it is raised: never a run left pending."""
        try:
            from agent.augment import d_banks
            from agent.config import RunConfig, SpeedConfig

            device = self._setup()
            config_dict = self.config or recorder.run_config()
            config = RunConfig.from_dict(config_dict)  # checks its plugins' records as data: nothing imported
            self._import_plugins(config)
            Path(self.run_dir).mkdir(parents=True, exist_ok=True)
            speed = SpeedConfig(**self.speed)
            runtime = {**self._runtime(device, speed), "d_banks": d_banks(config.augmentation, config.seed)}
            return device, config_dict, config, speed, runtime
        except BaseException as e:
            error, status = _failure(e)
            with contextlib.suppress(Exception):  # the error raised below says why all the same
                recorder.fail_unstarted(error, status, config=self.config, **self._where(self.device, None))
            raise

    def _import_plugins(self, config) -> None:
        """Import the plugins the run's config records, from where its launcher found them in the grid: a plugin
        the grid did not give, or a file whose hash changed since the run was registered, is refused (one line)."""
        from agent.plugins import Plugin, load_checked

        if config.plugins:
            load_checked(self.run_id, config.plugins, [Plugin.from_dict(p) for p in self.plugins])

    def _record_policy(self, recorder: JournaledRecorder, frames: int, action_repeat: int) -> None:
        """The final policy the run wrote (a probe reads it), as a checkpoint row of kind policy."""
        from study.job import retention

        path = retention.checkpoint_of(self.run_dir).policy_path
        if path.is_file():
            recorder.checkpoint(frames, frames // action_repeat, str(path), kind="policy")

    def _release(self, recorder: JournaledRecorder) -> None:
        """Once the finish is recorded (fsync'd in the journal): delete what ``keep`` does not keep. A failure
        here fails nothing (the run is done); the next launch of its grid, or ``study gc``, deletes the rest."""
        from study.job import retention

        retention.hold_for_tests(self.run_dir)
        try:
            retention.release(self.run_dir, self.keep, recorder.release)
        except Exception as e:  # noqa: BLE001 - the results are safe; only disk is at stake
            print(f"augstudy: run {self.run_id} is done but its files were not all released ({type(e).__name__}: "
                  f"{e}); `study gc --yes` deletes them", file=sys.stderr, flush=True)

    def _claim(self) -> Heartbeat | None:
        """Take this run's claim again (it may have lapsed while the job was queued) and keep it alive while
        the job runs; raise RunClaimedError if another launcher holds it. Journal-only jobs cannot: None."""
        if not self.lease or not self.direct_db:
            return None
        store = Store(self.db_url)
        if not store.claim([self.run_id], self.lease):
            store.close()
            raise RunClaimedError(f"run {self.run_id} is claimed by another launcher: not run twice")
        self._heartbeat = Heartbeat(store, self.lease, self.run_id)
        return self._heartbeat

    # -- the steps a simulated run (study.job.simulate) replaces ------------------------------------------
    def _setup(self) -> str:
        """Prepare this process (crash stacks, threads, the EGL device); return the torch device."""
        import faulthandler

        import torch

        from agent import rendering

        # A crash in native code (MuJoCo, GL, torch) then leaves the Python stack in the job's error log,
        # which the launcher shows for a job that died without a result.
        if not faulthandler.is_enabled():
            with contextlib.suppress(OSError, ValueError):  # a stderr without a file descriptor (a notebook's)
                faulthandler.enable()
        torch.set_num_threads(self.threads)
        device = resolve_device(self.device, self.device_index)
        rendering.configure(gpu=torch.device(device).index if device.startswith("cuda") else None)
        return device

    def _recorder(self) -> JournaledRecorder:
        return JournaledRecorder(self.run_id, self.run_dir, self.db_url, direct=self.direct_db,
                                 database=self.database, claim=self.lease, guard=self._heartbeat)

    def _runtime(self, device: str, speed) -> dict:
        return runtime_info(device, speed)

    def _train(self, config, recorder: JournaledRecorder, device: str, checkpoint, speed):
        from agent.train import train
        from study.job import tensorboard_events
        from study.job.progress import ProgressRecorder

        with tensorboard_events.live(recorder, self.run_dir, enabled=self.tensorboard, run_id=self.run_id,
                                     config=config.to_dict(), checkpoint=checkpoint) as teed:
            progress = ProgressRecorder(teed, self.run_id, config.train_steps * config.env.action_repeat,
                                        seed_frames=config.agent.seed_frames)
            return train(config, progress, device=device, checkpoint=checkpoint, speed=speed)

    def _start(self, recorder: JournaledRecorder, device: str, config: dict, runtime: dict):
        """Resume the current attempt from its checkpoint if there is one, else start a new attempt."""
        from agent.checkpoint import Checkpoint

        where = self._where(device, runtime)
        checkpoint = Checkpoint(Path(self.run_dir) / "checkpoint")
        info = self._checkpoint_info(recorder, checkpoint) if self.checkpointing and not self.from_scratch else None
        if info is not None and info.get("attempt") == recorder.last_attempt():
            attempt = recorder.resume(info["attempt"], frame=info["frame"], step=info["step"], **where)
            print(f"augstudy: run {self.run_id} resumes attempt {attempt} from its checkpoint at frame "
                  f"{info['frame']}", flush=True)
        else:
            checkpoint.clear()  # another attempt's (or none): this attempt starts from scratch
            attempt = recorder.start(**where, config=config)
        checkpoint.tag = {"run_id": self.run_id, "attempt": attempt}
        return checkpoint if self.checkpointing else None

    def _where(self, device: str, runtime: dict | None) -> dict:
        """Where and how this attempt runs, as its start (or resume) record says."""
        job_id, log_path = _job_info()
        return dict(host=socket.gethostname(), pid=os.getpid(), device=device, job_id=job_id,
                    code_version=self.code_version, log_path=log_path, runtime=runtime)

    def _checkpoint_info(self, recorder: JournaledRecorder, checkpoint):
        """The checkpoint's frame, step and attempt; one that cannot be read fails the attempt it belongs to
        with the real reason (not a stale 'process died'), which says how to start the run over."""
        from agent.errors import CheckpointError

        try:
            return checkpoint.info()
        except CheckpointError as e:
            attempt = recorder.last_attempt()
            message = f"{e}; start the run over with: study retry --failed --from-scratch"
            if attempt:
                recorder.attempt = attempt
                recorder.fail(f"CheckpointError: {message}")
            raise CheckpointError(message) from None

    def checkpoint(self, *args, **kwargs):
        """submitit's preemption/timeout hook: requeue this same job; it resumes from its latest checkpoint.

        The run's state is already on disk (checkpoints are taken after every evaluation), so nothing
        is saved here; the run is marked preempted until the requeued job starts it again.
        """
        import submitit

        from study.store import Store

        if self.direct_db:  # a journal-only job never touches the database (its fail record says preempted)
            try:
                store = Store(self.db_url)
                store.mark([self.run_id], "preempted", error=REQUEUED)
                store.close()
            except Exception:  # the requeue matters more than the status line
                pass
        return submitit.helpers.DelayedSubmission(self)


REQUEUED = "preempted or timed out; requeued to resume from its latest checkpoint"
INTERRUPTED = "interrupted (Ctrl-C, SIGINT or SIGTERM); launch it again to resume from its latest checkpoint"


def _failure(e: BaseException) -> tuple[str, str]:
    """The error and status a run's ``fail`` record gets for ``e``. SystemExit is submitit's preemption or
    timeout handler exiting after it requeued the job: its own message, not 'SystemExit: -1' and a stack."""
    if isinstance(e, SystemExit):
        return REQUEUED, "preempted"
    if isinstance(e, KeyboardInterrupt):
        return INTERRUPTED, "preempted"
    return f"{type(e).__name__}: {e}\n{traceback.format_exc()}", "failed"


def runtime_info(device: str, speed) -> dict:
    """What this attempt computes with, stored as ``runs.runtime``: the rendering backend (checked by
    rendering a frame, so a broken one fails the run before it trains), GL renderer and EGL device,
    torch and CUDA versions, the GPU, torch threads, the SpeedConfig and, on CPU, which kernels
    resample the augmentations (:func:`agent.augment.native.status`)."""
    import platform

    import torch

    from agent import rendering
    from agent.augment import native

    info = {"rendering": rendering.info(), "torch": torch.__version__, "cuda": torch.version.cuda,
            "python": platform.python_version(), "threads": torch.get_num_threads(),
            "speed": dataclasses.asdict(speed)}
    if device.startswith("cuda"):
        info["gpu"] = torch.cuda.get_device_name(torch.device(device))
    else:  # which kernels resample the augmentations (CUDA batches always take torch's)
        native.set_enabled(speed.native_augment)
        info["augment_kernels"] = native.status()
    return info


def in_local_job() -> bool:
    """Whether this process is a job of submitit's local executor, or a pack's worker under one (it inherits the
    job's environment)."""
    import submitit

    try:
        return submitit.JobEnvironment().cluster == "local"
    except (RuntimeError, KeyError):  # not inside a submitit job (debug executor, direct call)
        return False


def stop_on_sigterm(handler=None) -> None:
    """In a local job's process, SIGTERM stops the run as Ctrl-C does (``handler``: what it does instead, e.g. a
    pack passing it on to its runs). submitit's job process logs and ignores SIGTERM, which Slurm wants: there it
    comes with a preemption or a time limit after USR2 began the requeue, and the job must live to finish it; the
    Slurm jobs keep that. On this host nothing requeues a job, and an ignored SIGTERM left only SIGKILL to stop
    one, with no record that it was interrupted."""
    if in_local_job() and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler or _interrupted)


def _interrupted(signum, _frame):
    """Once: the controller passes on the SIGTERM its process group got too, and a second KeyboardInterrupt
    would cut the run's fail record short."""
    signal.signal(signum, signal.SIG_IGN)
    raise KeyboardInterrupt


def _job_info() -> tuple[str | None, str | None]:
    """Scheduler job id and log file of the submitit job we run in, if any."""
    import submitit

    try:
        env = submitit.JobEnvironment()
        # Only scheduler job ids are recorded: the launcher asks Slurm about them (local ids are pids).
        return (str(env.job_id) if env.cluster == "slurm" else None), str(env.paths.stdout)
    except (RuntimeError, KeyError):  # not inside a submitit job (debug executor, direct call)
        return None, None
