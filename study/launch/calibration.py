"""The claim verdicts, calibrated: many simulated studies of the real grids at once, drawn as arrays from the
simulate executor's plant (:mod:`study.job.simulate`: the same levels, profiles and seed-to-seed spread its runs
get), judged in one vectorised pass (:func:`study.read.claim_verdicts.verdicts` on a :class:`PlantSource`).

- :func:`wrong_rates`: under the ``null`` profile (no effect anywhere) how often each part, and each claim, is
  wrongly decided (HOLDS or CONTRADICTED); the rule promises at most the level.
- :func:`power`: under ``as_paper`` how often each claim HOLDS, at a number of seeds.

``study bench verdicts`` prints both at full size; tests/study/read/test_verdicts.py runs a small calibration.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pandas as pd

from agent.augment.vocabulary import cell_attributes
from study.job import simulate
from study.read.claim_verdicts import RETURN_SCALE, UNIT_COLUMNS, Source, verdicts
from study.read.verdicts import CONTRADICTED, HOLDS, LEVEL


@functools.lru_cache(maxsize=64)
def _load_grid(path: Path, mtime: float, seeds: int | None):
    """A grid file at ``seeds`` seeds, loaded once per version of the file (loading takes about a second)."""
    from study.grid import load_grid

    return load_grid(path, {} if seeds is None else {"seeds": seeds})


def grid_file(path: Path, seeds: int | None = None):
    """The grid in ``path`` (at ``seeds`` seeds, None: its own), loaded once per version of the file."""
    return _load_grid(path.resolve(), path.stat().st_mtime, seeds)


class PlantSource(Source):
    """``sims`` simulated studies of each grid in ``grids_dir`` under plant profile ``plant``, at ``seeds``
    seeds (default: the grid's own), every run counted."""

    def __init__(self, grids_dir: str | Path, plant: str, sims: int, seeds: int | None = None, seed: int = 0):
        self.grids_dir, self.plant, self.sims, self.seeds, self.seed = Path(grids_dir), simulate.profile(plant), \
            sims, seeds, seed
        self._cache: dict = {}

    def adopt(self, grid) -> None:
        """Simulate this already loaded ``grid`` for its study (not the file of that name in ``grids_dir``)."""
        self._cache[grid.name] = (grid, self._base(grid))

    def _grid(self, study: str):
        if study not in self._cache:
            path = self.grids_dir / f"{study}.yaml"
            grid = grid_file(path, self.seeds) if path.exists() else None
            self._cache[study] = None if grid is None else (grid, self._base(grid))
        return self._cache[study]

    def _base(self, grid) -> tuple[pd.DataFrame, np.ndarray, np.ndarray]:
        """The grid's runs as units, each run's level and its seed-to-seed noise ``(runs, sims)``."""
        rows, levels, spread = [], {}, []
        for r in grid.runs:
            a = cell_attributes(r.config.augmentation)
            rows.append({"run_id": r.run_id, "cell": r.cell_key, "task": r.config.task, "seed": r.config.seed,
                         "counted": True, "reason": "", **{k: a[k] for k in UNIT_COLUMNS[6:]}})
            key = (r.cell_key, r.config.task)
            if key not in levels:
                levels[key] = simulate.level(r.config, self.plant)
            spread.append(simulate.run_noise(r.config.task, self.plant))
        units = pd.DataFrame(rows, columns=UNIT_COLUMNS)
        level = np.array([levels[(r.cell_key, r.config.task)] for r in grid.runs])
        rng = np.random.default_rng([self.seed, *grid.name.encode()])
        z = rng.standard_normal((len(grid.runs), self.sims))
        return units, level, np.maximum(0.0, level[:, None] * (1 + np.asarray(spread)[:, None] * z))

    def units(self, study: str, value: str):
        got = self._grid(study)
        if got is None:
            return None
        grid, (units, _, target) = got
        rng = np.random.default_rng([self.seed, *f"{study}\0{value}".encode()])
        config = grid.runs[0].config
        if value == "probe":
            return self._probes(grid, units, rng)
        if value == "final" or value.startswith("frame:"):
            frame = config.final_frame if value == "final" else int(value.split(":", 1)[1])
            mean = target * (1 - math.exp(-4.0 * frame / config.final_frame))
            episodes = config.eval_episodes
            noise = simulate.EPISODE_NOISE * np.maximum(target, 1.0) / math.sqrt(episodes)
            return units, np.clip(mean + noise * rng.standard_normal(mean.shape), 0, 1000) / RETURN_SCALE
        frames = [f for f in config.eval_frames() if f]
        growth = float(np.mean([0.2 + f / config.final_frame for f in frames]))
        scale = np.array([simulate.variance(s, self.plant) for s in units.scheme])[:, None]
        scale = scale * (1.3 if value == "q_target_variance" else 1.0)
        spread = 0.1 / math.sqrt(max(1, len(frames)))
        return units, scale * growth * np.exp(spread * rng.standard_normal((len(units), self.sims)))

    def _probes(self, grid, units: pd.DataFrame, rng):
        from agent import augment

        specs = [augment.build(s).spec() for s in (grid.probe.augmentations if grid.probe else ())]
        rows, hardness = [], []
        for spec in specs:
            a = cell_attributes(spec)
            strength = augment.strength_of(spec)
            k = simulate.probe_hardness(spec["name"], self.plant)
            ratio = 1 + (0.0 if math.isnan(strength) else k * strength)
            eps = simulate.EPISODE_NOISE / math.sqrt(grid.probe.episodes) * rng.standard_normal((len(units), self.sims))
            hardness.append(ratio / (1 + ratio * eps))
            rows.append(units.assign(op=a["op"], strength=a["strength"], strength_range=a["strength_range"],
                                     diversity=a["diversity"], scheme=None, ops=None))
        if not rows:
            return units.iloc[:0], np.empty((0, self.sims))
        return pd.concat(rows, ignore_index=True), np.concatenate(hardness)


def _split(table: pd.DataFrame) -> pd.DataFrame:
    sim, claim = table.claim.str.split("|", n=1).str[0], table.claim.str.split("|", n=1).str[1]
    return table.assign(sim=sim.astype(int), claim=claim)


def wrong_rates(grids_dir, sims: int, seeds: int | None = None, reps: int = 1000, level: float = LEVEL,
                claims=None, seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Under ``null``: per claim and per part, the fraction of ``sims`` studies wrongly decided (HOLDS or
    CONTRADICTED). Columns: claim, (part), wrong, holds, contradicted, sims. ``attrs["per_study"]`` of the
    parts' table: ``(sims,)`` the share of parts each study decided wrongly (the studies are independent,
    the parts of one study are not: the spread of the pooled rate is measured over studies)."""
    source = PlantSource(grids_dir, "null", sims, seeds, seed)
    by_claim, by_part = (_split(t) for t in verdicts(source, claims, level, reps, seed))
    out = []
    for table, keys in ((by_claim, ["claim"]), (by_part, ["claim", "part"])):
        g = table.groupby(keys, sort=False).verdict
        out.append(pd.DataFrame({"holds": g.agg(lambda x: (x == HOLDS).mean()),
                                 "contradicted": g.agg(lambda x: (x == CONTRADICTED).mean()),
                                 "sims": g.size()}).assign(wrong=lambda d: d.holds + d.contradicted).reset_index())
    out[1].attrs["per_study"] = by_part.verdict.isin((HOLDS, CONTRADICTED)).groupby(by_part.sim).mean().to_numpy()
    return out[0], out[1]


def power(grids_dir, sims: int, seeds: int, reps: int = 1000, level: float = LEVEL, claims=None,
          seed: int = 0, plant: str = "as_paper") -> pd.DataFrame:
    """Per claim: how often it HOLDS (and is CONTRADICTED) in ``sims`` studies under ``plant`` at ``seeds``."""
    source = PlantSource(grids_dir, plant, sims, seeds, seed)
    by_claim, _ = verdicts(source, claims, level, reps, seed)
    g = _split(by_claim).groupby("claim", sort=False).verdict
    return pd.DataFrame({"holds": g.agg(lambda x: (x == HOLDS).mean()),
                         "contradicted": g.agg(lambda x: (x == CONTRADICTED).mean()),
                         "sims": g.size()}).reset_index().assign(seeds=seeds)
