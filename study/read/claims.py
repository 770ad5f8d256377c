"""The paper's claims, each answered from the data: HOLDS, CONTRADICTED or UNDECIDED (docs/reports.md, "Claim
verdicts"), beside the artifacts they rest on.

A claim has the paper's words (``paper_data/claims.csv``, copied from its LaTeX; a test holds the copy), the study
and the figure it rests on, the value it compares (a run's final score, its score at a frame, a training metric,
a probe's hardness) and its parts: linear contrasts of cells' IQMs whose sign the claim states
(:class:`study.read.verdicts.Part`). The parts are built from the study's *registered* units (runs, or probe
results), so a cell whose runs are not finished is still named and says how many runs it needs; only counted
units (data.POLICY) enter a score matrix. Verdicts use one run as one sample (its mean final return), never one
episode: episodes of one run are not independent, and resampling them as if they were would narrow every
interval (the calibration shows how much).

Where the data come from is a :class:`Source`: the database (:class:`StoreSource`) or the plant of the simulate
executor drawn directly as arrays, many simulated studies at once (:mod:`study.launch.calibration`).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from agent.augment.vocabulary import FUSION_OPS as PAPER_ORDER
from agent.augment.vocabulary import HD_OPS, abbreviation
from study.read import verdicts as v
from study.reports.registry import Cells

# PAPER_ORDER: the fusion study's six ops, best first as the paper ranks them alone: Finding 4's "better" op of a
# pair is the one first there (fixed before the data, so that choosing it cannot favour the claim).
RETURN_SCALE = 1000.0
"""Returns are compared normalised (return / 1000), as the figures' IQMs."""
DEFAULT_REPS = 2000


@dataclasses.dataclass(frozen=True)
class PartSpec:
    name: str
    cells: Mapping[str, tuple[str, np.ndarray]]
    """cell name -> (value, row positions into that value's units)."""
    weights: Mapping[str, float]
    detail: bool = False


@dataclasses.dataclass(frozen=True)
class Claim:
    key: str
    finding: int | None
    study: str
    figure: str
    """The artifact (LaTeX label) it rests on: the report site links its verdict there."""
    values: tuple[str, ...]
    """What it compares: ``final`` (the final score), ``frame:F`` (the score at frame F), a training metric's
    name (its mean over training), ``probe`` (hardness of probe augmentations on policies)."""
    parts: Callable[[Callable[[str], pd.DataFrame]], list[PartSpec]]
    draws: tuple[Cells, ...] | None = None
    """The cells it rests on; None: those its figure draws (the figure's ``draws``). Probe hardness rests on the
    figure's policies and probe augmentations, which its reader applies."""

    def rests_on(self) -> tuple[Cells, ...]:
        from study.reports.registry import lookup

        return lookup(self.figure).draws if self.draws is None else self.draws

    @property
    def title(self) -> str:
        return _words()[self.key][0]

    @property
    def words(self) -> str:
        """The paper's words, as plain text."""
        import re

        from study.reports.registry import plain_text

        text = re.sub(r"\\(Figure|Table|Section)~?\\ref\{([^}]*)\}", r"\1 \2", _words()[self.key][1])
        return plain_text(text).replace("\\%", "%")


WORDS = Path(__file__).resolve().parents[1] / "reports" / "paper_data" / "claims.csv"
"""claim, title (ours, in words), words (the paper's LaTeX, verbatim: a test holds the copy)."""


@functools.cache
def _words() -> dict[str, tuple[str, str]]:
    with open(WORDS, newline="", encoding="utf-8") as f:
        return {row["claim"]: (row["title"], row["words"]) for row in csv.DictReader(f)}


# -- building parts from a study's units -------------------------------------------------------------------

def _rows(units: pd.DataFrame, **where) -> np.ndarray:
    keep = pd.Series(True, index=units.index)
    for name, wanted in where.items():
        column = units[name]
        if isinstance(wanted, float) and math.isinf(wanted):
            keep &= np.isinf(column.astype(float))
        elif isinstance(wanted, float) and math.isnan(wanted):
            keep &= column.isna()
        else:
            keep &= column == wanted
    return units.index[keep].to_numpy()


def _slope(levels: Sequence[float], sign: int) -> np.ndarray:
    """Weights whose contrast is ``sign`` times the least-squares slope of IQM over ``levels``."""
    x = np.asarray(levels, dtype=float)
    d = x - x.mean()
    return sign * d / (d ** 2).sum()


def _diversity_position(d: float, finite_max: float) -> float:
    """log2 D, unlimited one octave past the largest finite D (as the figures draw it)."""
    return math.log2(finite_max) + 1 if math.isinf(d) else math.log2(d)


def _name(*parts) -> str:
    return " ".join(str(p) for p in parts)


def _d(d: float) -> str:
    return "∞" if math.isinf(d) else f"{d:g}"


def _series(units: pd.DataFrame, level: str, fixed: Mapping[str, object]) -> list[tuple[float, np.ndarray]]:
    """``[(level value, rows)]`` of the cells of ``units`` where ``fixed`` holds, by increasing ``level``."""
    rows = _rows(units, **fixed)
    sub = units.loc[rows]
    return [(float(x), sub.index[sub[level] == x].to_numpy()) for x in sorted(sub[level].dropna().unique())]


def _trend_parts(claim: str, value: str, series: list[tuple[float, np.ndarray]], label: str, sign: int,
                 positions: Sequence[float] | None = None, what: str = "level") -> list[PartSpec]:
    """Two parts of one series: its last vs first level and its slope over every level (sign: +1 rises)."""
    if len(series) < 2:
        return []
    cells = {f"{claim}: {label} {what} {x:g}": (value, rows) for x, rows in series}
    names = list(cells)
    ends = {names[-1]: float(sign), names[0]: float(-sign)}
    slope = dict(zip(names, _slope(positions or [x for x, _ in series], sign), strict=True))
    ends_name = f"{label}: {'highest' if sign > 0 else 'lowest'} vs {'lowest' if sign > 0 else 'highest'} {what}"
    return [PartSpec(ends_name, {n: cells[n] for n in ends}, ends),
            PartSpec(f"{label}: trend over {len(series)} levels", cells, slope)]


def _finding_1(get) -> list[PartSpec]:
    units = get("final")
    units = units[units.op.isin(HD_OPS) & (units.strength_range == 0)]
    out = []
    for op in HD_OPS:
        for d in sorted(units.loc[units.op == op, "diversity"].unique(), key=lambda x: -x):
            series = _series(units, "strength", {"op": op, "diversity": float(d)})
            out += _trend_parts("finding-1", "final", series, f"{op} D={_d(d)}", -1, what="strength")
    return out


def _finding_2(get) -> list[PartSpec]:
    units = get("final")
    units = units[units.op.isin(HD_OPS)]
    out = []
    for d in sorted(units.diversity.unique(), key=lambda x: -x):
        cells, mod_narrow, mod_wide = {}, {}, {}
        ops = [op for op in HD_OPS if len(_series(units, "strength_range", {"op": op, "diversity": float(d)})) >= 3]
        for op in ops:
            series = _series(units, "strength_range", {"op": op, "diversity": float(d)})
            named = {f"finding-2: {op} D={_d(d)} range {x:g}": ("final", rows) for x, rows in series}
            names = list(named)
            cells.update(named)
            narrow, moderate, wide = names[0], names[len(names) // 2], names[-1]
            for target, other in ((mod_narrow, narrow), (mod_wide, wide)):
                target[moderate] = target.get(moderate, 0.0) + 1 / len(ops)
                target[other] = target.get(other, 0.0) - 1 / len(ops)
        if ops:
            for label, w in (("moderate vs narrowest range", mod_narrow), ("moderate vs widest range", mod_wide)):
                out.append(PartSpec(f"D={_d(d)}: {label} (mean over {len(ops)} ops)", {n: cells[n] for n in w}, w))
    return out


def _finding_3(get) -> list[PartSpec]:
    units = get("final")
    units = units[units.op.isin(HD_OPS)]
    out = []
    for op in HD_OPS:
        for s in sorted(units.loc[units.op == op, "strength"].dropna().unique()):
            series = _series(units, "diversity", {"op": op, "strength": float(s)})
            finite = [x for x, _ in series if math.isfinite(x)] or [1.0]
            positions = [_diversity_position(x, max(finite)) for x, _ in series]
            out += _trend_parts("finding-3", "final", series, f"{op} strength {s:g}", 1, positions, what="D")
    return out


def _finding_4(get) -> list[PartSpec]:
    units = get("final")
    singles = units[units.scheme.isna()]
    single_rows = {op: singles.index[singles.op == op].to_numpy() for op in PAPER_ORDER if (singles.op == op).any()}
    by_abbreviation = {abbreviation(op): op for op in PAPER_ORDER}
    out = []
    for scheme in ("composing", "sampling", "mixing"):
        pairs = units[(units.scheme == scheme) & units.ops.map(lambda o: isinstance(o, str) and o.count("+") == 1)]
        cells, weights = {}, {}
        keys = [p for p in sorted(pairs.ops.unique())
                if all(by_abbreviation.get(a) in single_rows for a in p.split("+"))]
        for pair in keys:
            better = min((by_abbreviation[a] for a in pair.split("+")), key=PAPER_ORDER.index)
            single, fused = f"finding-4: {better} alone", f"finding-4: {scheme} {pair}"
            cells[single] = ("final", single_rows[better])
            cells[fused] = ("final", pairs.index[pairs.ops == pair].to_numpy())
            weights[single] = weights.get(single, 0.0) + 1 / len(keys)
            weights[fused] = -1 / len(keys)
        if keys:
            out.append(PartSpec(f"{scheme}: the better op alone vs its pair (mean over {len(keys)} pairs)", cells,
                                weights))
    return out


def _versus(claim: str, value: str, units: pd.DataFrame, better: dict, worse: dict, label: str,
            detail: bool = False) -> PartSpec | None:
    a, b = _rows(units, **better), _rows(units, **worse)
    names = (f"{claim}: {label}: {_describe(better)}", f"{claim}: {label}: {_describe(worse)}")
    return PartSpec(label, {names[0]: (value, a), names[1]: (value, b)}, {names[0]: 1.0, names[1]: -1.0}, detail)


def _describe(where: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in where.items())


CYCAUG = {"scheme": "cycling", "ops": "PC+PR"}
DRQV2 = {"op": "pad_crop"}


def _table1(better: dict):
    def parts(get) -> list[PartSpec]:
        units = get("final")
        claim = "table1-cycaug" if better is CYCAUG else "table1-randpr"
        tasks = sorted(units.task.unique())
        out = [_versus(claim, "final", units, better, DRQV2, f"IQM over the {len(tasks)} tasks")]
        for task in tasks:
            mine = units[units.task == task]
            out.append(_versus(claim, "final", mine, better, DRQV2, task, detail=True))
        return out
    return parts


def _carla(get) -> list[PartSpec]:
    out = []
    for steps, value in (("100k", "frame:400000"), ("200k", "final")):
        out.append(_versus("carla-cycaug", value, get(value), CYCAUG, DRQV2, f"{steps} steps"))
    return out


def _stability(get) -> list[PartSpec]:
    out = []
    for metric in ("q_variance", "q_target_variance"):
        units = get(metric)
        for scheme in ("composing", "sampling", "mixing"):
            out.append(_versus("stability", metric, units, {"scheme": scheme}, {"scheme": "cycling"},
                               f"{metric}: {scheme} over CycAug"))
    return out


def _padresize(get) -> list[PartSpec]:
    units = get("probe")
    return [_versus("padresize-hardness", "probe", units, {"op": "pad_crop", "strength": 4.0},
                    {"op": "rand_pr", "strength": 16.0}, "hardness of PadCrop (pad 4) over Rand PR (strength 16)")]


def _quantities(get) -> list[PartSpec]:
    units = get("final")
    return [_versus("scalability-quantities", "final", units, {"scheme": "cycling", "ops": "PC+PR+CS"},
                    {"scheme": "cycling", "ops": "PC+PR"}, "CycAug PC+PR+CS over PC+PR")]


CLAIMS: dict[str, Claim] = {c.key: c for c in (
    Claim("finding-1", 1, "hardness", "Hardness", ("final",), _finding_1),
    Claim("finding-2", 2, "strength", "Strength Diversity", ("final",), _finding_2),
    Claim("finding-3", 3, "spatial", "Spatial Diversity", ("final",), _finding_3),
    Claim("finding-4", 4, "fusion", "Results of Type Diversity", ("final",), _finding_4),
    Claim("table1-cycaug", None, "dmc", "DM Control Results", ("final",), _table1(CYCAUG)),
    Claim("table1-randpr", None, "dmc", "DM Control Results", ("final",), _table1({"op": "rand_pr"})),
    Claim("carla-cycaug", None, "carla", "CARLA Results", ("frame:400000", "final"), _carla),
    Claim("stability", None, "stability", "Variance", ("q_variance", "q_target_variance"), _stability),
    Claim("padresize-hardness", None, "hardness_probe", "PadResize", ("probe",), _padresize),
    Claim("scalability-quantities", None, "scalability", "scalability", ("final",), _quantities),
)}
"""Every claim, in the order the verdict table prints them."""


def select(finding: int | None = None, keys: Sequence[str] | None = None) -> list[Claim]:
    from agent.errors import ConfigError

    claims = list(CLAIMS.values())
    if finding is not None:
        claims = [c for c in claims if c.finding == finding]
    if keys:
        unknown = sorted(set(keys) - set(CLAIMS))
        if unknown:
            raise ConfigError(f"no claim {', '.join(unknown)}; valid: {', '.join(CLAIMS)}")
        claims = [c for c in claims if c.key in keys]
    return claims


# -- where the units come from ----------------------------------------------------------------------------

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
        from study.reports.render import Context

        self.ctx = Context(store, protocol="runs")
        self._cache: dict = {}
        self.simulated = False

    def units(self, study: str, value: str):
        if (study, value) not in self._cache:
            self._cache[study, value] = self._read(study, value)
        return self._cache[study, value]

    def waves(self, study: str) -> tuple[int, ...] | None:
        if ("waves", study) not in self._cache:
            from study.launch.adaptive import registered_waves

            self._cache["waves", study] = registered_waves(self.ctx.store, study)
        return self._cache["waves", study]

    def _read(self, study: str, value: str):
        if study not in self.ctx.store.studies():
            return None
        sd = self.ctx.data(study)
        self.simulated |= sd.simulated
        if value == "probe":
            return self._probes(study)
        runs = sd.runs.reset_index(drop=True)
        if value == "final":
            score = sd.run_scores().set_index("run_id")["score"] / RETURN_SCALE
        elif value.startswith("frame:"):
            points = sd.curves[sd.curves.frame == int(value.split(":", 1)[1])]
            score = points.groupby("run_id")["mean_return"].mean() / RETURN_SCALE
        else:
            from study.store import reading

            m = reading.train_metrics(self.ctx.store, study, [value])
            score = m.groupby("run_id")["value"].mean()
        values = runs.run_id.map(score).astype(float).where(runs.counted.astype(bool))
        units = runs[UNIT_COLUMNS].copy()
        units["reason"] = units.reason.where(values.notna() | (units.reason != ""), "no value")
        units["counted"] = values.notna().to_numpy()
        return units, values.to_numpy()[:, None]

    def _probes(self, study: str):
        from study.reports import findings
        from study.reports.registry import lookup

        self.ctx.current = lookup("PadResize")
        h = findings.probe_hardness(self.ctx, study)
        runs = self.ctx.data(study).runs.set_index("run_id")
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
        got = {value: (_drawn(units, claim.rests_on()) if value != "probe" else units, values)
               for value, (units, values) in got.items()}
        parts = claim.parts(lambda value, got=got: got[value][0])
        out.append(_Built(claim, [p for p in parts if p is not None], got))
    return out


def _drawn(units: pd.DataFrame, cells: Sequence[Cells]) -> pd.DataFrame:
    """The units the declared ``cells`` select (their positions kept: they index the values)."""
    if not cells:
        return units
    keep = pd.Series(False, index=units.index)
    for sel in cells:
        keep |= sel.mask(units)
    return units[keep]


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


def matrices(built: Sequence[_Built], sims: int) -> tuple[dict[str, np.ndarray], list[v.Part], pd.DataFrame]:
    """Every part's cells as score matrices (``"sim|cell"`` for each simulation), the parts (``"sim|claim"``)
    and, per part, the runs and seeds behind it and what was excluded (``info``)."""
    cells: dict[str, np.ndarray] = {}
    parts: list[v.Part] = []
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
                parts.append(v.Part(f"{s}|{b.claim.key}", p.name, {f"{s}|{n}": w for n, w in p.weights.items()},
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


def _count(column: pd.Series) -> pd.Series:
    """A count column that may hold NaN (a claim with no counted run) as integers, 0 for none."""
    return pd.to_numeric(column, errors="coerce").fillna(0).astype(int)


def verdicts(source: Source, claims: Sequence[Claim] | None = None, level: float = v.LEVEL, reps: int = DEFAULT_REPS,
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
        groups.setdefault(v.look_level(level, waves[c.study]) if waves[c.study] else level, []).append(c)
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
               f"{v.look_level(level, w):.4g} per look (Bonferroni over the looks)" for study, w in waves.items() if w}
    return by_claim, by_part


def _verdicts(source: Source, claims: list[Claim], level: float, reps: int, seed: int
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    built = build(source, claims)
    cells, parts, info = matrices(built, source.sims)
    by_claim, by_part = v.decide(cells, parts, level, reps, seed)
    if source.sims == 1:
        by_claim["claim"] = by_claim.claim.str.split("|", n=1).str[1]
        by_part["claim"] = by_part.claim.str.split("|", n=1).str[1]
        by_part = by_part.merge(info, on=["claim", "part"], how="left")
        behind = info[~info.part.isin(by_part[by_part.detail.astype(bool)].part)].groupby("claim", sort=False).agg(
            runs=("runs", "sum"), seeds=("seeds", "max"), excluded=("excluded", "sum"))
        by_claim = by_claim.join(behind, on="claim")
        lost = [b for b in built if b.missing]
        extra = pd.DataFrame([{"claim": b.claim.key, "verdict": v.MISSING, "parts": 0, "holds": 0, "contradicted": 0,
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
        by_claim.attrs["simulated"] = source.simulated
    return by_claim, by_part


def _interval(effect: float, low: float, high: float, relative: float = math.nan) -> str:
    if not np.isfinite(effect):
        return "-"
    text = f"{effect:+.3f} [{low:+.3f}, {high:+.3f}]"
    return text + (f" ({relative:+.1%})" if np.isfinite(relative) else "")


def lines(by_claim: pd.DataFrame, by_part: pd.DataFrame | None = None, level: float = v.LEVEL) -> list[str]:
    """The verdict table as text: one line per claim, then (with ``by_part``) one per part."""
    from study.reports.render import SIMULATED, to_markdown

    out = [f"{SIMULATED}: these verdicts rehearse the analysis, they are not findings"] \
        if by_claim.attrs.get("simulated") else []
    out += [f"claim verdicts ({1 - level:.0%} stratified-bootstrap intervals of each IQM contrast, one run one "
           "sample; rule: docs/reports.md, Claim verdicts)"]
    out += [f"adaptive study {study}: {words} (docs/reports.md, Adaptive studies)"
            for study, words in by_claim.attrs.get("adaptive", {}).items()]
    table = pd.DataFrame({
        "claim": by_claim.claim, "verdict": by_claim.verdict,
        "effect [interval]": [_interval(e, lo, hi) for e, lo, hi in
                              zip(by_claim.effect, by_claim.low, by_claim.high, strict=True)],
        "parts held": [f"{h} of {n}" for h, n in zip(by_claim.holds, by_claim.parts, strict=True)],
        "runs": _count(by_claim.runs), "seeds": _count(by_claim.seeds),
        "excluded / needs": [n or (f"{int(e)} excluded" if e else "") for n, e in
                             zip(by_claim.needs, _count(by_claim.excluded), strict=True)]})
    out.append(to_markdown(table))
    if by_part is not None and len(by_part):
        parts = pd.DataFrame({
            "claim": by_part.claim, "part": by_part.part + np.where(by_part.detail, " (detail)", ""),
            "verdict": by_part.verdict,
            "effect [interval]": [_interval(*r) for r in
                                  zip(by_part.effect, by_part.low, by_part.high, by_part.relative, strict=True)],
            "runs": by_part.runs.fillna(0).astype(int), "seeds": by_part.seeds.fillna(0).astype(int),
            "excluded / needs": by_part.needs.fillna("")})
        out.append(to_markdown(parts))
    return out


PANEL_STYLE = (".verdicts td{white-space:normal}.badge.holds{background:#e3f4e6;color:#1b5e20}"
               ".badge.contradicted{background:#fde7ea;color:#8a0016}.badge.undecided{background:#fff5d6;"
               "color:#6b4e00}.badge.missing{background:#eee;color:#555}")


def panel_html(store, reps: int, seed: int, figures: Mapping[str, str], level: float = v.LEVEL) -> str:
    """The report site's verdict panel: per claim its title and the paper's words, a verdict badge, the effect
    and interval, the parts held, and a link to the figure it rests on (``figures``: artifact label -> the
    page's link to it; the artifact's section where the page has none)."""
    import html

    by_claim, _ = verdicts(StoreSource(store), None, level, reps, seed)
    e = lambda x: html.escape(str(x), quote=True)  # noqa: E731
    rows = []
    for r in by_claim.itertuples():
        claim = CLAIMS[r.claim]
        stem = _stem(claim.figure)
        link = figures.get(claim.figure, f"#{stem}")
        needs = f"<br><span class='behind'>{e(r.needs)}</span>" if r.needs else ""
        rows.append(f"<tr id='claim-{e(r.claim)}'><td><b>{e(claim.title)}</b><br><span class='caption'>"
                    f"{e(claim.words)}</span></td><td><span class='badge {r.verdict.lower()}'>{e(r.verdict)}</span>"
                    f"</td><td>{e(_interval(r.effect, r.low, r.high))}</td><td>{r.holds} of {r.parts}</td>"
                    f"<td>{int(r.runs or 0):,} runs, {int(r.seeds or 0)} seeds{needs}</td>"
                    f"<td><a href='{e(link)}'>{e(claim.figure)}</a></td></tr>")
    head = "".join(f"<th>{h}</th>" for h in ("claim (the paper's words)", "verdict", "effect [95% interval]",
                                                "parts held", "behind it", "figure"))
    return (f"<style>{PANEL_STYLE}</style><section class='artifact' id='verdicts'><h2>The paper's claims</h2>"
            f"<p class='caption'>Each claim answered from the data: the IQM contrast it states with its "
            f"{1 - level:.0%} stratified-bootstrap interval (one run one sample); HOLDS when every deciding part's "
            "interval lies on the claimed side, CONTRADICTED when one lies on the other at the Bonferroni level, "
            "else UNDECIDED (docs/reports.md, Claim verdicts).</p>"
            + "".join(f"<p class='caption'>Adaptive study {e(study)}: {e(words)} (docs/reports.md, Adaptive "
                      "studies).</p>" for study, words in by_claim.attrs.get("adaptive", {}).items())
            + "<div class='scroll'><table class='verdicts'>"
            f"<thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table></div></section>")


def _stem(label: str) -> str:
    from study.reports.registry import lookup

    return lookup(label).stem
