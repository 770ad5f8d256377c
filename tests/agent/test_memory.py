"""agent.memory: freed big CPU blocks stay in the process when reuse is on, and go back to the OS when off;
lazily zeroed storage (the replay's) stays uncommitted whatever malloc is told."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
import torch

from agent.memory import reuse_freed_cpu_memory
from tests.conftest import ROOT

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _rss_kept_after_freeing(nbytes: int) -> int:
    block = torch.ones(nbytes, dtype=torch.uint8)  # touched: resident
    before_free = _rss_bytes()
    del block
    return _rss_bytes() - (before_free - nbytes)


def test_reuse_keeps_freed_blocks_and_off_returns_them():
    big = 256 << 20
    try:
        assert reuse_freed_cpu_memory(False)
        assert _rss_kept_after_freeing(big) < big // 4  # glibc's default: unmapped on free
        assert reuse_freed_cpu_memory(True)
        assert _rss_kept_after_freeing(big) > big * 3 // 4  # kept in the heap for the next update
    finally:
        reuse_freed_cpu_memory(False)


# In a fresh interpreter (the allocator settings are process-wide): reuse on, and a mapping just above
# the heap's end so that the heap cannot grow in place, as happens in a process that has loaded torch
# and MuJoCo. Prints the MB each allocation made resident.
_COMMITTED = textwrap.dedent("""
    import ctypes, numpy as np
    from agent import memory
    from agent.replay import ReplayBuffer

    def rss_mb():
        return int(open("/proc/self/statm").read().split()[1]) * 4096 >> 20

    libc = ctypes.CDLL(None)
    libc.sbrk.restype, libc.sbrk.argtypes = ctypes.c_void_p, [ctypes.c_long]
    libc.mmap.restype = ctypes.c_void_p
    libc.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long]
    assert memory.reuse_freed_cpu_memory()
    wall = libc.sbrk(0) + (64 << 20)
    MAP_PRIVATE_ANONYMOUS, MAP_FIXED_NOREPLACE = 0x22, 0x100000
    assert libc.mmap(wall, 4096, 0, MAP_PRIVATE_ANONYMOUS | MAP_FIXED_NOREPLACE, -1, 0) == wall
    before = rss_mb()
    # a tenth of the paper's capacity: 2.1 GB of frames (a regression commits it all, not 21 GB)
    replay = ReplayBuffer(100_000, (3, 84, 84), (6,), 3, 3, 0.99, seed=0)
    after_replay = rss_mb()
    plain = np.zeros(1 << 30, dtype=np.uint8)
    print(after_replay - before, rss_mb() - after_replay)
""")


def test_the_replay_is_committed_as_it_fills_even_where_malloc_would_zero_it_by_hand():
    out = subprocess.run([sys.executable, "-c", _COMMITTED], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    replay_mb, plain_mb = map(int, out.stdout.split())
    assert replay_mb < 64  # nothing but the bookkeeping
    assert plain_mb > 900  # np.zeros under the same conditions: every page written, so the check can fail
