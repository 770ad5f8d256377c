"""Any two cells of a study side by side: IQMs with intervals, performance profiles and the
probability of improvement (``study report compare S CELL_A CELL_B``)."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from agent.errors import ConfigError
from study.read.stats import (
    SCORE_SCALE,
    interval_estimates,
    is_ragged,
    performance_profile,
    probability_of_improvement,
)
from study.read.study_data import matrix
from study.reports.formats import FLOAT_FORMAT, to_markdown
from study.reports.render import SIMULATED, SIMULATED_COLOR, Context, lay_out, save_checked


def _matrix(ctx: Context, study: str, cell: str) -> np.ndarray:
    data = ctx.data(study)
    cells = sorted(set(data.runs.cell))
    if cell not in cells:
        raise ConfigError(f"no cell {cell!r} in study {study!r}; cells: {', '.join(cells) or '(none)'}")
    return matrix(data.finals[data.finals.cell == cell], ctx.protocol) / SCORE_SCALE["dmc"]


def compare(ctx: Context, study: str, a: str, b: str, out: Path) -> list[Path]:
    """Write ``compare_<a>_vs_<b>``: a performance-profile figure (PNG, PDF) and a table (CSV, Markdown)."""
    x, y = _matrix(ctx, study, a), _matrix(ctx, study, b)
    stem = "compare_" + re.sub(r"[^A-Za-z0-9]+", "_", f"{a}_vs_{b}").strip("_")
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    if x.size and y.size and x.shape[1] == y.shape[1]:
        est = interval_estimates({"a": x, "b": y}, reps=ctx.reps, seed=ctx.seed, method=ctx.bootstrap)
        for key, cell, m in (("a", a, x), ("b", b, y)):
            rows.append({"cell": cell, "runs": int(np.isfinite(m).sum()), "tasks": m.shape[1], "iqm": est[key][0],
                         "ci95_low": est[key][1], "ci95_high": est[key][2]})
        if ctx.bootstrap == "vectorised" or not (is_ragged(x) or is_ragged(y)):  # rliable: equal runs per task
            poi = probability_of_improvement(x, y, reps=ctx.reps, seed=ctx.seed, method=ctx.bootstrap)
            rows.append({"cell": f"P({a} > {b})", "runs": x.shape[0], "tasks": x.shape[1], "iqm": poi[0],
                         "ci95_low": poi[1], "ci95_high": poi[2]})
    table = pd.DataFrame(rows, columns=["cell", "runs", "tasks", "iqm", "ci95_low", "ci95_high"])
    table.to_csv(out / f"{stem}.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    note = ("IQM of normalised final scores (return / 1000) over seeds x tasks with 95% stratified-bootstrap "
            "intervals, and the probability that a run of the first cell beats one of the second (averaged over "
            "tasks). Every counted run is used; tasks with fewer runs are resampled on their own (with --bootstrap "
            "rliable, the probability of improvement needs equal runs per task and is left out otherwise).")
    (out / f"{stem}.md").write_text(f"# {a} vs {b} ({study})\n\n{note}\n\n"
                                    + (to_markdown(table) if len(table) else "no runs yet\n"))
    fig, ax = plt.subplots(figsize=(5, 3.6))
    taus = np.linspace(0, 1, 101)
    for cell, m in ((a, x), (b, y)):
        if m.size:
            ax.plot(taus, performance_profile(m, taus), label=f"{cell} (n={m.shape[0]})")
    ax.set_xlabel("normalised score τ (return / 1000)")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.grid(alpha=0.3)
    if x.size or y.size:
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no runs yet", ha="center", va="center", transform=ax.transAxes)
    simulated = [(SIMULATED, SIMULATED_COLOR)] if ctx.data(study).simulated else []
    lay_out(fig, f"Performance profiles ({study})", notes=simulated)
    return [out / f"{stem}.csv", out / f"{stem}.md", *save_checked(ctx, fig, out / stem, dpi=110)]
