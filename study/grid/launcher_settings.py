"""How runs are executed (the grid's ``launcher:`` section). Light to import: ``study status`` needs it."""

from __future__ import annotations

import dataclasses
import typing

from study.errors import LauncherSettingError

EXECUTORS = ("debug", "local", "slurm", "simulate")
"""The executors a grid may name (``executor``): study.launch.executors has one class for each, and its registry
follows this list."""
KEEPS = ("auto", "policy", "resume", "nothing")
"""What a finished run keeps on disk (``keep``): auto (its policy where a grid probes it, else nothing), policy
(the policy file alone), resume (the policy and the whole resume state: checkpoint and replay), nothing."""
AT_LEAST_ONE = ("max_parallel", "timeout_min", "array_parallelism", "runs_per_job")
"""Settings that count something that must exist: a run at once, a minute, a job, a run per job."""


def _check_field(name: str, kind, value) -> None:
    """A setting's type, and a count's least value (:data:`AT_LEAST_ONE`, else 0)."""
    if kind is int and not (isinstance(value, int) and not isinstance(value, bool)):
        raise LauncherSettingError(name, f"must be int; got {value!r}")
    if kind is bool and not isinstance(value, bool):
        raise LauncherSettingError(name, f"must be bool; got {value!r}")
    if kind == (bool | None) and not (value is None or isinstance(value, bool)):
        raise LauncherSettingError(name, f"must be bool or null (unset); got {value!r}")
    if kind is str and not isinstance(value, str):
        raise LauncherSettingError(name, f"must be str; got {value!r}")
    if kind is int and value < (1 if name in AT_LEAST_ONE else 0):
        raise LauncherSettingError(name, f"must be >= {1 if name in AT_LEAST_ONE else 0}; got {value}")


@dataclasses.dataclass(frozen=True)
class LauncherSettings:
    """How runs are executed; never part of a run's identity."""

    executor: str = "local"
    """Where runs execute: debug (in this process), local (child processes), slurm (job arrays), or simulate
    (planted, seeded results in seconds, marked simulated; for rehearsing a study's reports: study.job.simulate)."""
    max_parallel: int = 2
    """Runs executing at once (local executor)."""
    device: str = "auto"
    """Torch device of each run: auto (cuda when available), cpu, cuda or cuda:N."""
    timeout_min: int = 4320
    """Wall-clock limit of one job, in minutes (Slurm --time); a run that needs longer is requeued and resumes."""
    checkpoint: bool = True
    """Checkpoint each run after every evaluation, so an interrupted run resumes where it stopped."""
    direct_db: bool | None = None
    """Runs write results to the database as they come; false: journal only, landed by `study sync` (which
    launch, status and report run first); unset: false for Slurm jobs on a SQLite database (SQLite's locks
    hold on one host only), true otherwise (study.launch.placement)."""
    partition: str = ""
    """Slurm partition (--partition); empty: the cluster's default."""
    cpus_per_task: int = 0
    """CPUs of each Slurm job (--cpus-per-task); 0: the host's CPU count divided by max_parallel (local)."""
    mem_gb: int = 0
    """Memory of each Slurm job in GB (--mem); 0: what the plan says its runs need at their peak, 10% over
    (study.launch.resources; `study launch --dry-run` prints it)."""
    gpus_per_node: int = 0
    """GPUs of each Slurm job (--gpus-per-node); 0: none."""
    array_parallelism: int = 256
    """Slurm jobs of one array running at once (the %N of --array)."""
    runs_per_job: int = 1
    """Runs packed into one job (local or Slurm; one GPU): they run at once, one process each, the job's CPU threads split between them."""
    signal_delay_s: int = 120
    """Seconds before the time limit at which Slurm sends USR2, so the job can requeue itself."""
    speed: dict = dataclasses.field(default_factory=dict)
    """SpeedConfig settings of every run (see agent.config.SpeedConfig), e.g. {compile: true, amp: bf16}:
    how fast a run computes, not part of its identity; each run records the ones it used."""
    sbatch: dict = dataclasses.field(default_factory=dict)
    """Extra sbatch options, e.g. {account: rl, qos: high, constraint: a100}."""
    keep: str = "auto"
    """What a finished run keeps once its finish is recorded: auto (the policy file, a few MB, where a grid probes
    the run; else nothing), policy, resume (also its checkpoint and replay, as big as the replay) or nothing.
    `study gc` deletes what a done run's setting does not keep."""
    memory_per_node: int = 0
    """Memory of one node in GB, for checking that runs_per_job runs fit in it; 0: the Slurm partition's
    RealMemory where scontrol can read it (Slurm), this host's memory (local)."""
    tensorboard: bool = False
    """Each run also writes TensorBoard event files as it trains, to <run dir>/tensorboard/ (needs
    pip install "augstudy[tensorboard]"); `study export tensorboard` writes them for any study afterwards."""

    def __post_init__(self):
        """Every rule of a setting, checked here once: the grid's ``launcher:`` section, command-line overrides
        and settings built in code all come through it. Raises :class:`LauncherSettingError` naming the field."""
        hints = typing.get_type_hints(type(self))
        for field in dataclasses.fields(self):
            _check_field(field.name, hints[field.name], getattr(self, field.name))
        if self.executor not in EXECUTORS:
            raise LauncherSettingError("executor", f"unknown executor {self.executor!r}; valid: {', '.join(EXECUTORS)}")
        if self.keep not in KEEPS:
            raise LauncherSettingError("keep", f"unknown keep {self.keep!r}; valid: {', '.join(KEEPS)}")
        if not isinstance(self.speed, dict):
            raise LauncherSettingError("speed", f"must be a mapping setting -> value; got {self.speed!r}")
        if not isinstance(self.sbatch, dict) or not all(
                isinstance(k, str) and isinstance(v, (str, int, float, bool)) for k, v in self.sbatch.items()):
            raise LauncherSettingError("sbatch", f"must be a mapping option -> value (e.g. account: rl); "
                                                 f"got {self.sbatch!r}")

    def with_overrides(self, **overrides) -> LauncherSettings:
        """These settings with command-line overrides (None: keep this one's; a mapping, ``sbatch`` or ``speed``,
        is added to this one's); checked like any settings."""
        values = {k: v for k, v in overrides.items() if v is not None}
        unknown = sorted(set(values) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise LauncherSettingError(unknown[0], f"unknown launcher setting {unknown[0]!r}; valid: "
                                                   f"{', '.join(sorted(f.name for f in dataclasses.fields(self)))}")
        for name in ("sbatch", "speed"):
            if isinstance(values.get(name), dict):
                values[name] = {**getattr(self, name), **values[name]}
        return dataclasses.replace(self, **values)
