"""study/job/probe.py: what a probe files each augmentation under (its orchestration runs for real in
tests/study/launch/test_launcher_plans.py, and simulated in tests/study/test_rehearsal.py)."""

from __future__ import annotations

import dataclasses

import pytest

from agent.augment import AUGMENTATIONS, build
from study.job.probe import strength_of


@pytest.mark.parametrize("name", [n for n in AUGMENTATIONS if AUGMENTATIONS[n].strength_param])
def test_the_probe_files_every_op_under_its_own_strength(name):
    """Rotate's degrees and Cutout's size are strengths too (not 0, as when only `strength` and `pad` were read)."""
    cls = AUGMENTATIONS[name]
    default = next(f for f in dataclasses.fields(cls) if f.name == cls.strength_param)
    value = 0.3 if cls.strength_unit == "fraction" else 12
    spec = build({"name": name, cls.strength_param: value}).spec()
    assert strength_of(spec) == pytest.approx(value), (name, default.name)
    ranged = build({"name": name, cls.strength_param: [value / 2 if value < 1 else 4, value]}).spec()
    assert strength_of(ranged) == pytest.approx(((value / 2 if value < 1 else 4) + value) / 2)


def test_ops_without_a_strength_are_filed_at_zero():
    assert strength_of({"name": "none"}) == 0.0
    assert strength_of(build({"name": "cycling", "ops": ["pad_crop", "rand_pr"]}).spec()) == 0.0
