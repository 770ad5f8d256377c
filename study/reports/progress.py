"""How far each cell of a study has got, as the index and the per-study report print it."""

from __future__ import annotations

import math

import pandas as pd

from study.read.progress import progress


def progress_table(runs: pd.DataFrame) -> pd.DataFrame:
    """How far each cell of a study's ``runs`` has got, as the index and the per-study report print it: cell,
    runs done (done / all), frames done (environment frames done / all of the budgets, and the percentage,
    rounded down so that 100% means finished). The numbers: :func:`study.read.progress.progress`."""
    p = progress(runs, ["cell"])
    percent = [f"{math.floor(v)}%" if math.isfinite(v) else "-" for v in p.percent.astype(float)]
    return pd.DataFrame({"cell": p.cell, "runs done": [f"{d:,} / {n:,}" for d, n in zip(p.done, p.runs, strict=True)],
                         "frames done": [f"{int(f):,} / {int(t):,} ({pc})" for f, t, pc
                                         in zip(p.frames_done, p.train_frames, percent, strict=True)]})
