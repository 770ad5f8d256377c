"""The paper's numbers (copied from its tables into ``paper_data/``), its appendix tasks and
how it prints a mean and its spread."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

PAPER_TASKS = {"cup": "cup_catch", "finger": "finger_spin", "cheetah": "cheetah_run"}
"""Tasks of the appendix figures fig:*_cup, fig:*_finger, fig:*_cheetah."""
PAPER_DATA = Path(__file__).resolve().parent / "paper_data"
"""The paper's numbers, copied from the paper's tables (the product never reads ../shared)."""


def paper_csv(name: str) -> pd.DataFrame:
    return pd.read_csv(PAPER_DATA / name)


def pm(mean, std, digits: int = 0, std_digits: int | None = None) -> str:
    """``mean ± std`` as the paper prints it; empty when there is no mean."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return ""
    if std is None or (isinstance(std, float) and math.isnan(std)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits if std_digits is None else std_digits}f}"

