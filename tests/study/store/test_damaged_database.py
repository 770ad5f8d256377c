"""One line for every damaged file: a results database whose pages are damaged (its header intact, so it
opens) gives one line naming it and what to do, from every command that reads it, never a traceback."""

from __future__ import annotations

import sqlite3
import subprocess

from tests.conftest import study_cmd
from tests.study.test_results import build_small_db


def test_a_results_database_with_damaged_pages_is_one_line(tmp_path, subprocess_env):
    url = build_small_db(tmp_path / "small.db")
    path = tmp_path / "small.db"
    with sqlite3.connect(path) as conn:  # the pages of the results, not the schema's: the file still opens
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        page = conn.execute("PRAGMA page_size").fetchone()[0]
        roots = [r for (r,) in conn.execute("SELECT rootpage FROM sqlite_master WHERE tbl_name IN "
                                            "('runs', 'eval_episodes', 'study_runs') AND rootpage > 0")]
    data = bytearray(path.read_bytes())
    for root in roots:  # each b-tree's root page garbled
        data[(root - 1) * page:(root - 1) * page + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))
    out = subprocess.run(study_cmd("status", "--db", url, "--run-root", str(tmp_path / "runs")), env=subprocess_env,
                         capture_output=True, text=True, timeout=120)
    said = (out.stdout + out.stderr).strip()
    assert out.returncode == 2 and "Traceback" not in said, said[-3000:]
    assert len(said.splitlines()) == 1 and url in said and "damaged" in said, said
