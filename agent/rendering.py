"""Choose and check MuJoCo's headless rendering backend.

dm_control reads ``MUJOCO_GL`` once, when it is first imported, so the backend must be chosen
before that: every import of dm_control in ``agent`` goes through :func:`configure` first.
"""

from __future__ import annotations

import os
import subprocess
import sys

from agent.errors import ConfigError, EnvironmentSetupError

BACKENDS = ("egl", "osmesa", "glfw")
DEFAULT_BACKEND = "egl"
FALLBACKS = ("egl", "osmesa")
"""Headless backends :func:`select` tries in order when ``MUJOCO_GL`` is not set."""
PROBE_TIMEOUT_S = 120


def configure(backend: str | None = None, gpu: int | None = None) -> str:
    """Set ``MUJOCO_GL`` (default: the environment's value, else egl) and return it.

    ``gpu``: CUDA device index the run uses, so EGL renders on the same GPU (see :func:`egl_device_for`).
    """
    chosen = backend or os.environ.get("MUJOCO_GL") or DEFAULT_BACKEND
    if chosen not in BACKENDS:
        raise ConfigError(f"MUJOCO_GL={chosen!r} is not a headless backend augstudy supports; "
                          f"valid: {', '.join(BACKENDS)}")
    loaded = "dm_control._render" in sys.modules or "mujoco.egl" in sys.modules
    if loaded and os.environ.get("MUJOCO_GL") not in (None, chosen):
        raise EnvironmentSetupError(
            f"dm_control was already imported with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; "
            f"cannot switch to {chosen!r} in this process")
    os.environ["MUJOCO_GL"] = chosen
    if chosen == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        egl = egl_device_for(gpu, os.environ) if gpu is not None else None
        if egl is not None:
            os.environ["MUJOCO_EGL_DEVICE_ID"] = egl
    return chosen


def egl_device_for(cuda_index: int, environ) -> str | None:
    """The EGL device number of the GPU that CUDA calls ``cuda_index``; None where it cannot be known.

    dm_control's ``MUJOCO_EGL_DEVICE_ID`` counts every GPU of the machine, while CUDA counts only
    those in ``CUDA_VISIBLE_DEVICES`` (set by Slurm and by users), so ``cuda:0`` of a job given
    GPU 3 is EGL device 3, not 0. Integer entries name the machine's GPUs in PCI order, which is
    the order the NVIDIA EGL driver lists them in on a node of identical GPUs (CUDA's default
    "fastest first" order ties on PCI bus). UUIDs or MIG slices name no number: None, and EGL uses
    the first device that initialises. A ``MUJOCO_EGL_DEVICE_ID`` already set is the user's
    choice and wins. What each run used is recorded with it (``runs.runtime``).
    """
    if environ.get("MUJOCO_EGL_DEVICE_ID"):
        return environ["MUJOCO_EGL_DEVICE_ID"]
    visible = environ.get("CUDA_VISIBLE_DEVICES")
    if visible is None:
        return str(cuda_index)
    ids = [v.strip() for v in visible.split(",") if v.strip()]
    if cuda_index < len(ids) and ids[cuda_index].isdigit():
        return ids[cuda_index]
    return None


def check(backend: str | None = None) -> dict[str, str]:
    """Render one small frame; return the backend and the OpenGL renderer string, or raise with advice."""
    chosen = configure(backend)
    try:
        from dm_control import suite

        physics = suite.load("cartpole", "balance", task_kwargs={"random": 0}).physics
        try:
            physics.render(16, 16, camera_id=0)
            renderer = _gl_renderer(physics)
        finally:  # now, not when the collector gets to it (see envs.closing_all)
            physics.free()
    except Exception as e:  # any GL failure means the same advice
        raise EnvironmentSetupError(
            f"MuJoCo cannot render with MUJOCO_GL={chosen!r}: {e}. On a headless Linux machine install "
            "an EGL driver (Debian: libegl1 libgl1 mesa; NVIDIA: the driver's EGL vendor library) "
            "or set MUJOCO_GL to another backend.") from e
    return {"backend": chosen, "renderer": renderer}


def _gl_renderer(physics) -> str:
    try:
        from OpenGL import GL

        with physics.contexts.gl.make_current():
            value = GL.glGetString(GL.GL_RENDERER)
        return value.decode() if isinstance(value, bytes) else str(value)
    except Exception:  # the renderer string is informative only
        return "unknown"


def select(gpu: int | None = None, candidates: tuple[str, ...] = FALLBACKS) -> str:
    """Choose the backend for this process: ``MUJOCO_GL`` if set (checked), else the first of
    ``candidates`` that renders a frame in a child process (egl, then osmesa), and configure it.

    A child process because dm_control fixes its backend at import: a failed try in this process
    could not be undone. ``gpu`` as in :func:`configure`. Raises with advice if none renders.
    """
    if os.environ.get("MUJOCO_GL") or "dm_control._render" in sys.modules:
        return configure(gpu=gpu)
    errors = []
    for backend in candidates:
        ok, detail = probe(backend, gpu)
        if ok:
            return configure(backend, gpu=gpu)
        errors.append(f"{backend}: {detail}")
    raise EnvironmentSetupError("no headless MuJoCo backend renders here (" + "; ".join(errors) + "). Install "
                                "an EGL driver (Debian: libegl1 libgl1 libglvnd0 libopengl0; NVIDIA: the "
                                "driver's EGL vendor library) or OSMesa (libosmesa6), or set MUJOCO_GL.")


def probe(backend: str, gpu: int | None = None) -> tuple[bool, str]:
    """Whether ``backend`` renders a frame, tried in a fresh interpreter; (ok, renderer or error)."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    egl = egl_device_for(gpu, os.environ) if gpu is not None and backend == "egl" else None
    if egl is not None:
        env["MUJOCO_EGL_DEVICE_ID"] = egl
    code = "from agent import rendering; print(rendering.check()['renderer'])"
    try:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             timeout=PROBE_TIMEOUT_S, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    except subprocess.TimeoutExpired:
        return False, f"no frame within {PROBE_TIMEOUT_S} s"
    if out.returncode == 0:
        return True, out.stdout.strip().splitlines()[-1] if out.stdout.strip() else "unknown"
    lines = (out.stderr or out.stdout).strip().splitlines()
    return False, lines[-1] if lines else f"exit {out.returncode}"


def info() -> dict[str, str]:
    """What to record with a run: ``{backend, renderer, egl_device, cuda_visible_devices}`` of this
    process (renders one frame)."""
    result = check()
    result["egl_device"] = os.environ.get("MUJOCO_EGL_DEVICE_ID", "")
    result["cuda_visible_devices"] = os.environ.get("CUDA_VISIBLE_DEVICES", "")
    return result
