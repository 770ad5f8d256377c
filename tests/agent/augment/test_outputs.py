"""The pool of CPU output batches (agent/augment/outputs.py): memory is handed out again only when nothing uses it."""

from __future__ import annotations

import gc

import numpy as np
import pytest
import torch

from agent.augment import build, outputs

SHAPE = (128, 9, 24, 24)  # 2.7 MB of float32: pooled


@pytest.fixture(autouse=True)
def empty_pool():
    outputs.release()
    yield
    outputs.release()


def batch(dtype=torch.float32, shape=SHAPE):
    return outputs.new_batch(shape, torch.empty(0, dtype=dtype))


def test_memory_no_one_uses_is_handed_out_again():
    a = batch()
    address = a.data_ptr()
    assert a.shape == SHAPE and a.dtype == torch.float32 and a.is_contiguous()
    del a
    b = batch()
    assert b.data_ptr() == address
    c = batch()
    assert c.data_ptr() != address  # b still holds it
    assert outputs.pooled_bytes() == 2 * outputs.size_class(b.numel() * 4)


@pytest.mark.parametrize("hold", ["view", "numpy", "autograd", "list", "clone_not"])
def test_memory_in_use_in_any_form_is_never_handed_out(hold):
    a = batch()
    a.fill_(3.0)
    address = a.data_ptr()
    keep = None
    if hold == "view":
        keep = a[5:7].view(-1)
    elif hold == "numpy":
        keep = a.numpy()[3]
    elif hold == "autograd":  # backward needs the input of a product: the graph keeps it
        a.requires_grad_(True)
        keep = (a * a).sum()
    elif hold == "list":
        keep = [a]
    elif hold == "clone_not":
        keep = a.clone()  # a copy does not keep the memory
    del a
    gc.collect()
    b = batch()
    if hold == "clone_not":
        assert b.data_ptr() == address
        return
    assert b.data_ptr() != address
    if hold == "autograd":
        keep.backward()
    elif hold == "numpy":
        assert (keep == 3.0).all()  # untouched
    del keep
    gc.collect()
    del b
    assert batch().data_ptr() == address  # free again once the holder is gone


def test_sizes_dtypes_and_devices():
    small = outputs.new_batch((4, 3, 8, 8), torch.empty(0))
    assert outputs.pooled_bytes() == 0 and small.numel() == 768  # small outputs: malloc's business
    for dtype in (torch.uint8, torch.bfloat16, torch.float64, torch.int16):
        out = batch(dtype)
        assert out.dtype == dtype and out.shape == SHAPE
    assert outputs.pooled_bytes() > 0


def test_a_full_pool_gives_plain_tensors_and_lets_free_buffers_go(monkeypatch):
    big, half = outputs.size_class(int(np.prod(SHAPE)) * 4), outputs.size_class(int(np.prod(SHAPE)) * 2)
    monkeypatch.setattr(outputs, "POOL_BYTES", 2 * big)
    a, b = batch(), batch()
    c = batch()  # the pool is full of buffers in use
    assert outputs.pooled_bytes() == 2 * big and c.data_ptr() not in (a.data_ptr(), b.data_ptr())
    del a
    d = batch(shape=(64, 9, 24, 24))  # another size: the free buffer goes to make room
    assert outputs.pooled_bytes() == big + half
    assert outputs.release() == 0  # b and d are in use
    del b, d
    assert outputs.release() == big + half and outputs.pooled_bytes() == 0


def test_similar_sizes_share_a_buffer():
    a = batch(shape=(124, 9, 24, 24))
    address = a.data_ptr()
    del a
    b = batch(shape=(126, 9, 24, 24))  # one size class: the same memory
    assert b.data_ptr() == address and b.shape == (126, 9, 24, 24)
    for n in (2**20, 2**20 + 1, 65_028_096, 3 * 2**25 + 7):
        assert n <= outputs.size_class(n) <= n * 1.125


def test_an_op_called_in_a_loop_reuses_its_outputs():
    op = build({"name": "rand_pr", "strength": 8})  # never the identity (which returns x itself)
    x = torch.rand(64, 9, 24, 24)
    g = torch.Generator().manual_seed(0)
    before = outputs.pooled_bytes()
    previous = [op(x, g) for _ in range(2)]
    addresses = {t.data_ptr() for t in previous}
    del previous
    for _ in range(5):
        out = op(x, g)
        assert out.data_ptr() in addresses
        del out
    assert outputs.pooled_bytes() - before == 2 * outputs.size_class(x.numel() * 4)
