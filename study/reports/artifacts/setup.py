"""The appendix setup tables: DMC task descriptions and the hyper-parameters the runs actually used."""

from __future__ import annotations

import json

import pandas as pd

from study.reports.artifact import artifact
from study.reports.labels import task_title
from study.reports.paper import paper_csv
from study.reports.render import Table


@artifact("DMC_descriptions", "table", "dmc", "the DMC study's tasks (traits and dimensions from the paper)",
          every_run=True)
def dmc_descriptions(ctx):
    desc = paper_csv("dmc_descriptions.csv")
    data = ctx.data(ctx.study_name(ctx.current))
    runs = data.counted.assign(task=data.counted.task.map(task_title)).groupby("task").size().rename("runs")
    frame = desc.merge(runs, left_on="task", right_index=True, how="outer")
    frame["runs"] = frame.runs.fillna(0).astype(int)
    display = frame.rename(columns={"task": "Task", "traits": "Traits", "dim_s": "dim(S)", "dim_a": "dim(A)",
                                    "runs": "runs (ours)"})
    return Table(frame, display, note="Traits and dimensions as in the paper; runs counted in our DMC study."), set(
        data.counted.run_id)


def _lookup(config: dict, key: str):
    """A config value by dotted key; ``rand_pr.x``/``cycling.x`` look inside the augmentation spec (and its ops)."""
    head, _, field = key.partition(".")
    if head in ("agent", "env"):
        return config.get(head, {}).get(field)
    specs = [config.get("augmentation") or {}]
    specs += [s for s in specs[0].get("ops", []) if isinstance(s, dict)]
    values = [s.get(field) for s in specs if s.get("name") == head]
    return values[0] if values else None


def hyperparameters(ctx, suite: str):
    ref = paper_csv("hyperparameters.csv")
    ref = ref[ref.suite == suite]
    data = ctx.data(ctx.study_name(ctx.current))
    configs = list(data.counted.config) or list(data.runs.config)
    rows = []
    for r in ref.itertuples():
        values = sorted({json.dumps(v) for v in (_lookup(cfg, r.key) for cfg in configs) if v is not None}) \
            if isinstance(r.key, str) else []
        rows.append({"parameter": r.parameter, "config key": r.key if isinstance(r.key, str) else "",
                     "runs used": ", ".join(v.strip('"') for v in values) if values else
                     ("" if not configs else "not in the runs' configs"), "paper": r.paper})
    frame = pd.DataFrame(rows)
    note = (f"Values read from the resolved configs of the {len(configs)} runs of study "
            f"{data.name or ctx.study_name(ctx.current)!r} (several values: all that occur); paper values beside.")
    return Table(frame, note=note), set(data.counted.run_id)


@artifact("table:DMC", "table", "dmc", "the resolved configs (runs.config) of the DMC study's runs", every_run=True)
def table_dmc(ctx):
    return hyperparameters(ctx, "dmc")


@artifact("table:CARLA", "table", "carla", "the resolved configs (runs.config) of grids/carla.yaml's runs",
          every_run=True)
def table_carla(ctx):
    return hyperparameters(ctx, "carla")
