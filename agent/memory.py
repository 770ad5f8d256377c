"""CPU memory reuse: keep freed memory in the process instead of handing big blocks back to the OS.

glibc serves every allocation above 32 MiB with a fresh ``mmap`` and unmaps it on free, so each
CPU update at batch 256 (activations of 35-65 MB each, their gradients, float copies of the
observations) faults in hundreds of MB of new zeroed pages: measured on 2 cores, ours took
1.08 s an update with glibc's defaults and 0.82 s with freed memory kept (plain DrQ-v2: 1.79 s and
0.95 s; ``study bench agent`` prints both). The price: the process keeps its peak heap.
GPU runs barely allocate CPU memory, so runs only switch this on when they compute on the CPU.
"""

from __future__ import annotations

import ctypes
import sys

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
