"""IQM of normalised final scores per group of runs, with its interval: what the figures' bars and points show."""

from __future__ import annotations

import pandas as pd

from study.read.stats import SCORE_SCALE, interval_estimates
from study.read.study_data import StudyData, matrix

IQM_LABEL = "IQM normalised return (return / 1000)"


def iqm_by(ctx, data: StudyData, by: list[str], where: pd.Series | None = None,
           suite: str = "dmc") -> pd.DataFrame:
    """IQM of normalised final scores over runs x tasks per group of counted runs, with a 95% interval.

    Columns: *by, iqm, low, high, runs, seeds, run_ids (a list). Groups follow ``by`` in sorted order.
    """
    runs = data.counted if where is None else data.counted[where.reindex(data.counted.index, fill_value=False)]
    cols = [*by, "iqm", "low", "high", "runs", "seeds", "run_ids"]
    if runs.empty or data.finals.empty:
        return pd.DataFrame(columns=cols)
    scale = SCORE_SCALE[suite]
    matrices, meta = {}, {}
    for key, group in runs.groupby(by, dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        finals = data.finals[data.finals.run_id.isin(group.run_id)]
        if finals.empty:
            continue
        m = matrix(finals, ctx.protocol)
        if m.size == 0:
            continue
        name = repr(key)
        matrices[name], meta[name] = m / scale, (key, group)
    est = interval_estimates(matrices, reps=ctx.reps, seed=ctx.seed, method=ctx.bootstrap)
    rows = []
    for name, (iqm, lo, hi) in est.items():
        key, group = meta[name]
        rows.append({**dict(zip(by, key, strict=True)), "iqm": iqm, "low": lo, "high": hi,
                     "runs": len(group), "seeds": group.seed.nunique(), "run_ids": list(group.run_id)})
    return pd.DataFrame(rows, columns=cols).sort_values(by, kind="stable").reset_index(drop=True)
