"""``study bench report``: a synthetic database shaped like the paper's experiments, and the time of
``study report --all`` on it.

The cells below mirror the paper (and the grids/ files named after the studies): the rethinking
studies train for 5e5 frames on cup_catch, finger_spin and cheetah_run, the fusion study for 1.5M
frames on quadruped_run, the DMC evaluation for 1.5M frames on 12 tasks; 10 seeds, an evaluation
every 10k frames with 10 episodes. Scores follow a made-up model (harder -> worse, more spatial
diversity -> better, CycAug best) only so that the figures have shape; they are not results.
"""

from __future__ import annotations

import math
import os
import resource
import time
from pathlib import Path

import numpy as np

from study.reports.data import FUSION_SCHEMES, cell_attributes
from study.store.synthetic import SyntheticStudy, build

RETHINK_TASKS = ("cup_catch", "finger_spin", "cheetah_run")
DMC_TASKS = ("acrobot_swingup", "cartpole_swingup_sparse", "cheetah_run", "finger_turn_easy", "finger_turn_hard",
             "hopper_hop", "quadruped_run", "quadruped_walk", "reach_duplo", "reacher_easy", "reacher_hard",
             "walker_run")
HD = ("pad_resize_hd", "crop_shift_hd", "translate_hd")
QUALITY = {"none": 0.35, "pad_crop": 1.0, "rand_pr": 1.0, "pad_resize_hd": 0.97, "crop_shift_hd": 0.9,
           "translate_hd": 0.8, "rotate": 0.6, "cutout": 0.55, "color_jitter": 0.45}
SCHEME = {"composing": 0.82, "sampling": 0.88, "mixing": 0.78, "cycling": 1.1}
TASK_BASE = {t: 250 + (i * 97) % 700 for i, t in enumerate(sorted({*DMC_TASKS, *RETHINK_TASKS, "walker_walk",
                                                                     "cartpole_balance"}))}
SIX = {"pad_resize_hd": (4, 8, 12, 16, 24), "crop_shift_hd": (4, 8, 12, 16, 24), "translate_hd": (4, 8, 12, 16, 24),
       "rotate": (5, 10, 15, 20, 30), "cutout": (8, 16, 24, 32, 40), "color_jitter": (0.1, 0.2, 0.3, 0.4, 0.5)}
SCALE = {"pad_resize_hd": 40, "crop_shift_hd": 30, "translate_hd": 25, "rotate": 40, "cutout": 60, "color_jitter": 1.0,
         "pad_crop": 30, "rand_pr": 60}
PARAM = {"rotate": "degrees", "cutout": "size", "pad_crop": "pad"}


def aug(name: str, **kw) -> dict:
    return {"augmentation": {"name": name, **kw}}


def quality(params: dict) -> float:
    a = cell_attributes(params)
    if a["scheme"]:
        members = params["augmentation"]["ops"]
        return SCHEME[a["scheme"]] * float(np.mean([quality({"augmentation": m}) for m in members]))
    op = a["op"]
    q = QUALITY.get(op, 0.5)
    if not math.isnan(a["strength"]):
        q *= math.exp(-a["strength"] / SCALE.get(op, 40))
    if not math.isnan(a["diversity"]):
        q *= 1 - 0.45 / (a["diversity"] ** 0.8)
    if not math.isnan(a["strength_range"]) and a["strength_range"] > 0:
        q *= 1 + 0.08 * a["strength_range"] / 8 - 0.06 * (a["strength_range"] / 8) ** 2
    return q


def level(params: dict, task: str) -> float:
    return min(1000.0, TASK_BASE.get(task, 500) * 1.3 * quality(params))


def _variance(params: dict, name: str, frames: np.ndarray) -> np.ndarray:
    scheme = params["augmentation"]["name"]
    base = {"cycling": 0.5, "sampling": 2.5, "composing": 1.8, "mixing": 1.5}.get(scheme, 1.0)
    return base * (0.2 + frames / frames.max()) * (1.3 if name == "q_target_variance" else 1.0)


def paper_studies(seeds: int = 10, scale: float = 1.0) -> list[SyntheticStudy]:
    every = max(10_000, int(round(10_000 / scale, -4)))
    kw = {"seeds": seeds, "eval_every_frames": every, "level": level}
    pc, pr = {"name": "pad_crop", "pad": 4}, {"name": "rand_pr", "strength": [0, 16]}
    six = [{"name": "pad_crop", "pad": 4}, {"name": "rand_pr", "strength": [0, 16]},
           {"name": "crop_shift_hd", "strength": 8}, {"name": "translate_hd", "strength": 8},
           {"name": "rotate", "degrees": 10}, {"name": "cutout", "size": 16}]
    hardness = [aug("none")] + [aug(op, **{PARAM.get(op, "strength"): s}) for op, levels in SIX.items()
                                for s in levels]
    strength = [aug(op, strength=[8 - w, 8 + w]) for op in HD for w in (0, 2, 4, 6, 8)]
    spatial = [aug(op, strength=s, diversity=d) for op in HD for s in (4, 8, 16) for d in (1, 2, 4, 8, None)]
    pairs = [(a, b) for i, a in enumerate(six) for b in six[i + 1:]]
    fusion = [{"augmentation": s} for s in six] + [aug(scheme, ops=[a, b]) for scheme in FUSION_SCHEMES[:3]
                                                  for a, b in pairs]
    dmc = [aug("none"), aug("pad_crop", pad=4), aug("rand_pr", strength=[0, 16]),
           aug("cycling", ops=[pc, pr], interval_steps=100_000)]
    stability = [aug(s, ops=[pc, pr]) for s in FUSION_SCHEMES]
    others = [{"name": "crop_shift_hd", "strength": 8}, {"name": "translate_hd", "strength": 8},
              {"name": "rotate", "degrees": 10}, {"name": "cutout", "size": 16}]
    scal = [aug("cycling", ops=[pc, o], interval_steps=100_000) for o in [pr, *others]]
    scal += [aug("cycling", ops=[pc, pr, o], interval_steps=100_000) for o in others]
    return [
        SyntheticStudy("motivation", ("walker_walk",), (aug("none"), aug("pad_crop", pad=4)), 1_000_000, **kw),
        SyntheticStudy("hardness", RETHINK_TASKS, tuple(hardness), 500_000, **kw),
        SyntheticStudy("strength", RETHINK_TASKS, tuple(strength), 500_000, **kw),
        SyntheticStudy("spatial", RETHINK_TASKS, tuple(spatial), 500_000, **kw),
        SyntheticStudy("fusion", ("quadruped_run",), tuple(fusion), 1_500_000, **kw),
        SyntheticStudy("dmc", DMC_TASKS, tuple(dmc), 1_500_000, **kw),
        SyntheticStudy("stability", ("quadruped_run",), tuple(stability), 500_000, metrics=("q_variance",
                       "q_target_variance"), metric_value=_variance, **kw),
        SyntheticStudy("scalability", ("quadruped_run", "walker_run"), tuple(scal), 1_500_000, **kw),
        SyntheticStudy("hardness_probe", ("cartpole_balance",), (aug("none"),), 500_000, **kw),
    ]


def _cpu_seconds() -> float:
    """User + system CPU of this process and its finished children (the drawing workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def from_grids(studies: list[SyntheticStudy], grids_dir: str | Path = "grids") -> tuple[list[SyntheticStudy],
                                                                                   list[str]]:
    """Replace a study's tasks, cells and budget by those of ``grids/<study>.yaml`` where that parses."""
    import dataclasses

    from agent.errors import AugstudyError
    from study.grid import load_grid

    out, sources = [], []
    for st in studies:
        path = Path(grids_dir) / f"{st.name}.yaml"
        try:
            grid = load_grid(path) if path.exists() else None
        except AugstudyError as e:
            grid, why = None, f"{path} does not load ({e})"
        else:
            why = f"{path} missing"
        if grid is None:
            out.append(st)
            sources.append(f"{st.name}: bench description ({why})")
            continue
        first = grid.runs[0].config
        out.append(dataclasses.replace(st, tasks=grid.tasks, cells=tuple(c.params for c in grid.cells),
                                       train_frames=first.train_frames, eval_episodes=first.eval_episodes,
                                       eval_every_frames=min(max(first.eval_every_frames, st.eval_every_frames),
                                                             first.train_frames)))
        sources.append(f"{st.name}: {path} ({len(grid.cells)} cells x {len(grid.tasks)} tasks)")
    return out, sources


def run_bench(db_path: str, *, rebuild: bool, scale: float, seeds: int, reps: int, out_dir: str,
              jobs: int = 2, grids_dir: str = "grids") -> list[str]:
    """Build (if needed) and time; returns the lines to print."""
    from study.reports import registry
    from study.reports.build import build as build_report
    from study.reports.render import Context
    from study.store import Store

    path = Path(db_path)
    lines = []
    if rebuild or not path.exists():
        for suffix in ("", "-wal", "-shm"):
            Path(f"{path}{suffix}").unlink(missing_ok=True)
        t = time.perf_counter()
        studies, sources = from_grids(paper_studies(seeds=seeds, scale=scale), grids_dir)
        lines += ["cells of " + s for s in sources]
        counts = build(f"sqlite:///{path.resolve()}", studies)
        lines.append(f"built {path} in {time.perf_counter() - t:.1f} s: "
                     + ", ".join(f"{k} {v:,}" for k, v in counts.items()))
    store = Store(f"sqlite:///{path.resolve()}")
    lines.append("database rows: " + ", ".join(f"{k} {v:,}" for k, v in store.row_counts().items()))
    t, cpu = time.perf_counter(), _cpu_seconds()
    ctx = Context(store, reps=reps)
    outcomes, _ = build_report(ctx, list(registry.load_all().values()), out_dir, index=True, code_version="bench",
                                 jobs=jobs)
    total, cpu = time.perf_counter() - t, _cpu_seconds() - cpu
    load = os.getloadavg()[0]
    drawn = sum(o.has_data for o in outcomes)
    lines.append(f"study report --all: {total:.1f} s for {len(outcomes)} artifacts ({drawn} with data), "
                 f"{reps} bootstrap repetitions, {jobs} processes; target < 60 s on 2 cores")
    per_study: dict[str, float] = {}
    for o in outcomes:
        per_study[o.study or "-"] = per_study.get(o.study or "-", 0.0) + o.cpu_seconds
    busiest = max(per_study, key=per_study.get)
    bound = max(cpu / jobs, per_study[busiest])
    lines.append(f"CPU time of the report (all processes): {cpu:.1f} s; busiest study {busiest!r} "
                 f"{per_study[busiest]:.1f} s; so about {bound:.1f} s wall on {jobs} idle cores "
                 f"(load average during this run: {load:.1f} on {os.cpu_count()} cores)")
    lines.append("CPU seconds per study: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(per_study.items())))
    return lines
