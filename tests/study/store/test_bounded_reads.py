"""Every read is bounded: a journal whose tail runs on for a gigabyte without a newline, and a small gzip export
that inflates to a gigabyte, are each refused in one line naming the file and the place, by a process whose
address space is capped well below that size (so a read of the whole costs a MemoryError, not a slow pass)."""

from __future__ import annotations

import gzip
import json
import os
import resource
import subprocess
import sys
import zlib

from study.grid import parse_grid
from study.journal import records
from study.store import Store
from tests.conftest import ROOT

GIB = 1 << 30
CAP = 640 << 20  # bytes of address space for the reading process: the imports take about 230 MB
GRID = """
study: bounded
tasks: [cartpole_balance]
seeds: [1]
train_frames: 1000
eval: {every_frames: 500, episodes: 1}
agent: {seed_frames: 990}
augmentation: none
"""


def _capped(code: str) -> subprocess.CompletedProcess:
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))

    return subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)},
                          preexec_fn=cap, capture_output=True, text=True, timeout=120)


def test_a_journal_tail_of_a_gigabyte_without_a_newline_is_refused_in_bounded_memory(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    grid = parse_grid(GRID, "bounded.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    folder = tmp_path / "runs" / "bounded" / rid
    folder.mkdir(parents=True)
    path = folder / "journal.jsonl"
    start = records.start(rid, 1, host="h", pid=1, device="cpu", job_id=None, code_version="v", run_dir=None,
                          log_path=None)
    path.write_text(json.dumps(start) + "\n")
    offset = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(offset + GIB)  # sparse: a gigabyte of zero bytes, no newline
    out = _capped(f"from study.store import Store\ncounts = Store({store.url!r}).sync({str(tmp_path / 'runs')!r})\n"
                  "print(counts.set_aside)")
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"{path} (byte {offset}): a line of over 1,048,576 bytes" in out.stdout, out.stdout


def test_a_gzip_export_that_inflates_to_a_gigabyte_is_refused_in_bounded_memory(tmp_path):
    bomb = tmp_path / "bomb.jsonl.gz"
    header = json.dumps({"format": "augstudy-study-export", "version": 1, "schema_version": 4,
                         "study": {"name": "bomb", "grid_path": "", "grid_text": "", "grid_hash": ""}}) + "\n"
    squeeze = zlib.compressobj(1, zlib.DEFLATED, 31)  # the gzip format
    with open(bomb, "wb") as f:
        f.write(squeeze.compress(header.encode()))
        zeros = b"0" * (1 << 20)
        for _ in range(GIB >> 20):
            f.write(squeeze.compress(zeros))
        f.write(squeeze.flush())
    with gzip.open(bomb) as f:
        assert bomb.stat().st_size < 8 << 20 and f.readline() == header.encode()
    out = _capped(f"from study.errors import ConfigError\nfrom study.store.exchange import read_export\ntry:\n"
                  f"    read_export({str(bomb)!r})\nexcept ConfigError as e:\n    print(e)\n")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith(f"{bomb}:2: a line of over 8,388,608 characters"), out.stdout
