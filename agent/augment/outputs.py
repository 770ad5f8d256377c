"""New output batches for the CPU ops, from recycled memory.

glibc maps every allocation over 32 MiB anew and unmaps it when freed, so each ``(256, 9, 84, 84)``
float32 output (65 MB) would be new pages that the kernel zeroes on first touch: measured on the
project's 2-core machines, 10-25 ms a batch, as much as the ops' own work. A small pool keeps the
memory of outputs no longer in use and hands it to the next output of the same size, as PyTorch's
caching allocator does on GPUs.

How the pool knows a buffer is free: each pooled buffer is a numpy array, and an output is a tensor
over it (``torch.from_numpy``). Every tensor sharing that memory (the output, its views, a copy
that autograd saved for backward, an ndarray from ``.numpy()``) keeps the array referenced, so an
array whose only references are the pool's own is used by no one. The pool keeps at most
:data:`POOL_BYTES`; beyond that, outputs are plain new tensors. :func:`release` lets go of every
free buffer. CUDA outputs come from PyTorch's caching allocator as usual.
"""

from __future__ import annotations

import ctypes
import math
import sys
import threading

import numpy as np
import torch

POOL_BYTES = 1 << 30  # memory the pool may hold, free or in use
MIN_BYTES = 1 << 20  # smaller outputs come from malloc's own free lists, which already reuse them
HUGE_PAGE = 2 << 20  # bytes of an x86-64 / arm64 transparent huge page
_MADV_HUGEPAGE = 14
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None

_lock = threading.Lock()
_pool: list[np.ndarray] = []  # least recently used first


def _references(items: list, i: int) -> int:
    return sys.getrefcount(items[i])


# what an object referenced by one list and nothing else reads as, measured the way the pool
# measures (interpreters differ in what getrefcount counts)
_ONLY_THE_LIST = _references([object()], 0)


def _unused(i: int) -> bool:
    """Whether no tensor uses ``_pool[i]``: the pool's list is its only reference (indexed, never
    bound to a variable, so that no reference of ours is counted)."""
    return _references(_pool, i) == _ONLY_THE_LIST


def new_batch(shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
    """An uninitialised contiguous tensor of ``shape`` with ``like``'s dtype and device (every element
    must be written before it is read)."""
    nbytes = math.prod(shape) * like.element_size()
    if like.device.type != "cpu" or nbytes < MIN_BYTES:
        return torch.empty(shape, dtype=like.dtype, device=like.device)
    size = size_class(nbytes)
    with _lock:
        free = [i for i in range(len(_pool)) if _pool[i].nbytes == size and _unused(i)]
        if free:
            _pool.append(_pool.pop(free[0]))  # now the most recently used
        elif _make_room(size):
            _pool.append(np.empty(size, dtype=np.uint8))
            advise_huge_pages(_pool[-1].ctypes.data, size)
        else:  # the pool is full of buffers in use
            out = torch.empty(shape, dtype=like.dtype)
            advise_huge_pages(out.data_ptr(), nbytes)
            return out
        return torch.from_numpy(_pool[-1])[:nbytes].view(like.dtype).view(shape)


def computed_into_new_batch(fn, *args, like: torch.Tensor, shape: tuple[int, ...] | None = None) -> torch.Tensor:
    """``fn(*args, out=new_batch(shape, like))`` (``shape`` defaults to ``like``'s), or ``fn(*args)`` when
    an argument needs autograd: torch's ``out=`` forms have none."""
    if any(isinstance(a, torch.Tensor) and a.requires_grad for a in args):
        return fn(*args)
    return fn(*args, out=new_batch(like.shape if shape is None else shape, like))


def size_class(nbytes: int) -> int:
    """``nbytes`` rounded up to one of 8 sizes per power of two (at most 1/8 more), so that batches
    of similar sizes (a scheme's per-op shares of a batch, which vary per call) share buffers."""
    step = 1 << max(nbytes.bit_length() - 4, 0)
    return -(-nbytes // step) * step


def _make_room(nbytes: int) -> bool:
    """Let free buffers go, least recently used first, until a new one of ``nbytes`` fits in
    :data:`POOL_BYTES`; whether it fits."""
    held, i = _held_bytes(), 0
    while held + nbytes > POOL_BYTES and i < len(_pool):
        if _unused(i):
            held -= _pool.pop(i).nbytes
        else:
            i += 1
    return held + nbytes <= POOL_BYTES


def _held_bytes() -> int:
    return sum(b.nbytes for b in _pool)


def release() -> int:
    """Let go of every free buffer (buffers in use stay until their tensors die and the pool needs
    room); returns the bytes let go."""
    with _lock:
        before = _held_bytes()
        for i in reversed(range(len(_pool))):
            if _unused(i):
                del _pool[i]
        return before - _held_bytes()


def pooled_bytes() -> int:
    """Memory the pool holds now, free or in use."""
    with _lock:
        return _held_bytes()


def advise_huge_pages(address: int, nbytes: int) -> None:
    """Ask the kernel to back ``[address, address + nbytes)`` with 2 MiB transparent huge pages
    (``madvise`` mode, the common default): first touch then faults 512x fewer times. Only the
    huge-page-aligned interior is advised, and where the advice is not honoured (another OS, THP
    off) nothing changes but the speed."""
    if _LIBC is None or nbytes < 2 * HUGE_PAGE:
        return
    start = -(-address // HUGE_PAGE) * HUGE_PAGE
    stop = (address + nbytes) // HUGE_PAGE * HUGE_PAGE
    _LIBC.madvise(ctypes.c_void_p(start), ctypes.c_size_t(stop - start), _MADV_HUGEPAGE)
