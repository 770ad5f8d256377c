"""Adaptive studies: seeds run in waves, and a cell gets the next wave only while a claim part that uses it is
still UNDECIDED (docs/reports.md, "Adaptive studies").

A grid's ``adaptive: {waves: [3, 5, 10]}`` names the seed counts after which the claims the study serves are
looked at (the last is the grid's seed count). At look ``k`` every claim part is judged at the per-look level
``level / len(waves)`` (Bonferroni over the planned looks: under no effect a part is wrongly decided at some
look with chance at most ``level``, whatever the looks' correlation), each cell on its first ``waves[k]``
seeds (a cell stopped earlier on the seeds it had). A cell whose every claim part is decided stops; its
remaining seeds are *skipped*. Cells no claim uses get every seed (their figures are still drawn).

The schedule is a pure function of the data (:func:`schedule`): the database's finished runs
(:class:`study.read.claim_verdicts.StoreSource`) or many simulated studies at once
(:class:`study.launch.calibration.PlantSource`), so relaunching after a wave, on any host, continues from
what the database holds, and the calibration judges the very rule the launcher follows. A seed is known by its
rank among the grid's seeds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from study.read import claim_verdicts
from study.read.claims import CLAIMS, Claim
from study.read.verdicts import LEVEL, MISSING, UNDECIDED, decide, look_level
from study.read.waves import registered_waves

REPS = 1000
"""Bootstrap samples of each look (a decision, not a figure: fewer than the report's)."""


class Truncated(claim_verdicts.Source):
    """``source``'s units with each cell's values cut to its first ``limit`` seeds (``limit``: ``(cells, sims)``
    seed counts, cells in ``cells`` order): what a study stopped as ``limit`` says would hold."""

    def __init__(self, source: claim_verdicts.Source, cells: Sequence[str], limit: np.ndarray):
        self.source, self.sims, self.simulated = source, source.sims, source.simulated
        self.index = {c: i for i, c in enumerate(cells)}
        self.limit = limit

    def units(self, study: str, value: str):
        got = self.source.units(study, value)
        if got is None:
            return None
        units, values = got
        rank = seed_rank(units)
        row = units.cell.map(self.index)
        known = row.notna().to_numpy()
        allowed = np.full(values.shape, True)
        allowed[known] = rank[known, None] < self.limit[row[known].astype(int).to_numpy()]
        return units, np.where(allowed, values, np.nan)


def seed_rank(units: pd.DataFrame) -> np.ndarray:
    """Each unit's seed as its rank among the units' seeds (0: the grid's first seed)."""
    order = {s: i for i, s in enumerate(sorted(units.seed.dropna().unique()))}
    return units.seed.map(order).fillna(np.inf).to_numpy(float)


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Where an adaptive study stands: ``cells`` (its cells), ``seeds`` ``(cells, sims)`` the seeds each cell
    runs (a stopped cell's are final), ``stopped`` ``(cells, sims)`` the look after which it stopped (-1: still
    running seeds), ``look`` the looks made, and the last look's verdicts."""

    cells: tuple[str, ...]
    waves: tuple[int, ...]
    seeds: np.ndarray
    stopped: np.ndarray
    look: int
    by_part: pd.DataFrame | None = None
    undecided: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    """cell -> the parts still undecided that kept it running, at the last look (first simulation)."""
    serves: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    """cell -> the claim parts that read it ("claim: part"): those decided when it stopped."""


def claims_of(study: str) -> list[Claim]:
    return [c for c in CLAIMS.values() if c.study == study]


def part_cells(built: Sequence) -> dict[tuple[str, str], set[str]]:
    """``(claim, part) -> the study cells its contrast reads`` (deciding parts only)."""
    out: dict[tuple[str, str], set[str]] = {}
    for b in built:
        for p in b.parts:
            if p.detail:
                continue
            out[b.claim.key, p.name] = {c for value, rows in p.cells.values()
                                        for c in b.units[value][0].loc[rows, "cell"]}
    return out


def schedule(source: claim_verdicts.Source, study: str, cells: Sequence[str], waves: Sequence[int],
             wave_done: Callable[[int, np.ndarray], bool] = lambda k, seeds: True, level: float = LEVEL,
             reps: int = REPS, seed: int = 0) -> Schedule:
    """The waves of ``study`` on ``source``: every cell starts with ``waves[0]`` seeds; after each wave whose
    runs are finished (``wave_done(k, seeds)``, ``seeds`` ``(cells, sims)``: default, always: simulated data
    are all there), the claims on ``study`` are judged on what each cell has at :func:`study.read.verdicts.look_level`, and a
    cell every one of whose claim parts is decided stops; the others get the next wave."""
    cells, sims = tuple(cells), source.sims
    seeds = np.full((len(cells), sims), waves[0])
    stopped = np.full((len(cells), sims), -1)
    claims = claims_of(study)
    by_part, undecided, serves, look = None, {}, {}, 0
    for k in range(len(waves)):
        if not wave_done(k, seeds):
            break
        look = k + 1
        if k == len(waves) - 1:
            break
        keep = np.ones_like(seeds, dtype=bool)  # nothing to decide: every cell gets every wave
        if claims:
            keep, by_part, undecided, uses = _look(Truncated(source, cells, seeds), cells, claims,
                                                   look_level(level, waves), reps, seed + k)
            serves = serves or {c: sorted(f"{claim}: {part}" for (claim, part), members in uses.items()
                                          if c in members) for c in cells}
        running = stopped < 0
        stopped[running & ~keep] = k
        seeds = np.where(running & keep, waves[k + 1], seeds)
    return Schedule(cells, tuple(waves), seeds, stopped, look, by_part, undecided, serves)


def _look(truncated: Truncated, cells: tuple[str, ...], claims, level: float, reps: int, seed: int):
    """One look at ``claims`` on ``truncated`` at ``level``: ``(keep, by_part, undecided, uses)``, ``keep`` ``(cells,
    sims)`` the cells a part still undecided uses (or that no claim uses) in each simulation, ``by_part`` the
    deciding parts' verdicts, ``undecided`` cell -> the parts that keep it running (first simulation), ``uses``
    :func:`part_cells`."""
    at = {c: i for i, c in enumerate(cells)}
    built = claim_verdicts.build(truncated, claims)
    uses = part_cells(built)
    matrices, parts, _ = claim_verdicts.matrices(built, truncated.sims)
    _, by_part = decide(matrices, parts, level, reps, seed)
    by_part = by_part[~by_part.detail.astype(bool)]
    sim = by_part.claim.str.split("|", n=1).str[0].astype(int).to_numpy()
    key = by_part.claim.str.split("|", n=1).str[1].to_numpy()
    open_ = np.isin(by_part.verdict.to_numpy(), (UNDECIDED, MISSING))
    keep, undecided = np.zeros((len(cells), truncated.sims), dtype=bool), {}
    for s, claim, part in zip(sim[open_], key[open_], by_part.part[open_], strict=True):
        for c in (c for c in uses.get((claim, part), ()) if c in at):
            keep[at[c], s] = True
            if s == 0:
                undecided.setdefault(c, []).append(f"{claim}: {part}")
    used = np.zeros(len(cells), dtype=bool)
    for members in uses.values():
        used[[at[c] for c in members if c in at]] = True
    return keep | ~used[:, None], by_part, undecided, uses  # a cell no claim decides gets every seed (figures)


# -- the database ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Plan:
    """What an adaptive launch does now: ``run`` the runs of the current wave not done yet; ``skipped`` the
    runs of stopped cells (run id -> why); ``complete`` once the last look is made; ``decisions`` in words."""

    wave: int
    run: tuple[str, ...]
    skipped: dict[str, str]
    complete: bool
    decisions: tuple[str, ...]
    running_cells: int
    level: float
    done: int = 0
    """Runs of the grid done."""
    frames_skipped: int = 0
    """Training frames of the skipped runs: what the adaptive study saves against the full grid."""
    frames_done: int = 0


def plan(store, grid, waves: Sequence[int], level: float = LEVEL, reps: int = REPS, seed: int = 0) -> Plan:
    """The current wave of ``grid`` (registered in ``store``) from the database: which of its runs to launch,
    which are skipped and why, and every stop decision made so far."""
    runs = pd.DataFrame([{"run_id": r.run_id, "cell": r.cell_key, "seed": r.config.seed} for r in grid.runs])
    label = {c.key: c.label for c in grid.cells}
    order = {s: i for i, s in enumerate(sorted(grid.seeds))}  # a seed is its rank (seed_rank)
    runs["rank"] = runs.seed.map(order)
    states = store.run_states(list(runs.run_id))
    runs["done"] = runs.run_id.map(lambda rid: states[rid]["status"] == "done")
    source = _CellKeyed(claim_verdicts.StoreSource(store), grid)
    cells = [c.key for c in grid.cells]
    at = {c: i for i, c in enumerate(cells)}
    position = runs.cell.map(at).to_numpy()

    def wave_done(k: int, seeds: np.ndarray) -> bool:
        wanted = runs["rank"].to_numpy() < seeds[position, 0]
        return bool(runs.done[wanted].all())

    got = schedule(source, grid.name, cells, waves, wave_done, level, reps, seed)
    limit = got.seeds[position, 0]
    wanted = runs["rank"].to_numpy() < limit
    stop = got.stopped[position, 0]
    skipped = {r.run_id: f"adaptive study {grid.name}: cell {label[r.cell]} stopped after wave {s + 1} ({waves[s]} "
               f"seeds): every claim part it serves was decided ({'; '.join(got.serves.get(r.cell, ()))})"
               for r, w, s in zip(runs.itertuples(), wanted, stop, strict=True) if not w and s >= 0 and not r.done}
    decisions = tuple(f"cell {label[c]}: stopped after wave {got.stopped[i, 0] + 1} ({waves[got.stopped[i, 0]]} "
                      "seeds), every claim part it serves decided" for i, c in enumerate(cells)
                      if got.stopped[i, 0] >= 0)
    complete = got.look == len(waves)
    todo = () if complete else tuple(runs.run_id[wanted & ~runs.done.to_numpy()])
    frames = runs.run_id.map({r.run_id: r.config.train_frames for r in grid.runs})
    return Plan(got.look, todo, skipped, complete, decisions, int((got.stopped[:, 0] < 0).sum()),
                look_level(level, waves), int(runs.done.sum()), int(frames[runs.run_id.isin(skipped)].sum()),
                int(frames[runs.done].sum()))


class _CellKeyed(claim_verdicts.Source):
    """The database's units of a grid's study with ``cell`` as the grid's cell key (the database labels them)."""

    def __init__(self, source: claim_verdicts.StoreSource, grid):
        self.source, self.sims, self.simulated = source, 1, False
        self.key_of = {r.run_id: r.cell_key for r in grid.runs}

    def units(self, study: str, value: str):
        got = self.source.units(study, value)
        if got is None:
            return None
        units, values = got
        self.simulated = self.source.simulated
        return units.assign(cell=units.run_id.map(self.key_of).fillna(units.cell)), values


# -- rehearsed on simulated studies ---------------------------------------------------------------------------

def rehearse(grids_dir, study: str, plant: str, sims: int, waves: Sequence[int], level: float = LEVEL,
             reps: int = REPS, seed: int = 0) -> dict:
    """``sims`` simulated studies of ``study`` under ``plant``, each run adaptively and in full: per part the
    share of studies where the adaptive verdict (its last look, :func:`study.read.verdicts.look_level`) equals the full study's (at
    ``level``), where each is decided (HOLDS or CONTRADICTED: wrong under ``null``), the adaptive one at any
    look; and the GPU-hour share (frames of the runs made over the full grid's)."""
    from study.launch import calibration

    source = calibration.PlantSource(grids_dir, plant, sims, waves[-1], seed)
    grid, _ = source._grid(study)
    cells = [c.key for c in grid.cells]
    claims = claims_of(study)
    got = schedule(source, study, cells, waves, level=level, reps=reps, seed=seed)
    _, full = claim_verdicts.verdicts(source, claims, level, reps, seed)
    _, final = claim_verdicts.verdicts(Truncated(source, cells, got.seeds), claims, look_level(level, waves), reps,
                           seed + len(waves))
    full, final = full[~full.detail.astype(bool)], final[~final.detail.astype(bool)]
    decided = ~final.verdict.isin((UNDECIDED, MISSING))
    ever = decided.to_numpy() | _ever_decided(source, study, cells, got, waves, level, reps, seed, final)
    return {"study": study, "plant": plant, "sims": sims, "parts": len(full) // max(sims, 1),
            "agreement": float((final.verdict.to_numpy() == full.verdict.to_numpy()).mean()),
            "decided_any_look": float(ever.mean()), "decided_full": float((~full.verdict.isin(
                (UNDECIDED, MISSING))).mean()),
            "gpu_share": float(frame_share(grid, got.seeds).mean()),
            "frames": float(sum(r.config.train_frames for r in grid.runs)), "looks": got.look}


def _ever_decided(source, study, cells, got: Schedule, waves, level, reps, seed, final) -> np.ndarray:
    """Per part of ``final``'s rows: whether some earlier look decided it (HOLDS or CONTRADICTED)."""
    ever = np.zeros(len(final), dtype=bool)
    for k in range(len(waves) - 1):
        # the seeds each cell had at look k: its wave's, or its final count if it stopped before
        seeds = np.where((got.stopped >= 0) & (got.stopped < k), got.seeds, np.minimum(got.seeds, waves[k]))
        _, table = claim_verdicts.verdicts(Truncated(source, cells, seeds), claims_of(study), look_level(level, waves), reps,
                               seed + k)
        table = table[~table.detail.astype(bool)]
        ever |= ~table.verdict.isin((UNDECIDED, MISSING)).to_numpy()
    return ever


def registered_grid(store, study: str):
    """``(grid as registered, its waves)`` of an adaptive ``study``, else None."""
    from study.errors import ConfigError
    from study.grid import parse_grid

    waves = registered_waves(store, study)
    if not waves:
        return None
    path, text = store.study_grid(study)
    try:
        return parse_grid(text, path or study), waves
    except (ConfigError, OSError):
        return None


def _adaptive_plans(store, studies: Sequence[str]):
    """``(study, grid as registered, waves, plan now)`` for each adaptive study of ``studies``."""
    for study in studies:
        got = registered_grid(store, study)
        if got is not None:
            grid, waves = got
            yield study, grid, waves, plan(store, grid, waves)


def status_lines(store, studies: Sequence[str], fps: float) -> list[str]:
    """Per adaptive study of ``studies``: its wave, the cells still running seeds, the runs skipped, and the
    GPU-hours (at ``fps`` frames/s) spent and saved against the full grid, one line each."""
    out = []
    for study, grid, waves, now in _adaptive_plans(store, studies):
        hours = lambda frames: frames / fps / 3600  # noqa: E731
        where = f"every wave done, {now.running_cells} of {len(grid.cells)} cells got every seed" if now.complete \
            else f"wave {now.wave + 1} of {len(waves)}, {now.running_cells} of {len(grid.cells)} cells still running seeds"
        out.append(f"{study}: adaptive (waves {'/'.join(map(str, waves))}, level {now.level:.4g} per look), {where}, "
                   f"{len(now.skipped)} runs skipped; {hours(now.frames_done):,.1f} GPU-hours spent, {hours(now.frames_skipped):,.1f} saved "
                   f"of the full grid's {hours(sum(r.config.train_frames for r in grid.runs)):,.1f} (at {fps:g} "
                   "frames/s)")
    return out


def frame_share(grid, seeds: np.ndarray) -> np.ndarray:
    """``(sims,)`` the share of ``grid``'s training frames its runs make when each cell runs ``seeds``
    ``(cells, sims)`` seeds (cells in grid order)."""
    at = {c.key: i for i, c in enumerate(grid.cells)}
    frames = np.array([r.config.train_frames for r in grid.runs], dtype=float)
    order = {s: i for i, s in enumerate(sorted(grid.seeds))}
    rank = np.array([order[r.config.seed] for r in grid.runs])
    kept = rank[:, None] < seeds[[at[r.cell_key] for r in grid.runs]]
    return (frames[:, None] * kept).sum(axis=0) / frames.sum()


def dry_run_line(grid, waves: Sequence[int], fps: float, sims: int = 20, reps: int = 300) -> str:
    """``study launch --dry-run``'s account of an adaptive grid: its GPU-hours at worst (every seed), expected
    (``sims`` studies simulated under the ``as_paper`` plant, whose claims the paper states true) and at least
    (the first wave alone)."""
    from study.launch import calibration

    full = sum(r.config.train_frames for r in grid.runs) / fps / 3600
    first = float(frame_share(grid, np.full((len(grid.cells), 1), waves[0]))[0])
    source = calibration.PlantSource(Path(grid.path).parent, "as_paper", sims, None, 0)
    source.adopt(grid)
    got = schedule(source, grid.name, [c.key for c in grid.cells], waves, reps=reps)
    expected = float(frame_share(grid, got.seeds).mean())
    return (f"adaptive (waves {'/'.join(map(str, waves))}, level {look_level(LEVEL, waves):.4g} per look): worst "
            f"case ~{full:,.1f} GPU-hours (every seed), expected ~{expected * full:,.1f} ({expected:.0%}; {sims} "
            f"studies simulated under the as_paper plant), at least ~{first * full:,.1f} (the first wave)"
            + ("" if claims_of(grid.name) else f"; no claim rests on study {grid.name}: every seed runs"))
