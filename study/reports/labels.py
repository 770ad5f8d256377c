"""Tasks and strengths in words, as the figures and tables label them."""

from __future__ import annotations

from study.read.study_data import declared


def strength_unit(op: str) -> str:
    """The unit of ``op``'s strength in words (the op declares it: pixels, degrees, fraction)."""
    return declared(op, "strength_unit", "") or "strength units"


def task_title(task: str) -> str:
    """cartpole_swingup_sparse -> Cartpole Swingup Sparse (the paper's spelling)."""
    return task.replace("_", " ").title()
