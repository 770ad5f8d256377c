"""Choose and check MuJoCo's headless rendering backend.

dm_control reads ``MUJOCO_GL`` once, when it is first imported, so the backend must be chosen
before that: every import of dm_control in ``agent`` goes through :func:`configure` first.
"""

from __future__ import annotations

import os
import sys

from agent.errors import ConfigError, EnvironmentSetupError

BACKENDS = ("egl", "osmesa", "glfw")
DEFAULT_BACKEND = "egl"


def configure(backend: str | None = None, gpu: int | None = None) -> str:
    """Set ``MUJOCO_GL`` (default: the environment's value, else egl) and return it.

    ``gpu``: CUDA device index the run uses, so EGL renders on the same GPU.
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
        if gpu is not None:
            os.environ["MUJOCO_EGL_DEVICE_ID"] = str(gpu)
    return chosen


def check(backend: str | None = None) -> dict[str, str]:
    """Render one small frame; return the backend and the OpenGL renderer string, or raise with advice."""
    chosen = configure(backend)
    try:
        from dm_control import suite

        env = suite.load("cartpole", "balance", task_kwargs={"random": 0})
        env.reset()
        env.physics.render(16, 16, camera_id=0)
        renderer = _gl_renderer(env.physics)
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
