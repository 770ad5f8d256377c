"""The verdicts on the paper's claims (:mod:`study.read.claims`) from a study's data: HOLDS, CONTRADICTED or
UNDECIDED (docs/reports.md, "Claim verdicts").

Where the data come from is a :class:`Source`: the database (:class:`StoreSource`) or the plant of the simulate
executor drawn directly as arrays, many simulated studies at once (:mod:`study.launch.calibration`). Each claim's
parts are built from the source's units (:func:`build`), laid out as score matrices (:func:`matrices`) and
decided in one vectorised pass (:func:`study.read.verdicts.decide`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from study.read import paper_cells, study_data
from study.read.cells import Cells, selected
from study.read.claims import CLAIMS, Claim, PartSpec
from study.read.probes import probe_hardness
from study.read.verdicts import LEVEL, MISSING, Part, decide, look_level

RETURN_SCALE = 1000.0
"""Returns are compared normalised (return / 1000), as the figures' IQMs."""
DEFAULT_REPS = 2000


UNIT_COLUMNS = ["run_id", "cell", "task", "seed", "counted", "reason", "op", "strength", "strength_range",
                "diversity", "scheme", "ops"]


class Source:
    """The units of a study for one value: ``(units, values)``, ``units`` a DataFrame of :data:`UNIT_COLUMNS`
    indexed 0..n-1, ``values`` ``(n, sims)`` (NaN where a unit does not count). None: the study is absent."""

    sims = 1
    simulated = True
    """Whether the data are simulated (not results of training): said above every verdict table."""

    def units(self, study: str, value: str) -> tuple[pd.DataFrame, np.ndarray] | None:
        raise NotImplementedError

    def waves(self, study: str) -> tuple[int, ...] | None:
        """The seed waves of ``study`` if it was run adaptively (study.launch.adaptive), else None."""
        return None


class StoreSource(Source):
    """The database: every registered run (counted or not, data.POLICY), its value where it counts."""

    def __init__(self, store):
        self.store = store
        self._cache: dict = {}
        self._data: dict[str, study_data.StudyData] = {}
        self.simulated = False

    def data(self, study: str) -> study_data.StudyData:
        if study not in self._data:
            self._data[study] = study_data.load(self.store, study)
        return self._data[study]

    def units(self, study: str, value: str):
        if (study, value) not in self._cache:
            self._cache[study, value] = self._read(study, value)
        return self._cache[study, value]

    def waves(self, study: str) -> tuple[int, ...] | None:
        if ("waves", study) not in self._cache:
            from study.read.waves import registered_waves

            self._cache["waves", study] = registered_waves(self.store, study)
        return self._cache["waves", study]

    def _read(self, study: str, value: str):
        if study not in self.store.studies():
            return None
        data = self.data(study)
        self.simulated |= data.simulated
        if value == "probe":
            return self._probes(study)
        runs = data.runs.reset_index(drop=True)
        if value == "final":
            score = data.run_scores().set_index("run_id")["score"] / RETURN_SCALE
        elif value.startswith("frame:"):
            points = data.curves[data.curves.frame == int(value.split(":", 1)[1])]
            score = points.groupby("run_id")["mean_return"].mean() / RETURN_SCALE
        else:
            from study.store import reading

            metrics = reading.train_metrics(self.store, study, [value])
            score = metrics.groupby("run_id")["value"].mean()
        values = runs.run_id.map(score).astype(float).where(runs.counted.astype(bool))
        units = runs[UNIT_COLUMNS].copy()
        units["reason"] = units.reason.where(values.notna() | (units.reason != ""), "no value")
        units["counted"] = values.notna().to_numpy()
        return units, values.to_numpy()[:, None]

    def _probes(self, study: str):
        h = probe_hardness(self.store, self.data(study), paper_cells.PADRESIZE, paper_cells.PADRESIZE_PROBES)
        runs = self.data(study).runs.set_index("run_id")
        units = pd.DataFrame({"run_id": h.run_id.to_numpy(), "cell": h.run_id.map(runs.cell).to_numpy(),
                              "task": h.run_id.map(runs.task).to_numpy(), "seed": h.run_id.map(runs.seed).to_numpy(),
                              "counted": True, "reason": "", "op": h.op.to_numpy(),
                              "strength": h.strength.astype(float).to_numpy(), "strength_range": np.nan,
                              "diversity": np.nan, "scheme": None, "ops": None})
        return units, h.hardness.astype(float).to_numpy()[:, None]


# -- verdicts ----------------------------------------------------------------------------------------------

@dataclasses.dataclass
class _Built:
    claim: Claim
    parts: list[PartSpec]
    units: dict[str, tuple[pd.DataFrame, np.ndarray]]
    missing: str = ""


def build(source: Source, claims: Sequence[Claim]) -> list[_Built]:
    out = []
    for claim in claims:
        got = {value: source.units(claim.study, value) for value in claim.values}
        if any(g is None for g in got.values()):
            out.append(_Built(claim, [], {}, f"study {claim.study} not in the database"))
            continue
        got = {value: (_drawn(units, claim.draws) if value != "probe" else units, values)
               for value, (units, values) in got.items()}
        parts = claim.parts(lambda value, got=got: got[value][0])
        out.append(_Built(claim, [p for p in parts if p is not None], got))
    return out


def _drawn(units: pd.DataFrame, cells: Sequence[Cells]) -> pd.DataFrame:
    """The units the declared ``cells`` select (their positions kept: they index the values)."""
    return units[selected(units, cells)] if cells else units


def _layout(units: pd.DataFrame, rows: np.ndarray, tasks: list[str]) -> np.ndarray:
    """``(runs, tasks)`` positions of a cell's counted units (-1: no run), each task's in seed order."""
    rows = np.asarray(rows, dtype=np.int64)
    rows = rows[units.counted.to_numpy(bool)[rows]]
    task = units.task.to_numpy()[rows]
    rows = rows[np.lexsort((units.seed.to_numpy()[rows], task))]
    task = units.task.to_numpy()[rows]
    columns = [rows[task == t] for t in tasks]
    out = np.full((max([len(c) for c in columns] + [0]), len(tasks)), -1, dtype=np.int64)
    for j, c in enumerate(columns):
        out[:len(c), j] = c
    return out


def matrices(built: Sequence[_Built], sims: int) -> tuple[dict[str, np.ndarray], list[Part], pd.DataFrame]:
    """Every part's cells as score matrices (``"sim|cell"`` for each simulation), the parts (``"sim|claim"``)
    and, per part, the runs and seeds behind it and what was excluded (``info``)."""
    cells: dict[str, np.ndarray] = {}
    parts: list[Part] = []
    info = []
    for b in built:
        for p in b.parts:
            tasks = sorted({t for value, rows in p.cells.values() for t in b.units[value][0].loc[rows, "task"]})
            layouts = {}
            for name, (value, rows) in p.cells.items():
                units, values = b.units[value]
                layout = _layout(units, rows, tasks)
                if layout.shape[0]:
                    layouts[name] = layout
                    padded = np.where(layout[None] >= 0, values.T[:, np.maximum(layout, 0)], np.nan)
                    for s in range(sims):
                        cells[f"{s}|{name}"] = padded[s]
            behind = [b.units[value][0].loc[rows] for value, rows in p.cells.values()]
            every = pd.concat(behind) if behind else pd.DataFrame(columns=UNIT_COLUMNS)
            counted = every[every.counted.astype(bool)]
            excluded = every[~every.counted.astype(bool)]
            info.append({"claim": b.claim.key, "part": p.name, "runs": counted.run_id.nunique(),
                         "seeds": counted.seed.nunique(), "excluded": len(excluded),
                         "needs": _needs(excluded, p, layouts)})
            for s in range(sims):
                parts.append(Part(f"{s}|{b.claim.key}", p.name, {f"{s}|{n}": w for n, w in p.weights.items()},
                                    p.detail))
    return cells, parts, pd.DataFrame(info, columns=["claim", "part", "runs", "seeds", "excluded", "needs"])


def _needs(excluded: pd.DataFrame, part: PartSpec, layouts: Mapping[str, np.ndarray]) -> str:
    """What is missing, in words: empty cells and how many of their runs are not counted yet, and why."""
    empty = [n for n in part.cells if n not in layouts]
    if not empty and excluded.empty:
        return ""
    why = excluded.reason.str.split(":").str[0].value_counts()
    reasons = ", ".join(f"{k} {n}" for k, n in why.items())
    if empty:
        return f"{len(empty)} of {len(part.cells)} cells without a counted run; {len(excluded)} runs to finish" + (
            f" ({reasons})" if reasons else "")
    return f"{len(excluded)} runs excluded ({reasons})"


def verdicts(source: Source, claims: Sequence[Claim] | None = None, level: float = LEVEL, reps: int = DEFAULT_REPS,
             seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(claims, parts)`` verdict tables of ``claims`` (default: every one) on ``source``'s data, at ``level``;
    the claims on an adaptive study at its per-look level (study.read.verdicts.look_level: its verdicts were
    decided at every look), said in ``attrs["adaptive"]`` (study -> words). With a simulated source of
    ``sims`` studies, every column ``claim`` is ``"sim|key"``."""

    claims = list(CLAIMS.values()) if claims is None else list(claims)
    waves = {c.study: source.waves(c.study) for c in claims}
    if not any(waves.values()):
        return _verdicts(source, claims, level, reps, seed)
    groups: dict[float, list[Claim]] = {}
    for c in claims:
        groups.setdefault(look_level(level, waves[c.study]) if waves[c.study] else level, []).append(c)
    tables = [_verdicts(source, members, at, reps, seed) for at, members in groups.items()]
    order = {c.key: i for i, c in enumerate(claims)}
    def joined(i: int) -> pd.DataFrame:
        frames = [t[i] for t in tables if len(t[i])] or [tables[0][i]]
        with warnings.catch_warnings():  # all-NA columns of MISSING claims: their dtype is the others'
            warnings.simplefilter("ignore", FutureWarning)
            frame = pd.concat(frames, ignore_index=True).infer_objects()
        return frame.sort_values(
            "claim", key=lambda k: k.map(order), kind="stable").reset_index(drop=True)

    by_claim, by_part = joined(0), joined(1)
    by_claim.attrs.update(tables[0][0].attrs)
    by_claim.attrs["simulated"] = any(t[0].attrs.get("simulated") for t in tables)
    by_claim.attrs["adaptive"] = {
        study: f"seeds in waves {'/'.join(map(str, w))}; its claims judged at {level:g}/{len(w)} = "
               f"{look_level(level, w):.4g} per look (Bonferroni over the looks)" for study, w in waves.items() if w}
    return by_claim, by_part


def _verdicts(source: Source, claims: list[Claim], level: float, reps: int, seed: int
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    built = build(source, claims)
    cells, parts, info = matrices(built, source.sims)
    by_claim, by_part = decide(cells, parts, level, reps, seed)
    if source.sims == 1:
        by_claim["claim"] = by_claim.claim.str.split("|", n=1).str[1]
        by_part["claim"] = by_part.claim.str.split("|", n=1).str[1]
        by_part = by_part.merge(info, on=["claim", "part"], how="left")
        behind = info[~info.part.isin(by_part[by_part.detail.astype(bool)].part)].groupby("claim", sort=False).agg(
            runs=("runs", "sum"), seeds=("seeds", "max"), excluded=("excluded", "sum"))
        by_claim = by_claim.join(behind, on="claim")
        lost = [b for b in built if b.missing]
        extra = pd.DataFrame([{"claim": b.claim.key, "verdict": MISSING, "parts": 0, "holds": 0, "contradicted": 0,
                               "undecided": 0, "missing": 0, "runs": 0, "seeds": 0, "excluded": 0, "needs": b.missing}
                              for b in lost])
        by_claim = pd.concat([by_claim, extra], ignore_index=True) if len(extra) else by_claim
        needs = by_part.groupby("claim").needs.agg(lambda n: "; ".join(x for x in n if x))
        by_claim["needs"] = by_claim.get("needs", pd.Series(index=by_claim.index, dtype=object)).fillna(
            by_claim.claim.map(needs)).fillna("")
        order = {c.key: i for i, c in enumerate(claims)}
        by_claim = by_claim.sort_values("claim", key=lambda k: k.map(order), kind="stable").reset_index(drop=True)
        meta = {c.key: (c.title, c.figure, c.study, c.finding) for c in claims}
        by_claim.insert(1, "title", by_claim.claim.map(lambda k: meta[k][0]))
        by_claim["figure"] = by_claim.claim.map(lambda k: meta[k][1])
        by_claim["study"] = by_claim.claim.map(lambda k: meta[k][2])
        by_claim["finding"] = by_claim.claim.map(lambda k: meta[k][3])
        by_claim["by"] = by_claim.claim.map({c.key: c.by for c in claims})
        by_claim.attrs["simulated"] = source.simulated
    return by_claim, by_part
