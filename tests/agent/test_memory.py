"""agent.memory: freed big CPU blocks stay in the process when reuse is on, and go back to the OS when off."""

from __future__ import annotations

import os
import sys

import pytest
import torch

from agent.memory import reuse_freed_cpu_memory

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
