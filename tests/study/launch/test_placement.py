"""Where the results database lives relative to the jobs: which jobs write it directly and which write journals
only, the network filesystem under a SQLite file or a run root, read from a mount table, and a journal-only
run that its journal calls done never run again."""

from __future__ import annotations

from pathlib import Path

import pytest

from study import journal
from study.grid.launcher_settings import LauncherSettings
from study.launch import placement
from study.launch.launcher import run_jobs_for
from study.store import Store

POSTGRES = "postgresql+psycopg://augstudy@db.cluster/augstudy"


def _mounts(tmp_path, *extra: str):
    """This machine's mount table with ``extra`` lines (a cluster's shared mounts, ``device point type ...``)
    mounted over it; each mount point is made, as a real one exists."""
    for line in extra:
        Path(line.split()[1].replace("\\040", " ")).mkdir(parents=True, exist_ok=True)
    table = tmp_path / "mounts"
    table.write_text(Path(placement.MOUNTS).read_text() + "".join(f"{line}\n" for line in extra))
    return table


def test_the_filesystem_of_a_path_is_its_deepest_mount(tmp_path):
    table = _mounts(tmp_path, f"fs1:/export {tmp_path}/shared nfs4 rw,relatime 0 0",
                    f"lnet:/scratch {tmp_path}/shared/scratch\\040space lustre rw 0 0")
    here = placement.filesystem(tmp_path)
    assert here and here not in placement.NETWORK_FILESYSTEMS, here  # a test folder on a local disk
    assert placement.network_filesystem(tmp_path / "shared" / "not" / "made" / "study.db", table) == "nfs4"
    assert placement.network_filesystem(tmp_path / "shared" / "scratch space" / "runs", table) == "lustre"
    assert placement.network_filesystem(tmp_path / "sharedness", table) is None  # a prefix is not a parent
    assert placement.filesystem(tmp_path, tmp_path / "no such table") is None


def test_slurm_jobs_write_journals_only_on_sqlite_unless_the_grid_says(tmp_path):
    sqlite = f"sqlite:///{tmp_path / 'study.db'}"
    slurm, local = LauncherSettings(executor="slurm"), LauncherSettings(executor="local")
    assert not placement.direct_writes(slurm, sqlite) and placement.direct_writes(local, sqlite)
    assert placement.direct_writes(slurm, POSTGRES)  # PostgreSQL serves every host
    assert placement.direct_writes(LauncherSettings(executor="slurm", direct_db=True), sqlite)
    assert not placement.direct_writes(LauncherSettings(executor="local", direct_db=False), sqlite)
    assert not placement.direct_writes(LauncherSettings(executor="simulate"), sqlite)

    table = _mounts(tmp_path, f"fs1:/export {tmp_path / 'shared'} nfs4 rw 0 0")
    shared = f"sqlite:///{tmp_path / 'shared' / 'study.db'}"
    warn, line = placement.writes_line(slurm, shared, tmp_path / "shared" / "runs", table)
    assert not warn and line.startswith("jobs write their journals only (Slurm jobs run on other hosts")
    assert f"the SQLite file {tmp_path / 'shared' / 'study.db'} is on nfs4" in line
    assert f"the run root {tmp_path / 'shared' / 'runs'} is on nfs4" in line
    warn, line = placement.writes_line(local, shared, tmp_path / "runs", table)  # SQLite's locks on NFS: said
    assert warn and "straight into the SQLite file" in line and "is on nfs4" in line
    warn, line = placement.writes_line(None, POSTGRES, tmp_path / "shared" / "runs", table)
    assert not warn and "every executor write results straight into the database" in line and "nfs4" in line
    assert placement.is_quiet(local, sqlite, tmp_path / "runs") and not placement.is_quiet(slurm, sqlite, "runs")


def test_a_slurm_job_on_sqlite_takes_its_config_and_no_database_writes(tmp_path):
    from study.grid import parse_grid
    from tests.study.launch.test_launcher import tiny

    url = f"sqlite:///{tmp_path / 'study.db'}"
    grid = parse_grid(tiny(tmp_path).read_text(), "tiny.yaml")
    store = Store(url, migrate=True)
    store.register(grid)
    rid = grid.runs[0].run_id
    (job,) = run_jobs_for(store, {rid: str(tmp_path / rid)}, LauncherSettings(executor="slurm"), "owner")
    assert job.direct_db is False and job.config == store.run_config(rid) and job.database == store.database_id
    (job,) = run_jobs_for(store, {rid: str(tmp_path / rid)}, LauncherSettings(executor="local"), "owner")
    assert job.direct_db is True and job.config is None  # read from the database it writes


def test_a_journal_only_run_done_in_its_journal_is_never_run_again(tmp_path):
    # Before its journal has landed, the database still calls the run pending: a requeued pack skips it on
    # its journal's word, and its recorder refuses to start or resume it (which would reopen its result).
    from study.errors import DatabaseError
    from study.job.recorder import JournaledRecorder
    from study.job.runner import RunJob
    from study.launch.packing import PackedJob

    rid, run_dir = "0123456789abcdef", tmp_path / "runs" / "0123456789abcdef"
    where = dict(host="node1", pid=1, device="cpu", job_id="7_0", code_version="v", log_path=None)
    rec = JournaledRecorder(rid, run_dir, None, direct=False)
    rec.start(**where)
    rec.finish(frames=200, wall_seconds=1.0)
    rec.close()
    url = f"sqlite:///{tmp_path / 'never-opened.db'}"
    job = RunJob(run_id=rid, db_url=url, run_dir=str(run_dir), direct_db=False, config={})
    assert PackedJob([job])() == [None]  # skipped: no process started, no database read
    assert not (tmp_path / "never-opened.db").exists()
    rec = JournaledRecorder(rid, run_dir, None, direct=False)
    with pytest.raises(DatabaseError, match="already done .*journal"):
        rec.start(**where)
    with pytest.raises(DatabaseError, match="already done .*journal"):
        rec.resume(1, frame=0, step=0, **where)
    assert rec.fail_unstarted("RuntimeError: no GPU", **where) is None  # a done run's failure to start: nothing
    rec.close()
    assert [r["kind"] for _, r in journal.read(run_dir / journal.JOURNAL_NAME)[0]] == ["start", "finish"]
