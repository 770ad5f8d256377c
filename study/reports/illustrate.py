"""Pictures of augmentations on real DMC frames (the paper's PadResize, strength/spatial diversity and
fusion-scheme illustrations reuse :func:`draw_augmentations`)."""

from __future__ import annotations

import os
import textwrap

import numpy as np
import torch

from agent.augment import Augmentation
from agent.errors import EnvironmentSetupError


def render_frame(task: str = "cartpole_balance", *, seed: int = 0, size: int = 84, camera_id: int = 0,
                 steps: int = 0) -> np.ndarray:
    """One ``(size, size, 3)`` uint8 frame of a DMC suite task (its short or suite name, agent.envs.task_table)
    after reset and ``steps`` zero actions."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from dm_control import suite
    except Exception as e:  # a missing GL backend surfaces at import
        raise EnvironmentSetupError(f"cannot import dm_control ({e}); set MUJOCO_GL=egl on a machine with EGL") from e
    from agent import envs

    domain, name = envs.suite_task(task)  # the short name (cup_catch) or the suite's (ball_in_cup_catch)
    env = suite.load(domain, name, task_kwargs={"random": seed})
    time_step = env.reset()
    spec = env.action_spec()
    for _ in range(steps):
        if time_step.last():
            break
        time_step = env.step(np.zeros(spec.shape, dtype=spec.dtype))
    # quadruped looks at its body from camera 2, as in DrQ-v2
    camera = 2 if domain == "quadruped" and camera_id == 0 else camera_id
    try:
        return env.physics.render(size, size, camera_id=camera)
    finally:  # now, not when the collector gets to it (see agent.envs.closing_all)
        env.physics.free()


def augment_samples(frame: np.ndarray, op: Augmentation, n: int, generator: torch.Generator,
                    *, one_batch: bool = False) -> np.ndarray:
    """``n`` augmented copies ``(n, H, W, 3)`` uint8 of an ``(H, W, 3)`` frame.

    Each copy comes from its own call (its own batch), so per-batch draws such as Rand PR's strength
    vary between copies as they do between updates; ``one_batch`` augments all copies as one batch
    (showing the diversity inside a batch). The frame is stacked three times into DrQ-v2's
    9-channel observation so ops see what the agent sees; the newest frame is shown.
    """
    x = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1).repeat(3, 1, 1)  # (9, H, W)
    if one_batch:
        out = op(x[None].expand(n, -1, -1, -1).contiguous(), generator)
    else:
        out = torch.cat([op(x[None], generator) for _ in range(n)])
    return out[:, -3:].permute(0, 2, 3, 1).clamp(0, 255).to(torch.uint8).numpy()


def draw_augmentations(target, frame: np.ndarray, op: Augmentation, n: int, generator: torch.Generator,
                       *, title: str | None = None, columns: int | None = None, one_batch: bool = False):
    """Draw the original frame and ``n`` augmented samples on a matplotlib Figure (a grid) or a list of Axes.

    Returns the Axes drawn on. With a Figure, the original comes first and ``columns`` (default
    ``min(n + 1, 9)``) sets the grid width. ``one_batch`` as in :func:`augment_samples`.
    """
    samples = augment_samples(frame, op, n, generator, one_batch=one_batch)
    if hasattr(target, "add_subplot"):
        cols = columns or min(n + 1, 9)
        rows = -(-(n + 1) // cols)
        axes = [target.add_subplot(rows, cols, i + 1) for i in range(n + 1)]
    else:
        axes = list(target)
        if len(axes) < n + 1:
            raise ValueError(f"need {n + 1} axes (the original and {n} samples); got {len(axes)}")
    axes[0].imshow(frame)
    axes[0].set_title("original", fontsize=8)
    for i, ax in enumerate(axes[1:n + 1]):
        ax.imshow(samples[i])
        ax.set_title(f"{op.name} #{i + 1}", fontsize=8)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    if title and hasattr(target, "suptitle"):
        target.suptitle(textwrap.fill(title, 140), fontsize=9)
    return axes
