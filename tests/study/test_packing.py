"""PackedJob: k jobs in k real processes, threads split, one failure reported without losing the others."""

from __future__ import annotations

import dataclasses
import os

import pytest

from study.errors import LaunchError
from study.packing import PackedJob, split_threads


@dataclasses.dataclass
class Probe:
    """Stands for a RunJob: has a ``threads`` field, reports where and with how many threads it ran."""

    name: str
    threads: int = 1
    fail: bool = False

    def __call__(self):
        import torch

        if self.fail:
            raise RuntimeError(f"{self.name} broke")
        return {"name": self.name, "pid": os.getpid(), "torch_threads": torch.get_num_threads(),
                "field_threads": self.threads}


def test_split_threads_is_even_and_never_zero():
    assert split_threads(16, 3) == [6, 5, 5]
    assert split_threads(2, 4) == [1, 1, 1, 1]
    with pytest.raises(LaunchError):
        split_threads(4, 0)


def test_packed_jobs_run_in_separate_processes_with_split_threads():
    results = PackedJob([Probe("a"), Probe("b")], threads=3)()
    assert [r["name"] for r in results] == ["a", "b"]
    assert len({r["pid"] for r in results} | {os.getpid()}) == 3
    assert [r["torch_threads"] for r in results] == [2, 1]
    assert [r["field_threads"] for r in results] == [2, 1]


def test_one_failure_is_named_after_the_others_finish():
    with pytest.raises(LaunchError, match=r"1 of 2 packed runs failed: job 1 \(Probe\): RuntimeError: y broke"):
        PackedJob([Probe("x"), Probe("y", fail=True)], threads=2)()
