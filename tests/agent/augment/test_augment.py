"""Single operations (agent/augment/ops.py, geometric.py, hd.py, photometric.py, resample.py, base.py)."""

from __future__ import annotations

import contextlib
import math

import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.augment import AUGMENTATIONS, PAPER_ABBREVIATIONS, bank_seed, build, d_banks, describe, native
from agent.augment.bench import drqv2_random_shift
from agent.augment.hd import DIRECTIONS
from agent.errors import ConfigError

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
OPS = ["none", "pad_crop", "rand_pr", "pad_resize_hd", "crop_shift_hd", "translate_hd", "rotate", "cutout",
       "color_jitter"]
# one spec per registered name, with the schemes over two ops
SPECS = {name: {"name": name} for name in OPS} | {
    "rand_pr_per_sample": {"name": "rand_pr", "strength_per_sample": True},
    "rand_pr_split_per_sample": {"name": "rand_pr", "split_per_sample": True},
    "translate_hd_d3": {"name": "translate_hd", "diversity": 3},
    "composing": {"name": "composing", "ops": ["pad_crop", "rand_pr"], "order": "random"},
    "sampling": {"name": "sampling", "ops": ["pad_crop", "rotate"]},
    "mixing": {"name": "mixing", "ops": ["pad_crop", "color_jitter"], "keep_original": True},
    "cycling": {"name": "cycling", "ops": ["pad_crop", "rand_pr"], "interval_steps": 10},
    "multi_view": {"name": "multi_view", "op": "rand_pr", "views": 1},
}


# CPU batches take the compiled kernels (agent/augment/native.py) where a C compiler works, torch's
# otherwise: the tests that pin an op's values run under both.
KERNELS = ["native", "torch"]


@contextlib.contextmanager
def using(kernel: str):
    before = native.is_enabled()
    native.set_enabled(kernel == "native")
    try:
        yield
    finally:
        native.set_enabled(before)


@pytest.fixture(params=KERNELS)
def kernels(request):
    with using(request.param):
        yield request.param


def gen(seed: int = 0, device: str = "cpu") -> torch.Generator:
    return torch.Generator(device=device).manual_seed(seed)


def frames(n=6, c=9, h=20, w=20, dtype=torch.uint8, device="cpu", seed=1) -> torch.Tensor:
    x = torch.randint(0, 256, (n, c, h, w), generator=gen(seed), dtype=torch.uint8)
    return x.to(device=device, dtype=dtype)


def distinct_image(n=1, c=1, h=12, w=12) -> torch.Tensor:
    """Every pixel different (and none zero), in [0, 1]."""
    return (torch.arange(n * c * h * w, dtype=torch.float32).reshape(n, c, h, w) + 1) / (n * c * h * w + 1)


def test_every_registered_name_is_covered():
    assert set(AUGMENTATIONS.names()) <= {s["name"] for s in SPECS.values()}


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32, torch.float64])
@pytest.mark.parametrize("key", list(SPECS))
def test_shape_dtype_device_preserved(key, dtype, device, kernels):
    op = build(SPECS[key])
    x = frames(dtype=dtype, device=device)
    y = op(x, gen(device=device))
    assert y.shape == x.shape and y.dtype == x.dtype and y.device == x.device


@pytest.mark.parametrize("key", list(SPECS))
def test_same_seed_same_output_and_replay(key, kernels):
    x = frames(dtype=torch.float32)
    a = build(SPECS[key])(x, gen(7))
    b = build(SPECS[key])(x, gen(7))
    assert torch.equal(a, b)
    op = build(SPECS[key])
    params = op.sample(x.shape, generator=gen(7), device=x.device)
    assert torch.equal(op.apply(x, params), a)


@pytest.mark.parametrize("key", list(SPECS))
def test_gradients_reach_the_input_through_every_op(key):
    # autograd takes torch's kernels (the compiled ones and pooled outputs have none), in one call
    x = frames(n=20, dtype=torch.float32).requires_grad_(True)
    build(SPECS[key])(x, gen()).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


@pytest.mark.parametrize("key", ["mixing", "color_jitter", "rand_pr"])
def test_autograd_inputs_are_never_split_over_the_block_threads(key, monkeypatch):
    """Blocks write one shared batch in place from several threads; with autograd recording, those writes
    race in its bookkeeping (CI once failed on mixing: "a leaf Variable that requires grad is being used
    in an in-place operation"). A batch autograd records is computed in one call."""
    from agent.augment import resample

    def no_pool():
        raise AssertionError("an autograd input went to the block pool")

    monkeypatch.setattr(resample, "_block_pool", no_pool)
    x = frames(n=4 * resample.CPU_BLOCK, dtype=torch.float32).requires_grad_(True)
    build(SPECS[key])(x, gen()).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()


EXACT_ON_INTEGERS = {"none", "pad_crop", "crop_shift_hd", "translate_hd", "translate_hd_d3", "cutout", "sampling_exact",
                     "cycling"}  # cycling: at step 0 its op is pad_crop


@pytest.mark.parametrize("key", list(SPECS) + ["sampling_exact"])
def test_ops_that_only_move_pixels_are_exact_on_uint8(key, kernels):
    # the agent augments uint8 batches with these (4x fewer bytes): the floats must be the same
    spec = SPECS.get(key, {"name": "sampling", "ops": ["pad_crop", "cutout"]})
    op = build(spec)
    assert op.exact_on_integers == (key in EXACT_ON_INTEGERS)
    if op.exact_on_integers:
        x = frames(n=8, h=24, w=24)
        params = op.sample(x.shape, generator=gen(3), device=x.device)
        assert torch.equal(op.apply(x, params).float(), op.apply(x.float(), params))


def test_cycling_is_exact_on_integers_while_its_current_op_is():
    op = build(SPECS["cycling"])  # pad_crop for steps 0-9, rand_pr for 10-19
    op.set_step(9)
    assert op.exact_on_integers
    op.set_step(10)
    assert not op.exact_on_integers


@pytest.mark.parametrize("key", ["pad_crop", "rand_pr", "crop_shift_hd", "translate_hd", "rotate", "cutout"])
def test_different_seeds_differ(key):
    x = frames(dtype=torch.float32, n=16)
    assert not torch.equal(build(SPECS[key])(x, gen(1)), build(SPECS[key])(x, gen(2)))


@pytest.mark.parametrize("spec", [
    {"name": "pad_crop", "pad": 0}, {"name": "rand_pr", "strength": 0}, {"name": "pad_resize_hd", "strength": 0},
    {"name": "crop_shift_hd", "strength": 0}, {"name": "translate_hd", "strength": 0},
    {"name": "rotate", "degrees": 0}, {"name": "cutout", "size": 0}, {"name": "color_jitter", "strength": 0},
    {"name": "rand_pr", "strength": 0, "strength_per_sample": True},
])
@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_strength_zero_is_identity(spec, dtype, kernels):
    x = frames(dtype=dtype)
    assert torch.equal(build(spec)(x, gen()), x)


# --- pad_crop -------------------------------------------------------------------------------------

def reference_pad_crop(x, pad, shift):
    padded = F.pad(x.float(), (pad,) * 4, mode="replicate").to(x.dtype)
    h, w = x.shape[-2:]
    return torch.stack([padded[i, :, dy:dy + h, dx:dx + w] for i, (dx, dy) in enumerate(shift.tolist())])


@pytest.mark.parametrize("kernel", KERNELS)
@settings(max_examples=25, deadline=None)
@given(pad=st.integers(0, 6), seed=st.integers(0, 10_000), size=st.integers(8, 24))
def test_pad_crop_equals_pad_and_integer_crop_exactly(kernel, pad, seed, size):
    op = build({"name": "pad_crop", "pad": pad})
    for dtype in (torch.uint8, torch.float32):
        x = frames(n=5, c=3, h=size, w=size, dtype=dtype, seed=seed)
        p = op.sample(x.shape, generator=gen(seed), device="cpu")
        assert p["shift"].min() >= 0 and p["shift"].max() <= 2 * pad
        with using(kernel):
            assert torch.equal(op.apply(x, p), reference_pad_crop(x, pad, p["shift"]))  # max abs difference 0


@pytest.mark.parametrize("pad", [1, 4, 8])
def test_pad_crop_equals_drqv2_grid_sample_for_the_same_shifts(pad, kernels):
    op = build({"name": "pad_crop", "pad": pad})
    x = frames(n=32, h=84, w=84, dtype=torch.float32)
    p = op.sample(x.shape, generator=gen(3), device="cpu")
    drq = drqv2_random_shift(x, pad, shift=p["shift"])
    # grid_sample reaches the integer positions through float32 linspace coordinates, so its bilinear
    # weights are off by float rounding: equal within 1e-2 on 0..255 pixels (4e-5 of the range),
    # and exactly equal once rounded back to the integer pixel values
    out = op.apply(x, p)
    torch.testing.assert_close(out, drq, rtol=0, atol=1e-2)
    assert torch.equal(out, drq.round())


def chi_square_uniform(values: torch.Tensor, k: int) -> float:
    """Pearson's statistic of ``values`` against the uniform distribution on ``{0, ..., k - 1}``."""
    counts = torch.bincount(values, minlength=k).double()
    expected = values.numel() / k
    return float(((counts - expected) ** 2 / expected).sum())


@pytest.mark.parametrize("pad", [1, 4])
def test_pad_crop_shifts_every_sample_uniformly_over_its_whole_range(pad, kernels):
    """Where each output's content came from, read off the output (the centre pixel of an image whose pixels
    are their own index), is uniform over every (dx, dy) in [-pad, pad]^2, as is a reference drawing its shifts
    with torch.randint; a shift over part of the range, or dy tied to dx, leaves cells empty or overfull."""
    n, size = 81 * 60, 12
    x = torch.arange(size * size, dtype=torch.float32).reshape(1, 1, size, size).expand(n, 1, size, size)
    op = build({"name": "pad_crop", "pad": pad})
    out = op.apply(x, op.sample(x.shape, generator=gen(5), device="cpu"))
    source = out[:, 0, size // 2, size // 2].long()  # the source pixel the centre shows
    dy, dx = source // size - size // 2, source % size - size // 2
    assert dx.abs().max() <= pad and dy.abs().max() <= pad
    side = 2 * pad + 1
    reference = torch.randint(0, side, (n, 2), generator=gen(6))
    # chi-square with side^2 - 1 degrees of freedom: a true uniform stays far below 3x its mean
    limit = 3 * (side * side - 1) + 30
    assert chi_square_uniform(reference[:, 0] * side + reference[:, 1], side * side) < limit  # the bar is fair
    assert chi_square_uniform((dx + pad) * side + (dy + pad), side * side) < limit
    assert set((dx + pad).tolist()) == set((dy + pad).tolist()) == set(range(side))


def test_a_float_strength_range_draws_each_sample_uniformly_between_its_ends():
    """Rotate's degrees [10, 20] drawn per sample: every magnitude inside, spread over the whole range (the
    uniform law on [10, 20]: mean 15, a quarter below 12.5)."""
    op = build({"name": "rotate", "degrees": [10, 20], "strength_per_sample": True})
    magnitude = op.sample((4000, 3, 8, 8), generator=gen(), device="cpu")["degrees"].abs()
    assert magnitude.min() >= 10 and magnitude.max() <= 20
    assert abs(float(magnitude.mean()) - 15) < 0.2 and abs(float((magnitude < 12.5).float().mean()) - 0.25) < 0.03
    assert magnitude.min() < 10.1 and magnitude.max() > 19.9


def test_pad_crop_range_draws_per_batch_unless_per_sample():
    x = frames(n=64)
    per_batch = build({"name": "pad_crop", "pad": [0, 8]}).sample(x.shape, generator=gen(), device="cpu")
    assert per_batch["pad"].unique().numel() == 1
    per_sample = build({"name": "pad_crop", "pad": [0, 8], "strength_per_sample": True}).sample(
        x.shape, generator=gen(), device="cpu")
    assert per_sample["pad"].unique().numel() > 1 and per_sample["pad"].max() <= 8


# --- rand_pr and pad_resize_hd ----------------------------------------------------------------------

def reference_pad_resize(x, pads):
    """Per sample: zero pad, then bilinear resize back (no antialiasing)."""
    h, w = x.shape[-2:]
    out = []
    for i, (top, bottom, left, right) in enumerate(pads.tolist()):
        padded = F.pad(x[i:i + 1], (left, right, top, bottom))
        out.append(F.interpolate(padded, size=(h, w), mode="bilinear", align_corners=False))
    return torch.cat(out)


@pytest.mark.parametrize("kernel", KERNELS)
@settings(max_examples=20, deadline=None)
@given(lo=st.integers(0, 16), extra=st.integers(0, 16), seed=st.integers(0, 10_000),
       per_sample=st.booleans(), split_per_sample=st.booleans())
def test_rand_pr_equals_per_sample_pad_then_resize(kernel, lo, extra, seed, per_sample, split_per_sample):
    op = build({"name": "rand_pr", "strength": [lo, lo + extra], "strength_per_sample": per_sample,
                "split_per_sample": split_per_sample})
    x = torch.rand(6, 3, 21, 21, generator=gen(seed))
    p = op.sample(x.shape, generator=gen(seed), device="cpu")
    total = p["pads"].sum(1)
    assert (p["pads"] >= 0).all() and (total >= lo).all() and (total <= lo + extra).all()
    if not per_sample:
        assert total.unique().numel() == 1  # the paper: one strength per batch
    with using(kernel):
        torch.testing.assert_close(op.apply(x, p), reference_pad_resize(x, p["pads"]), rtol=0, atol=1e-4)


def test_rand_pr_default_shares_the_scaling_and_varies_the_placement():
    p = build("rand_pr").sample((256, 9, 84, 84), generator=gen(5), device="cpu")["pads"]
    assert (p[:, 0] + p[:, 1]).unique().numel() == 1 and (p[:, 2] + p[:, 3]).unique().numel() == 1
    assert p.unique(dim=0).shape[0] > 1 or p.sum() == 0


@pytest.mark.parametrize("spec", [{"name": "rand_pr", "strength": 16},
                                  {"name": "rand_pr", "strength": 16, "split_per_sample": True},
                                  {"name": "pad_resize_hd", "strength": 16, "diversity": None}])
def test_rand_pr_keeps_every_source_pixel(spec):
    # Each source pixel of an all-distinct image must reach the output with positive weight
    # (the output's gradient w.r.t. every input pixel is > 0). PadCrop fails this check.
    x = distinct_image(n=8, c=2, h=24, w=24).requires_grad_(True)
    op = build(spec)
    op(x, gen(11)).sum().backward()
    assert (x.grad > 0).all()
    # and the output is a convex blend of source pixels and zero fill: its total mass is the source's
    # mass times (H/P)(W/Q), never more
    x.grad = None
    crop = build({"name": "pad_crop", "pad": 4})
    crop(x, gen(11)).sum().backward()
    assert (x.grad == 0).any()


@pytest.mark.parametrize("seed", range(4))
def test_every_source_pixel_reaches_the_output_without_autograd(seed, kernels):
    # the gradient check above runs torch's kernels (the compiled ones have no autograd); this one
    # feeds one unit impulse per sample, all padded alike, so that sample p's output is Rand PR's
    # response to source pixel p: none may vanish
    h = w = 24
    op = build({"name": "rand_pr", "strength": 16})
    pads = op.sample((1, 1, h, w), generator=gen(seed), device="cpu")["pads"]
    x = torch.eye(h * w).reshape(h * w, 1, h, w)
    out = op.apply(x, {"pads": pads.expand(h * w, 4)})
    assert pads.sum() == 16 and (out.flatten(1).sum(1) > 0).all()


def test_rand_pr_uint8_is_the_rounded_float_result(kernels):
    x = frames(n=16, h=84, w=84)
    op = build("rand_pr")
    p = op.sample(x.shape, generator=gen(), device="cpu")
    expected = reference_pad_resize(x.float(), p["pads"]).round()
    assert (op.apply(x, p).float() - expected).abs().max() <= 1


@settings(max_examples=20, deadline=None)
@given(strength=st.integers(0, 30), diversity=st.one_of(st.none(), st.integers(1, 5)), seed=st.integers(0, 99))
def test_pad_resize_hd_pads_sum_to_h(strength, diversity, seed):
    if diversity is not None:
        diversity = min(diversity, math.comb(strength + 3, 3))  # the number of 4-way splits of H pixels
    op = build({"name": "pad_resize_hd", "strength": strength, "diversity": diversity, "seed": seed})
    sets = op.sample((40, 3, 16, 16), generator=gen(seed), device="cpu")["sets"]
    assert sets.shape == (40, 4) and (sets >= 0).all() and (sets.sum(1) == strength).all()


# --- spatial diversity ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["pad_resize_hd", "crop_shift_hd", "translate_hd"])
@pytest.mark.parametrize("k", [1, 3, 6])
def test_hd_op_with_d_k_uses_exactly_k_parameter_sets(name, k):
    op = build({"name": name, "strength": 10, "diversity": k, "seed": 4})
    x = torch.zeros(64, 1, 16, 16)
    g = gen(9)
    seen_sets = set()
    for _ in range(20):
        seen_sets.update(map(tuple, op.sample(x.shape, generator=g, device="cpu")["sets"].tolist()))
    bank = {tuple(r) for r in op._bank[0].tolist()}
    assert len(bank) == k and seen_sets == bank  # exactly k, and only those
    # the same source image under k parameter sets gives k outputs
    same = distinct_image(n=1, c=1, h=16, w=16).expand(256, 1, 16, 16)
    outs = op(same.contiguous(), gen(1))
    assert outs.reshape(256, -1).unique(dim=0).shape[0] == k


def test_hd_sets_come_from_the_op_seed_not_the_training_generator():
    a = build({"name": "crop_shift_hd", "diversity": 3, "seed": 1})._bank
    b = build({"name": "crop_shift_hd", "diversity": 3, "seed": 1})._bank
    c = build({"name": "crop_shift_hd", "diversity": 3, "seed": 2})._bank
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_each_run_draws_its_own_bank_unless_the_spec_pins_its_seed():
    """The paper's D sets are drawn "during initialization", every result over random runs: Translate-HD at D=1,
    strength 8, moves in several directions across 10 seeds (on main every seed moved (-4, -4)); a seed draws
    the same bank every time, and a pinned ``seed`` gives every run the same bank."""
    spec = {"name": "translate_hd", "strength": 8, "diversity": 1}
    banks = [tuple(map(tuple, d_banks(spec, s)[0]["sets"][0])) for s in range(10)]
    assert len(set(banks)) >= 5
    assert [d_banks(spec, s) for s in range(10)] == [d_banks(spec, s) for s in range(10)]
    op = build(spec, seed=7)
    assert [tuple(r) for r in op._bank[0].tolist()] == list(banks[7])  # build(seed=) is what d_banks reads
    pinned = [d_banks({**spec, "seed": 3}, s) for s in range(10)]
    assert all(p == pinned[0] for p in pinned) and pinned[0][0]["pinned"] and pinned[0][0]["seed"] == 3
    assert d_banks({**spec, "diversity": None}, 0) == []  # unlimited: no bank


def test_fused_members_draw_their_banks_from_their_own_places():
    member = {"name": "translate_hd", "strength": 8, "diversity": 1}
    for scheme in ("composing", "sampling", "mixing", "cycling"):
        banks = [d_banks({"name": scheme, "ops": [member, member]}, s) for s in range(6)]
        assert [b["place"] for b in banks[0]] == ["augmentation.ops[0]", "augmentation.ops[1]"]
        seeds = {b["seed"] for run in banks for b in run}
        assert len(seeds) == 12  # six runs x two places, no bank seed shared
        assert banks[0][0]["seed"] == bank_seed(0, (0,)) and banks[0][1]["seed"] == bank_seed(0, (1,))
    nested = d_banks({"name": "cycling", "ops": ["pad_crop", {"name": "composing", "ops": ["rotate", member]}]}, 2)
    assert [(b["place"], b["seed"]) for b in nested] == [("augmentation.ops[1].ops[1]", bank_seed(2, (1, 1)))]
    # a multi-view wrapper keeps its op's place: one bank for every view
    assert build({"name": "multi_view", "op": member}, seed=4).banks() == d_banks(member, 4)


def test_the_bank_is_what_the_op_samples_and_never_the_training_stream():
    op = build({"name": "crop_shift_hd", "strength": [4, 6], "diversity": 3}, seed=11)
    (bank,) = op.banks()
    allowed = {s: {tuple(r) for r in rows} for s, rows in zip(range(4, 7), bank["sets"], strict=True)}
    g = gen(5)
    for _ in range(20):
        for row in op.sample((32, 1, 16, 16), generator=g, device="cpu")["sets"].tolist():
            assert tuple(row) in allowed[sum(row[:4])]
    assert build({"name": "crop_shift_hd", "strength": [4, 6], "diversity": 3}, seed=11).banks() == [bank]


def test_unlimited_diversity_draws_fresh_parameters():
    op = build({"name": "crop_shift_hd", "strength": 10, "diversity": None})
    sets = op.sample((512, 1, 16, 16), generator=gen(), device="cpu")["sets"]
    assert sets.unique(dim=0).shape[0] > 50


def test_a_range_uses_at_most_the_sets_each_strength_has():
    op = build({"name": "pad_resize_hd", "strength": [0, 2], "diversity": 6, "seed": 1})
    g = gen()
    seen: dict[int, set] = {0: set(), 1: set(), 2: set()}
    for _ in range(30):
        for row in op.sample((64, 1, 8, 8), generator=g, device="cpu")["sets"].tolist():
            seen[sum(row)].add(tuple(row))
    assert [len(seen[s]) for s in (0, 1, 2)] == [1, 4, 6]  # 1 and 4 splits exist at strengths 0 and 1


def test_diversity_larger_than_the_space_is_a_config_error():
    with pytest.raises(ConfigError, match="diversity"):
        build({"name": "pad_resize_hd", "strength": 1, "diversity": 5})  # only 4 splits of 1 pixel
    with pytest.raises(ConfigError, match="diversity"):
        build({"name": "translate_hd", "diversity": 9})


@settings(max_examples=25, deadline=None)
@given(strength=st.integers(2, 9), diversity=st.integers(1, 8), seed=st.integers(0, 1000))
def test_translate_hd_moves_only_in_allowed_directions(strength, diversity, seed):
    op = build({"name": "translate_hd", "strength": strength, "diversity": diversity, "seed": seed})
    allowed = {tuple(d) for d in (op._bank[0].sign()).tolist()}
    assert len(allowed) == diversity and allowed <= set(DIRECTIONS.values())
    # a single lit pixel in the middle of a 31 x 31 image: where does it go?
    x = torch.zeros(64, 1, 31, 31)
    x[:, :, 15, 15] = 1
    y = op(x, gen(seed))
    for img in y[:, 0]:
        (row, col), = img.nonzero().tolist()
        dx, dy = col - 15, row - 15
        assert abs(dx) + abs(dy) == strength
        assert (int(torch.tensor(dx).sign()), int(torch.tensor(dy).sign())) in allowed


def test_crop_shift_hd_equals_crop_and_place_reference(kernels):
    op = build({"name": "crop_shift_hd", "strength": 12, "diversity": None})
    x = distinct_image(n=16, c=2, h=20, w=20)
    p = op.sample(x.shape, generator=gen(2), device="cpu")
    out = op.apply(x, p)
    for i, (top, bottom, left, right, dy, dx) in enumerate(p["sets"].tolist()):
        assert top + bottom + left + right == 12 and 0 <= dy <= top + bottom and 0 <= dx <= left + right
        kept = x[i, :, top:20 - bottom, left:20 - right]
        ref = torch.zeros_like(x[i])
        ref[:, dy:dy + kept.shape[1], dx:dx + kept.shape[2]] = kept
        assert torch.equal(out[i], ref)


# --- rotate, cutout, color_jitter ----------------------------------------------------------------

def test_rotate_by_90_degrees_is_rot90():
    x = torch.rand(8, 3, 15, 15, generator=gen())
    op = build({"name": "rotate", "degrees": 90})
    p = op.sample(x.shape, generator=gen(), device="cpu")
    out = op.apply(x, p)
    for i, angle in enumerate(p["degrees"].tolist()):
        # positive angle = counter-clockwise on screen (rows grow downwards)
        torch.testing.assert_close(out[i], torch.rot90(x[i], k=1 if angle > 0 else -1, dims=(1, 2)), atol=1e-4, rtol=0)


def test_cutout_erases_one_square_of_the_given_side():
    x = frames(n=10, h=20, w=20).clamp(min=1)
    out = build({"name": "cutout", "size": 6})(x, gen())
    zero = (out == 0).all(dim=1)  # erased in every channel
    assert (zero.sum((1, 2)) == 36).all()
    assert torch.equal(out[~zero[:, None].expand_as(out)], x[~zero[:, None].expand_as(x)])


def test_color_jitter_brightness_only_scales_and_hue_keeps_gray():
    x = torch.rand(4, 6, 8, 8, generator=gen()) * 100
    op = build({"name": "color_jitter", "strength": 0.5, "contrast": 0, "saturation": 0, "hue": 0})
    p = op.sample(x.shape, generator=gen(), device="cpu")
    torch.testing.assert_close(op.apply(x, p), x * p["factors"][:, 0, None, None, None], atol=1e-3, rtol=1e-5)
    gray = torch.rand(4, 1, 8, 8, generator=gen()).expand(4, 3, 8, 8) * 200
    hue_only = build({"name": "color_jitter", "strength": 1, "brightness": 0, "contrast": 0, "saturation": 0})
    torch.testing.assert_close(hue_only(gray.contiguous(), gen()), gray, atol=1e-3, rtol=1e-5)


def test_color_jitter_needs_rgb_frames():
    with pytest.raises(ConfigError, match="multiple of 3"):
        build("color_jitter")(torch.rand(2, 4, 8, 8), gen())


# --- multi-view, abbreviations, build errors, help text --------------------------------------------

def test_multi_view_shares_one_draw_per_sample_across_views_as_the_authors_code():
    """The authors' CARLA code folds the three views into channels before its shift: every view of a sample gets
    the same shift. ``independent_views`` draws each view on its own."""
    view = torch.rand(4, 3, 12, 12, generator=gen())
    x = torch.cat([view, view, view], dim=-1)  # three identical views side by side
    op = build({"name": "multi_view", "op": "pad_crop", "views": 3})
    out = op(x, gen(3))
    shift = op.sample(x.shape, generator=gen(3), device="cpu")["views"][0]["shift"]
    assert torch.equal(out[..., :12], out[..., 12:24]) and torch.equal(out[..., :12], out[..., 24:])
    assert torch.equal(out[..., :12], build("pad_crop").apply(view, op.sample(x.shape, generator=gen(3),
                                                                              device="cpu")["views"][0]))
    assert len({tuple(r) for r in shift.tolist()}) > 1  # ... while the samples of the batch differ
    independent = build({"name": "multi_view", "op": "pad_crop", "views": 3, "independent_views": True})
    p = independent.sample(x.shape, generator=gen(3), device="cpu")
    out = independent.apply(x, p)
    for v in range(3):
        assert torch.equal(out[..., 12 * v:12 * (v + 1)], build("pad_crop").apply(view, p["views"][v]))
    assert not torch.equal(out[..., :12], out[..., 12:24])
    with pytest.raises(ConfigError, match="views"):
        op(torch.rand(1, 3, 12, 30), gen())
    with pytest.raises(ConfigError, match="independent_views"):
        build({"name": "multi_view", "independent_views": "yes"})


def test_paper_abbreviations_build_their_ops():
    assert set(PAPER_ABBREVIATIONS) == {"PC", "PR", "CS", "Tr", "Ro", "Co"}
    for abbreviation, name in PAPER_ABBREVIATIONS.items():
        assert build(abbreviation).name == name == build(abbreviation.lower()).name
    assert build("Co").name == "cutout"


def test_every_op_declares_the_papers_vocabulary():
    """Title, abbreviation and strength parameter live on the op: every reader (reports, probes) asks it."""
    import dataclasses

    for name in AUGMENTATIONS:
        cls = AUGMENTATIONS[name]
        assert cls.title, name
        fields = {f.name for f in dataclasses.fields(cls)}
        if cls.strength_param is not None:
            assert cls.strength_param in fields and cls.strength_unit in ("pixels", "degrees", "fraction"), name
        assert not (cls.is_fusion and cls.strength_param), name
    assert {AUGMENTATIONS[n].strength_param for n in ("pad_crop", "rotate", "cutout", "translate_hd")} == {
        "pad", "degrees", "size", "strength"}


@pytest.mark.parametrize("spec, words", [
    ("rand_prr", ["rand_prr", "valid", "rand_pr", "pad_crop"]),
    ({"name": "rand_pr", "strenght": 3}, ["strenght", "strength", "split_per_sample"]),
    ({"name": "rand_pr", "strength": [5, 2]}, ["strength", "lo <= hi"]),
    ({"name": "rand_pr", "strength": 2.5}, ["strength", "integers"]),
    ({"name": "pad_crop", "pad": -1}, ["pad", "0 <= lo <= hi"]),
    ({"name": "pad_crop", "strength_per_sample": "yes"}, ["strength_per_sample", "true or false"]),
    ({"name": "translate_hd", "diversity": 0}, ["diversity", ">= 1"]),
    ({"name": "composing", "order": "shuffled"}, ["order", "fixed", "random"]),
    ({"name": "cycling", "ops": ["pad_crop", "nope"]}, ["ops[1]", "nope", "valid"]),
    ({"name": "cycling", "interval_steps": 0}, ["interval_steps", ">= 1"]),
    ({"name": "rotate", "degrees": [0, 270]}, ["degrees", "180"]),
    ({"name": "mixing", "alpha": 0}, ["alpha", "> 0"]),
    ({"strength": 1}, ["name", "valid names"]),
    ({"name": ["rand_pr"]}, ["name", "valid", "rand_pr"]),
])
def test_build_errors_name_the_key_and_the_valid_values(spec, words):
    with pytest.raises(ConfigError) as err:
        build(spec, where="grid.yaml:augmentation")
    message = str(err.value)
    assert "grid.yaml:augmentation" in message
    for word in words:
        assert word in message


@pytest.mark.parametrize("name", AUGMENTATIONS.names())
def test_every_parameter_has_help_text_and_spec_round_trips(name):
    for field, _, doc in describe(AUGMENTATIONS[name]):
        assert doc, f"{name}.{field} has no docstring"
    op = build(name)
    assert build(op.spec()).spec() == op.spec()


@pytest.mark.parametrize("key", ["rand_pr", "rand_pr_per_sample", "rotate", "color_jitter", "mixing", "translate_hd_d3"])
@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_cpu_blocks_give_the_one_call_result(key, dtype, monkeypatch, kernels, two_torch_threads):
    from agent.augment import resample

    op = build(SPECS[key])
    x = frames(n=3 * resample.CPU_BLOCK + 5, dtype=dtype)
    p = op.sample(x.shape, generator=gen(), device="cpu")
    blocked = op.apply(x, p)
    monkeypatch.setattr(resample, "CPU_BLOCK", 10**6)
    torch.testing.assert_close(blocked, op.apply(x, p), rtol=0, atol=0)


def test_rand_pr_in_blocks_equals_the_reference(kernels):
    op = build("rand_pr")
    x = torch.rand(70, 3, 30, 30, generator=gen())
    p = op.sample(x.shape, generator=gen(4), device="cpu")
    torch.testing.assert_close(op.apply(x, p), reference_pad_resize(x, p["pads"]), rtol=0, atol=1e-4)


def test_color_jitter_equals_sequential_brightness_contrast_saturation_hue():
    x = torch.rand(5, 6, 7, 7, generator=gen(), dtype=torch.float64) * 255
    op = build({"name": "color_jitter", "strength": 0.6})
    p = op.sample(x.shape, generator=gen(3), device="cpu")
    luma = torch.tensor([0.299, 0.587, 0.114], dtype=torch.float64)
    yiq = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]], dtype=torch.float64)
    expected = []
    for i in range(5):
        b, c, s = p["factors"][i].double().tolist()
        t = float(p["hue"][i]) * 2 * math.pi
        rot = torch.tensor([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]], dtype=torch.float64)
        frames = []
        for f in x[i].reshape(2, 3, 7, 7):
            y = f * b
            gray = torch.einsum("c,chw->hw", luma, y)
            y = c * y + (1 - c) * gray.mean()
            y = s * y + (1 - s) * torch.einsum("c,chw->hw", luma, y)
            y = torch.einsum("ij,jhw->ihw", torch.linalg.inv(yiq) @ rot @ yiq, y)
            frames.append(y.clamp(0, 255))
        expected.append(torch.cat(frames))
    # the op keeps its colour constants in float32: equal to ~1e-7 of the range
    torch.testing.assert_close(op.apply(x, p), torch.stack(expected), rtol=0, atol=1e-3)


@pytest.mark.parametrize("shape", [(3, 9, 30, 21), (3, 9, 21, 30), (3, 9, 30, 30), (3, 9, 21, 21)])
def test_resize_bilinear_fast_paths_equal_the_2d_kernel(shape):
    from agent.augment.resample import resize_bilinear

    x = 255 * torch.rand(*shape, generator=gen())
    want = F.interpolate(x, size=(21, 21), mode="bilinear", align_corners=False)
    got = resize_bilinear(x, 21, 21)
    assert got.is_contiguous()
    torch.testing.assert_close(got, want, rtol=0, atol=1e-4)


def test_canvas_per_sample_copy_equals_the_vectorised_copy():
    from agent.augment import resample

    x = frames(n=7, h=12, w=12)
    top, left = torch.randint(0, 5, (7,), generator=gen()), torch.randint(0, 3, (7,), generator=gen(2))
    by_sample, at_once = torch.zeros(7, 9, 16, 14), torch.zeros(7, 9, 16, 14)
    resample._place_by_sample(by_sample, x, top, left)
    resample._place_at_once(at_once, x, top, left)
    assert torch.equal(by_sample, at_once) and torch.equal(by_sample[0, :, top[0]:top[0] + 12, left[0]:left[0] + 12], x[0].float())
