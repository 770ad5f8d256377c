"""Tasks in words, as the figures and tables label them (an op's words are its own: agent.augment.vocabulary)."""

from __future__ import annotations


def task_title(task: str) -> str:
    """cartpole_swingup_sparse -> Cartpole Swingup Sparse (the paper's spelling)."""
    return task.replace("_", " ").title()
