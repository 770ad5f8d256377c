"""CPU memory reuse: keep freed memory in the process instead of handing big blocks back to the OS.

glibc serves every allocation above 32 MiB with a fresh ``mmap`` and unmaps it on free, so each
CPU update at batch 256 (activations of 35-65 MB each, their gradients, float copies of the
observations) faults in hundreds of MB of new zeroed pages: measured on 2 cores, ours took
1.08 s an update with glibc's defaults and 0.82 s with freed memory kept (plain DrQ-v2: 1.79 s and
0.95 s; ``study bench agent`` prints both). The price: the process keeps its peak heap.
GPU runs barely allocate CPU memory, so runs only switch this on when they compute on the CPU.

Storage that must stay lazy (the replay: 21 GB at the paper's capacity, committed as it fills) takes
:func:`lazy_zeros` instead of ``np.zeros``, whatever malloc is told.
"""

from __future__ import annotations

import ctypes
import math
import mmap
import sys

import numpy as np

# mallopt parameters (glibc malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_KEEP_BYTES = 2**31 - 1  # the largest int mallopt takes: trim the heap top back to the OS only past 2 GiB free
_GLIBC_MMAP_MAX = 65536  # glibc's default M_MMAP_MAX


def _mallopt():
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(None).mallopt
    except AttributeError:  # a libc without mallopt (musl)
        return None
    fn.argtypes, fn.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return fn


def reuse_freed_cpu_memory(enabled: bool = True) -> bool:
    """Serve big CPU allocations from the heap and keep freed memory for reuse (``enabled``), or go
    back to glibc's behaviour; process-wide. Returns whether the allocator took the setting
    (False where it is not glibc)."""
    mallopt = _mallopt()
    if mallopt is None:
        return False
    if enabled:
        return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _KEEP_BYTES))
    return bool(mallopt(_M_MMAP_MAX, _GLIBC_MMAP_MAX)) and bool(mallopt(_M_TRIM_THRESHOLD, 128 * 1024))


def lazy_zeros(shape: tuple[int, ...], dtype) -> np.ndarray:
    """A zero-filled array whose pages the OS commits only as they are first written: its own
    anonymous mapping, whatever malloc is told.

    Why not ``np.zeros``: its calloc is lazy only while glibc maps big blocks itself. With freed
    memory kept (:func:`reuse_freed_cpu_memory`) a block comes from the heap, and where the heap
    cannot grow in place (another mapping sits above it, common in a process that has loaded torch
    and MuJoCo) glibc zeroes the whole block by hand: 21 GB resident at once for the paper's replay.
    """
    dtype = np.dtype(dtype)
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes == 0:
        return np.zeros(shape, dtype)
    return np.frombuffer(mmap.mmap(-1, nbytes), dtype=dtype).reshape(shape)
