"""Fusion schemes and CycAug (agent/augment/fusion.py)."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.augment import build


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def batch(n=12, c=3, size=16, seed=1) -> torch.Tensor:
    return torch.rand(n, c, size, size, generator=gen(seed)) * 255


def test_composing_applies_the_ops_in_sequence():
    op = build({"name": "composing", "ops": ["pad_crop", {"name": "cutout", "size": 4}]})
    x = batch()
    p = op.sample(x.shape, generator=gen(), device="cpu")
    assert p["order"] == [0, 1]
    expected = op.ops[1].apply(op.ops[0].apply(x, p["members"][0]), p["members"][1])
    assert torch.equal(op.apply(x, p), expected)


def test_composing_random_order_draws_a_permutation_per_batch():
    op = build({"name": "composing", "ops": ["pad_crop", "rand_pr", "rotate"], "order": "random"})
    g = gen()
    orders = {tuple(op.sample((2, 3, 8, 8), generator=g, device="cpu")["order"]) for _ in range(60)}
    assert len(orders) == 6 and all(sorted(o) == [0, 1, 2] for o in orders)


def test_sampling_gives_each_sample_one_op_with_its_own_parameters():
    op = build({"name": "sampling", "ops": [{"name": "translate_hd", "strength": 4}, {"name": "cutout", "size": 5}]})
    x = batch(n=40)
    p = op.sample(x.shape, generator=gen(), device="cpu")
    out = op.apply(x, p)
    counts = torch.bincount(p["choice"], minlength=2)
    assert counts.sum() == 40 and (counts > 0).all()
    for k, member in enumerate(op.ops):
        idx = p["index"][k]
        assert torch.equal(out[idx], member.apply(x[idx], p["members"][k]))
    # the choice is uniform: over many batches both ops get about half the samples
    g = gen(2)
    share = torch.stack([op.sample((100, 3, 8, 8), generator=g, device="cpu")["choice"].float().mean()
                         for _ in range(50)]).mean()
    assert abs(share - 0.5) < 0.03


def test_sampling_draws_each_samples_strength_from_its_range():
    op = build({"name": "sampling", "ops": [{"name": "cutout", "size": [2, 6]}, "none"]})
    sides = op.sample((64, 3, 16, 16), generator=gen(), device="cpu")["members"][0]["side"]
    assert sides.min() >= 2 and sides.max() <= 6 and sides.unique().numel() == 5  # per sample, in one batch
    per_batch = build({"name": "sampling", "ops": [{"name": "cutout", "size": [2, 6]}, "none"],
                       "strength_per_sample": False})
    assert per_batch.sample((64, 3, 16, 16), generator=gen(), device="cpu")["members"][0]["side"].unique().numel() == 1


def test_mixing_is_a_convex_combination_with_dirichlet_weights():
    op = build({"name": "mixing", "ops": ["pad_crop", "rand_pr", {"name": "cutout", "size": 6}]})
    x = batch(n=20)
    p = op.sample(x.shape, generator=gen(), device="cpu")
    w = p["weights"]
    assert w.shape == (20, 3) and (w >= 0).all()
    torch.testing.assert_close(w.sum(1), torch.ones(20))
    members = [m.apply(x, mp) for m, mp in zip(op.ops, p["members"], strict=True)]
    expected = sum(w[:, k, None, None, None] * members[k] for k in range(3))
    torch.testing.assert_close(op.apply(x, p), expected, rtol=1e-5, atol=1e-3)
    # Dirichlet(1, 1, 1): the mean weight is 1/3 and a weight is below 1/3 with probability 5/9
    many = op.sample((20000, 3, 4, 4), generator=gen(1), device="cpu")["weights"]
    torch.testing.assert_close(many.mean(0), torch.full((3,), 1 / 3), atol=0.01, rtol=0)
    assert abs(float((many[:, 0] < 1 / 3).float().mean()) - 5 / 9) < 0.02


@pytest.mark.parametrize("dtype", [torch.float32, torch.uint8])
def test_mixing_uint8_and_float_batches_give_the_weighted_sum_and_leave_the_input_alone(dtype):
    """The blend computed here in float64 from the members' own outputs (rounded for uint8 frames, as the agent
    stores them); the first member is the identity, whose output is the input itself: never written into."""
    op = build({"name": "mixing", "ops": ["none", "pad_crop"]})
    x = batch(n=40).to(dtype)  # more than a block of samples: the blend runs in blocks
    before = x.clone()
    p = op.sample(x.shape, generator=gen(2), device="cpu")
    members = [m.apply(x, mp).double() for m, mp in zip(op.ops, p["members"], strict=True)]
    expected = sum(p["weights"][:, k, None, None, None].double() * members[k] for k in range(2))
    out = op.apply(x, p)
    assert torch.equal(x, before) and out.dtype == dtype
    if dtype == torch.uint8:
        assert (out.double() - expected.round()).abs().max() <= 1  # float32 weights: a half may round either way
        assert (out.double() == expected.round()).float().mean() > 0.99
    else:
        torch.testing.assert_close(out.double(), expected, rtol=1e-5, atol=1e-3)


def test_mixing_keep_original_blends_with_the_input():
    op = build({"name": "mixing", "ops": ["none", "none"], "keep_original": True})
    x = batch()
    p = op.sample(x.shape, generator=gen(), device="cpu")
    assert (p["original"] > 0).all() and (p["original"] < 1).all()
    torch.testing.assert_close(op.apply(x, p), x, rtol=1e-5, atol=1e-3)  # mixing identities is the identity


@settings(max_examples=30, deadline=None)
@given(interval=st.integers(1, 200), members=st.integers(1, 4), cycles=st.integers(0, 5))
def test_cycling_switches_exactly_at_multiples_of_the_interval(interval, members, cycles):
    """The schedule as a walk over the steps (not the formula it is computed by): the first member from step 0;
    each time ``interval`` steps have passed on the current member, the next one in order, back to the first."""
    names = ["pad_crop", "rand_pr", "rotate", "cutout"][:members]
    op = build({"name": "cycling", "ops": names, "interval_steps": interval})
    current, on_it = 0, 0
    for step in range((cycles + 3) * interval):
        if on_it == interval:
            current, on_it = (current + 1) % members, 0
        op.set_step(step)
        assert op.active == names[current], step
        on_it += 1


def test_cycaug_schedule_written_out():
    op = build({"name": "cycling", "ops": ["pad_crop", "rand_pr", "rotate"], "interval_steps": 3})
    schedule = []
    for step in range(11):
        op.set_step(step)
        schedule.append(op.active)
    assert schedule == ["pad_crop"] * 3 + ["rand_pr"] * 3 + ["rotate"] * 3 + ["pad_crop"] * 2
    every_step = build({"name": "cycling", "ops": ["pad_crop", "rand_pr"], "interval_steps": 1})
    assert every_step.active == "pad_crop"  # a new schedule is at step 0
    for step, name in ((1, "rand_pr"), (2, "pad_crop"), (7, "rand_pr")):
        every_step.set_step(step)
        assert every_step.active == name


def test_cycling_applies_only_the_current_op_and_replays_it():
    op = build({"name": "cycling", "ops": ["pad_crop", {"name": "cutout", "size": 5}], "interval_steps": 100})
    x = batch()
    schedule = []
    for step in (0, 99, 100, 199, 200):
        op.set_step(step)
        schedule.append(op.active)
        p = op.sample(x.shape, generator=gen(step), device="cpu")
        op.set_step(step + 150)  # the step moving on after sampling does not change the replay
        out = op.apply(x, p)
        assert torch.equal(out, op.ops[p["index"]].apply(x, p["member"]))
        assert torch.equal(out, op.ops[p["index"]](x, _skip_index_draw(gen(step))))
    assert schedule == ["pad_crop", "pad_crop", "cutout", "cutout", "pad_crop"]


def _skip_index_draw(g: torch.Generator) -> torch.Generator:
    return g  # cycling draws nothing for the choice, so a member with the same generator replays it


def test_cycling_passes_the_step_to_nested_schedules_and_views():
    inner = {"name": "cycling", "ops": ["pad_crop", "rand_pr"], "interval_steps": 10}
    op = build({"name": "multi_view", "views": 2, "op": {"name": "cycling", "ops": [inner, "rotate"], "interval_steps": 20}})
    seen = []
    for step in (0, 10, 20, 30, 40):
        op.set_step(step)
        seen.append(op.active)
    assert seen == ["pad_crop", "rand_pr", "rotate", "rotate", "pad_crop"]


@pytest.mark.parametrize("name", ["composing", "sampling", "mixing", "cycling"])
def test_schemes_take_paper_abbreviations_and_round_trip(name):
    op = build({"name": name, "ops": ["PC", "PR", "Co"]})
    assert [m.name for m in op.ops] == ["pad_crop", "rand_pr", "cutout"]
    assert build(op.spec()).spec() == op.spec()
