"""Is this machine ready for the jobs it is about to run? The checks ``study doctor`` prints and the launcher
refuses by, written once: rendering a frame, and the torch device asked for.

Each check returns ``(status, detail, advice)``; the launcher runs those of the jobs it executes on this host
(debug and local executors) before it claims or submits anything, and refuses in one line on a failure. Slurm
jobs run on other nodes, which this host cannot speak for: each job's own failure is recorded instead
(:meth:`study.job.recorder.JournaledRecorder.fail_unstarted`).
"""

from __future__ import annotations

import functools

from study.errors import LaunchError
from study.grid.launcher_settings import LauncherSettings
from study.launch.executors import executor_for

OK, WARN, FAIL, SKIP = "ok", "warn", "FAIL", "skip"


def gpu_of(device: str) -> int | None:
    """The CUDA index a device names (``cuda`` is 0), else None."""
    if not device.startswith("cuda"):
        return None
    index = device.partition(":")[2]
    return int(index) if index.isdigit() else 0


def check_render(gpu: int | None) -> tuple[str, str, str]:
    from agent import rendering
    from agent.errors import AugstudyError

    try:
        rendering.select(gpu=gpu)
        info = rendering.info()
    except AugstudyError as e:
        return FAIL, str(e), "install the EGL (or OSMesa) libraries named above, or set MUJOCO_GL"
    device = f", EGL device {info['egl_device']}" if info["egl_device"] else ""
    return OK, f"MUJOCO_GL={info['backend']}, renderer: {info['renderer']}{device}", ""


def check_torch(device: str) -> tuple[str, str, str]:
    import torch

    cuda = torch.cuda.is_available()
    count = torch.cuda.device_count() if cuda else 0
    detail = f"torch {torch.__version__}, CUDA build {torch.version.cuda or 'none'}"
    if cuda:
        names = ", ".join(torch.cuda.get_device_name(i) for i in range(count))
        detail += f", {count} GPU(s): {names}"
    else:
        detail += f", CPU only ({torch.get_num_threads()} threads)"
    if device.startswith("cuda") and not cuda:
        return FAIL, detail, f"--device {device} asked for, but torch sees no GPU: install a CUDA build of " \
                             "torch matching the driver (nvidia-smi), or run inside docker/ with --gpus all / --nv"
    if cuda and (gpu_of(device) or 0) >= count:
        return FAIL, detail, f"--device {device} asked for, but torch sees {count} GPU(s) (cuda:0 to " \
                             f"cuda:{count - 1}): use one of those, or auto"
    return OK, detail, ""


def refuse_unready(settings: LauncherSettings) -> None:
    """Raise :class:`LaunchError` in one line if the jobs ``settings`` run on this host (debug, local) could
    not start here: a CUDA device torch does not see, or no rendering backend that renders a frame. Nothing
    for Slurm (the jobs' nodes are not this host) or simulated runs (no device, no rendering)."""
    executor = executor_for(settings)
    if executor.on_other_hosts or executor.simulated:
        return
    checks = [("launcher.device", check_torch, settings.device)] if settings.device.startswith("cuda") \
        else []  # auto and cpu always run (torch's own import is the job's to fail)
    checks.append(("rendering", check_render, gpu_of(settings.device)))
    for what, check, arg in checks:
        status, detail, advice = _once(check, arg)
        if status == FAIL:
            raise LaunchError(f"not launched: {what}: {advice} ({detail}); `study doctor` checks this machine")


@functools.cache
def _once(check, arg) -> tuple[str, str, str]:
    """A check's answer, asked once per process: neither torch's devices nor dm_control's backend (fixed at
    its import) change while it runs, and a frame need not be rendered for every launch of a session."""
    return check(arg)
