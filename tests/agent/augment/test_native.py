"""The compiled CPU kernels (agent/augment/native.py, native.c) against independent torch references."""

from __future__ import annotations

import multiprocessing
import shutil

import pytest
import torch
import torch.nn.functional as F

from agent.augment import build, native
from agent.augment.resample import bilinear_taps, gather_shifted, pad_resize, resize_source

COMPILER = next((shutil.which(c) for c in native.COMPILERS if shutil.which(c)), None)
needs_compiler = pytest.mark.skipif(COMPILER is None, reason="no C compiler on this machine")


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def reference_gather(x, rows, cols):
    """Advanced indexing, then zero where an index is -1."""
    n = x.shape[0]
    picked = x[torch.arange(n)[:, None, None], :, rows.clamp(min=0)[:, :, None], cols.clamp(min=0)[:, None, :]]
    picked = picked.permute(0, 3, 1, 2)  # (n, Ho, Wo, C) -> (n, C, Ho, Wo)
    valid = (rows >= 0)[:, :, None] & (cols >= 0)[:, None, :]
    return picked * valid[:, None].to(x.dtype)


def reference_bilinear(x, src_y, src_x):
    """grid_sample (zeros outside) in float64 at the separable coordinates src_y (n, Ho), src_x (n, Wo)."""
    n, _, h, w = x.shape
    ho, wo = src_y.shape[1], src_x.shape[1]
    gx = ((2 * src_x + 1) / w - 1)[:, None, :].expand(n, ho, wo)
    gy = ((2 * src_y + 1) / h - 1)[:, :, None].expand(n, ho, wo)
    grid = torch.stack([gx, gy], dim=-1).double()
    return F.grid_sample(x.double(), grid, mode="bilinear", padding_mode="zeros", align_corners=False)


def run_bilinear(x, src_y, src_x, lib=None):
    out = torch.empty(*x.shape[:2], src_y.shape[1], src_x.shape[1], dtype=x.dtype)
    rows, cols = bilinear_taps(src_y, x.shape[2]), bilinear_taps(src_x, x.shape[3])
    if lib is None:
        native.bilinear(x, out, rows, cols)
    else:  # another build of the same source
        ptrs = [t.data_ptr() for t in (*rows, *cols)]
        assert lib.augment_bilinear(x.data_ptr(), out.data_ptr(), int(x.dtype == torch.uint8), *x.shape,
                                    *out.shape[2:], *ptrs) == 0
    return out


@needs_compiler
def test_a_machine_with_a_compiler_builds_and_uses_the_kernels():
    status = native.status()
    assert status == {"kernels": "native", "library": status["library"]}, status
    assert native.usable(torch.zeros(2, 3, 4, 4, dtype=torch.uint8))
    assert not native.usable(torch.zeros(2, 3, 4, 4, requires_grad=True))  # autograd takes torch's kernels
    assert not native.usable(torch.zeros(2, 3, 4, 4, dtype=torch.float16), native.BILINEAR_DTYPES)
    wide = torch.randint(0, 256, (2, 1, 3, 4097), generator=gen(), dtype=torch.uint8)
    assert not native.usable(wide)  # wider than the line buffers: torch's kernels
    assert build({"name": "rand_pr", "strength": 4})(wide, gen()).shape == wide.shape


@needs_compiler
@pytest.mark.parametrize("dtype", [torch.uint8, torch.int16, torch.float32, torch.float64])
def test_gather_copies_exactly_with_zeros_at_minus_one(dtype):
    x = (torch.rand(5, 3, 13, 20, generator=gen()) * 200 + 1).to(dtype)
    rows = torch.randint(-1, 13, (5, 11), generator=gen(1), dtype=torch.int32)
    cols = torch.randint(-1, 20, (5, 19), generator=gen(2), dtype=torch.int32)
    cols[0] = torch.arange(19) - 1  # runs: a zero, a contiguous stretch, then more
    out = torch.empty(5, 3, 11, 19, dtype=dtype)
    native.gather(x, out, rows, cols)
    assert torch.equal(out, reference_gather(x, rows.long(), cols.long()))


@needs_compiler
@pytest.mark.parametrize("scale, shape", [((1.0, 1.19), (7, 9, 84, 84)),   # Rand PR's range
                                          ((2.0, 0.5), (3, 2, 30, 40)),     # up- and downscales
                                          ((2.6, 3.0), (3, 2, 96, 100))])   # taps 32+ apart in 16 outputs: scalar loop
@pytest.mark.parametrize("dtype", [torch.float32, torch.uint8])
def test_bilinear_equals_grid_sample_at_separable_coordinates(scale, shape, dtype):
    n, _, h, w = shape
    ho, wo = 84 if h == 84 else 20, 84 if w == 84 else 25
    off = torch.rand(n, 2, generator=gen(3), dtype=torch.float64) * 10 - 5
    src_y = (torch.arange(ho, dtype=torch.float64) + 0.5) * scale[0] - 0.5 + off[:, :1]
    src_x = (torch.arange(wo, dtype=torch.float64) + 0.5) * scale[1] - 0.5 + off[:, 1:]
    x = torch.randint(0, 256, shape, generator=gen(4), dtype=torch.uint8).to(dtype)
    want = reference_bilinear(x, src_y, src_x)
    got = run_bilinear(x, src_y, src_x)
    if dtype == torch.float32:
        torch.testing.assert_close(got.double(), want, rtol=0, atol=1e-3)  # 4e-6 of the range
    else:  # the uint8 kernel is the float32 kernel rounded half to even
        assert torch.equal(got, run_bilinear(x.float(), src_y, src_x).round().to(torch.uint8))
        assert (got.double() - want).abs().max() <= 1


@needs_compiler
def test_the_portable_loops_give_what_the_vector_loops_give(tmp_path):
    lib, where = native.build(COMPILER, tmp_path, extra_flags=("-mno-avx512f",))
    if lib is None:
        pytest.skip(f"compiler refuses -mno-avx512f (not x86): {where}")
    off = torch.randint(0, 9, (6, 2), generator=gen(5))
    src_y = resize_source(off[:, 0], 8 - off[:, 0], 84)
    src_x = resize_source(off[:, 1], 8 - off[:, 1], 84)
    for dtype in (torch.float32, torch.uint8):
        x = torch.randint(0, 256, (6, 9, 84, 84), generator=gen(6), dtype=torch.uint8).to(dtype)
        portable, vector = run_bilinear(x, src_y, src_x, lib=lib), run_bilinear(x, src_y, src_x)
        tolerance = 1e-3 if dtype == torch.float32 else 1  # fused multiply-adds round differently
        assert (portable.double() - vector.double()).abs().max() <= tolerance


@needs_compiler
@pytest.mark.parametrize("spec", [{"name": "pad_crop", "pad": 6}, {"name": "crop_shift_hd", "strength": 12},
                                  {"name": "translate_hd", "strength": 9}, "rand_pr",
                                  {"name": "rand_pr", "strength_per_sample": True}, {"name": "pad_resize_hd", "strength": 20},
                                  {"name": "mixing", "ops": ["pad_crop", "rand_pr"]}])
@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_every_op_gives_what_torch_kernels_give(spec, dtype):
    op = build(spec)
    x = torch.randint(0, 256, (40, 9, 84, 84), generator=gen(7), dtype=torch.uint8).to(dtype)
    p = op.sample(x.shape, generator=gen(8), device="cpu")
    assert native.is_enabled()
    ours = op.apply(x, p)
    native.set_enabled(False)
    try:
        theirs = op.apply(x, p)
    finally:
        native.set_enabled(True)
    exact = op.exact_on_integers
    assert ours.dtype == theirs.dtype and ours.shape == theirs.shape
    if exact:
        assert torch.equal(ours, theirs)
    else:  # torch's interpolate computes its scale in float32: 1.5e-3 off on 0..255 pixels
        assert (ours.double() - theirs.double()).abs().max() <= (1 if dtype == torch.uint8 else 5e-3)


@needs_compiler
def test_non_contiguous_input_is_read_correctly():
    x = torch.randint(0, 256, (20, 84, 84, 9), generator=gen(9), dtype=torch.uint8).permute(0, 3, 1, 2)
    rows = (torch.arange(84)[None] + torch.randint(-4, 5, (20, 1), generator=gen(1))).clamp(0, 83)
    cols = (torch.arange(84)[None] + torch.randint(-4, 5, (20, 1), generator=gen(2))).clamp(0, 83)
    ours = gather_shifted(x, rows, cols)
    assert torch.equal(ours, reference_gather(x.contiguous(), rows, cols))
    pads = torch.tensor([[2, 3, 1, 4]]).repeat(20, 1)
    native.set_enabled(False)
    try:
        theirs = pad_resize(x, pads)
    finally:
        native.set_enabled(True)
    assert (pad_resize(x, pads).int() - theirs.int()).abs().max() <= 1


def test_a_failing_compiler_is_reported_and_torch_kernels_run(tmp_path, monkeypatch):
    lib, why = native.build("/bin/false", tmp_path)
    assert lib is None and "/bin/false" in why
    lib, why = native.build(str(tmp_path / "no-such-cc"), tmp_path)
    assert lib is None and "no-such-cc" in why
    monkeypatch.setattr(native, "COMPILERS", ("no-such-compiler-anywhere",))
    monkeypatch.setattr(native, "_state", dict(native._state, loaded=False, lib=None, path=None, reason=None))
    assert native.status() == {"kernels": "torch", "reason": "no C compiler found (looked for no-such-compiler-anywhere)"}
    x = torch.randint(0, 256, (20, 3, 16, 16), generator=gen(), dtype=torch.uint8)
    assert not native.usable(x)
    assert build("rand_pr")(x, gen()).shape == x.shape  # torch's kernels


def test_disabled_kernels_say_so():
    native.set_enabled(False)
    try:
        assert native.status()["kernels"] == "torch" and "native_augment" in native.status()["reason"]
        assert not native.usable(torch.zeros(2, 3, 4, 4))
    finally:
        native.set_enabled(True)


def _build_in(directory: str, compiler: str, queue) -> None:
    lib, where = native.build(compiler, native.Path(directory))
    queue.put(where if lib is not None else f"failed: {where}")


@needs_compiler
def test_processes_building_at_once_share_one_build(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_build_in, args=(str(tmp_path), COMPILER, queue)) for _ in range(3)]
    for p in procs:
        p.start()
    paths = {queue.get(timeout=120) for _ in procs}
    for p in procs:
        p.join(timeout=60)
    assert len(paths) == 1 and not next(iter(paths)).startswith("failed"), paths
    assert sorted(f.suffix for f in tmp_path.iterdir()) == [".so"]  # no temporary left behind


@needs_compiler
def test_an_unwritable_cache_falls_back_to_a_private_temporary_directory(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("AUGSTUDY_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(native.tempfile, "tempdir", str(tmp_path / "tmp"))
    monkeypatch.setattr(native, "_state", dict(native._state, loaded=False, lib=None, path=None, reason=None))
    status = native.status()
    assert status["kernels"] == "native" and status["library"].startswith(str(tmp_path / "tmp" / "augstudy-"))
