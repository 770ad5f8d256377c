"""End to end: the README's main job on the micro-grid, for real (dm_control rendering, SQLite file)."""

import hashlib
import sqlite3
import subprocess

import pytest

from tests.conftest import ROOT, study_cmd


def table_digest(db) -> str:
    con = sqlite3.connect(db)
    h = hashlib.sha256()
    for table in ("studies", "cells", "runs", "eval_episodes", "train_metrics", "aug_schedule"):
        for row in con.execute(f"SELECT * FROM {table} ORDER BY 1"):  # noqa: S608 (fixed table names)
            h.update(repr(row).encode())
    return h.hexdigest()


@pytest.mark.slow
def test_micro_grid_end_to_end(tmp_path, subprocess_env):
    grid = str(ROOT / "grids" / "micro.yaml")
    launch = study_cmd("launch", grid, "--run-root", str(tmp_path / "runs"), "--no-progress")
    out = subprocess.run(launch, env=subprocess_env, capture_output=True, text=True, cwd=tmp_path, timeout=1500)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "micro: 4/4 runs done" in out.stdout

    db = tmp_path / "study.db"
    con = sqlite3.connect(db)
    assert con.execute("SELECT status, count(*) FROM runs GROUP BY status").fetchall() == [("done", 4)]
    per_run = con.execute("SELECT run_id, count(*), group_concat(DISTINCT frame) FROM eval_episodes "
                          "GROUP BY run_id").fetchall()
    assert len(per_run) == 4 and all(n == 4 and frames == "0,2000" for _, n, frames in per_run)
    host, device, version, config = con.execute("SELECT host, device, code_version, config FROM runs").fetchone()
    assert host and device == "cpu" and version and '"pad_crop"' in "".join(
        r[0] for r in con.execute("SELECT config FROM runs"))
    assert con.execute("SELECT count(*) FROM train_metrics WHERE name = 'critic_loss'").fetchone()[0] == 4  # once per run: its second episode updates
    con.close()

    before = table_digest(db)
    again = subprocess.run(launch, env=subprocess_env, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert again.returncode == 0 and "0 to launch" in again.stderr
    assert table_digest(db) == before  # launching again starts no run and changes no row

    report = subprocess.run(study_cmd("report", "--study", "micro", "--reps", "500"), env=subprocess_env,
                            capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert report.returncode == 0, report.stderr
    out_dir = tmp_path / "reports" / "micro"
    for name in ("learning_curves.png", "learning_curves.pdf", "final_returns.csv", "final_returns.md"):
        assert (out_dir / name).stat().st_size > 0
    csv = (out_dir / "final_returns.csv").read_text().splitlines()
    assert csv[0].startswith("cell,task,runs") and len(csv) == 3
    assert all(",cartpole_balance,2,2000," in line for line in csv[1:])
