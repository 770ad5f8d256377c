"""The hardness of probe augmentations on probed policies: R(pi, M) / R(pi, M_aug)."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pandas as pd

from agent.augment.vocabulary import cell_attributes
from study.read.cells import Cells, selected
from study.read.study_data import StudyData
from study.store import reading


def probe_hardness(store, data: StudyData, policies: Sequence[Cells], probes: Sequence[Cells]) -> pd.DataFrame:
    """Per probed policy run and probe augmentation: hardness = R(pi, M) / R(pi, M_aug).

    R(pi, M) is the run's probe return under ``none`` when probed, else its own final evaluation.
    Only the counted runs ``policies`` selects (every one where it is empty, e.g. w/o DA) and the probe
    augmentations ``probes`` selects are kept. Columns: run_id, op, strength, hardness, and the probe
    augmentation's cell attributes.
    """
    drawn = selected(data.runs, policies) if policies else pd.Series(True, index=data.runs.index)
    runs = data.counted.run_id[drawn.reindex(data.counted.index, fill_value=False)]
    found = reading.probes(store, data.name, list(runs))
    cols = ["run_id", "op", "strength", "hardness"]
    if found.empty:
        return pd.DataFrame(columns=cols)
    found["spec"] = found.op_spec.map(lambda v: json.dumps(v, sort_keys=True))
    mean = found.groupby(["run_id", "spec"], as_index=False)["return"].mean()
    specs = {k: json.loads(k) for k in mean.spec.unique()}
    attrs = pd.DataFrame([cell_attributes(specs[k]) for k in mean.spec], index=mean.index)
    mean = pd.concat([mean, attrs], axis=1)
    clean = mean[mean.op == "none"].groupby("run_id")["return"].mean()
    clean = clean.combine_first(data.run_scores().set_index("run_id")["score"])
    aug = mean[selected(mean, probes) & (mean.op != "none")].copy()
    aug["hardness"] = aug.run_id.map(clean) / aug["return"].replace(0, np.nan)
    return aug.dropna(subset=["hardness"]).drop(columns=["spec", "return"])
