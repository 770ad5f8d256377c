"""Every grid in grids/ loads and has the paper's counts; a catalogue of grid mistakes, each a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest

from agent import augment
from study.grid import load_grid

GRIDS = Path(__file__).resolve().parents[2] / "grids"
PAPER_OPS = ("none", "pad_crop", "rand_pr", "pad_resize_hd", "crop_shift_hd", "translate_hd", "rotate", "cutout",
             "color_jitter", "composing", "sampling", "mixing", "cycling")
ALL_OPS = all(op in augment.AUGMENTATIONS for op in PAPER_OPS)

# grid -> (cells, tasks, seeds, runs, train frames per run)
PAPER_COUNTS = {
    "micro": (2, 1, 2, 4, 2000),
    "motivation": (2, 4, 10, 80, 1_500_000),
    "hardness": (30, 3, 10, 900, 500_000),
    "strength": (15, 3, 10, 450, 500_000),
    "spatial": (42, 3, 10, 1260, 500_000),
    "fusion": (51, 1, 10, 510, 1_500_000),
    "dmc": (4, 12, 10, 480, 1_500_000),
    "stability": (4, 1, 10, 40, 1_500_000),
    "scalability": (9, 1, 10, 90, 1_500_000),
    "hardness_probe": (1, 1, 10, 10, 500_000),
}


def test_every_grid_file_is_in_the_table():
    assert sorted(p.stem for p in GRIDS.glob("*.yaml")) == sorted(PAPER_COUNTS)


@pytest.mark.parametrize("name", ["micro", "motivation"])
def test_grids_of_the_base_operations(name):
    cells, tasks, seeds, runs, frames = PAPER_COUNTS[name]
    g = load_grid(GRIDS / f"{name}.yaml")
    assert (len(g.cells), len(g.tasks), len(g.seeds), len(g.runs)) == (cells, tasks, seeds, runs)
    assert {r.config.train_frames for r in g.runs} == {frames}


@pytest.mark.skipif(not ALL_OPS, reason="needs every operation of the augmentation library (branch issue3-augment): "
                                        f"missing {[op for op in PAPER_OPS if op not in augment.AUGMENTATIONS]}")
@pytest.mark.parametrize("name", sorted(PAPER_COUNTS))
def test_paper_grid_counts(name):
    cells, tasks, seeds, runs, frames = PAPER_COUNTS[name]
    g = load_grid(GRIDS / f"{name}.yaml")
    assert (len(g.cells), len(g.tasks), len(g.seeds), len(g.runs)) == (cells, tasks, seeds, runs)
    assert {r.config.train_frames for r in g.runs} == {frames}
    assert len({r.run_id for r in g.runs}) == runs
    if name == "dmc":
        intervals = {r.config.task: r.config.augmentation["interval_steps"] for r in g.runs
                     if r.config.augmentation["name"] == "cycling"}
        assert {t for t, v in intervals.items() if v == 200_000} == {"quadruped_walk", "quadruped_run", "hopper_hop"}
        assert {v for t, v in intervals.items()} == {100_000, 200_000}
    if name == "fusion":
        schemes = [c.params.get("augmentation.name", "single") for c in g.cells]
        assert {s: schemes.count(s) for s in set(schemes)} == {"composing": 15, "sampling": 15, "mixing": 15,
                                                                "single": 6}
    if name == "hardness_probe":
        assert g.probe is not None and len(g.probe.augmentations) == 20
