"""``study doctor`` on this machine: real rendering, a real SQLite file, the real disk."""

from __future__ import annotations

import subprocess
import sys

from study.commands import doctor


def test_doctor_prints_every_check_and_passes_here(tmp_path):
    out = subprocess.run([sys.executable, "-m", "study", "doctor", "--db", f"sqlite:///{tmp_path / 'd.db'}",
                          "--run-root", str(tmp_path / "runs"), "--min-free-gb", "0.01"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    for check in ("render a frame", "torch device", "database", "results writes", "slurm", "disk for runs"):
        assert check in out.stdout
    assert "MUJOCO_GL=" in out.stdout and "renderer" in out.stdout and "torch " in out.stdout


def test_database_check_fails_on_an_unwritable_location(tmp_path):
    locked = tmp_path / "ro"
    locked.mkdir()
    (locked / "sub").write_text("a file where the folder should be")
    status, detail, advice = doctor.check_db(f"sqlite:///{locked / 'sub' / 'x.db'}")
    assert status == doctor.FAIL and "sub" in detail and advice


def test_database_check_leaves_nothing_behind(tmp_path):
    url = f"sqlite:///{tmp_path / 'x.db'}"
    status, detail, _ = doctor.check_db(url)
    assert status == doctor.OK and "no database yet" in detail and not (tmp_path / "x.db").exists()  # not created
    import sqlalchemy

    from study.store import Store

    Store(url, migrate=True).close()
    assert doctor.check_db(url)[0] == doctor.OK

    engine = sqlalchemy.create_engine(url)
    with engine.connect() as conn:
        before = conn.execute(sqlalchemy.text("SELECT version FROM schema_version")).all()
    assert doctor.check_db(url)[0] == doctor.OK  # a second time, on the existing database
    with engine.connect() as conn:
        assert conn.execute(sqlalchemy.text("SELECT version FROM schema_version")).all() == before


def test_disk_check_fails_below_the_threshold(tmp_path):
    assert doctor.check_disk(str(tmp_path / "not" / "yet"), 0.0)[0] == doctor.OK
    status, _, advice = doctor.check_disk(str(tmp_path), 1e9)
    assert status == doctor.FAIL and "--run-root" in advice


def test_cuda_requested_without_gpu_fails_with_advice():
    import torch

    status, _, advice = doctor.check_torch("cuda")
    assert status == (doctor.OK if torch.cuda.is_available() else doctor.FAIL)
    assert torch.cuda.is_available() or "CUDA build" in advice


def test_writes_check_says_how_each_executor_writes_a_sqlite_file(tmp_path):
    status, detail, _ = doctor.check_writes(f"sqlite:///{tmp_path / 'x.db'}", str(tmp_path / "runs"))
    assert status == doctor.OK and "debug and local jobs write it directly" in detail
    assert "Slurm jobs write their journals only" in detail and "is on" not in detail  # a local disk here
