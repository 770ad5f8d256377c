"""The Slurm executor against a real single-node Slurm (tests/study/slurm_cluster.py): a tiny grid runs as
a job array through submitit, its jobs writing journals only (a SQLite database), landed by sync; a run sent
``scancel --signal=USR2`` mid-training is requeued, resumes from its checkpoint and ends with exactly the
evaluation rows of an uninterrupted twin; jobs that die before their runs' first record fail them with why.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from submitit.core.utils import DelayedSubmission

from agent.checkpoint import Checkpoint
from study import journal
from study.grid import load_grid
from study.store import Store, reading
from tests.study import slurm_cluster

ROOT = Path(__file__).resolve().parents[3]
REASON = slurm_cluster.available()
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or "")

GRID = """\
study: {name}
tasks: [cartpole_balance]
seeds: [{seed}]
train_frames: {frames}
eval: {{every_frames: 1000, episodes: 1}}
env: {{action_repeat: 10, image_size: 48}}
agent: {{seed_frames: 500, num_expl_steps: 20, batch_size: 8, hidden_dim: 32, feature_dim: 16, replay_capacity: 150}}
axes:
  augmentation: {augs}
launcher: {{executor: slurm, device: cpu, timeout_min: 15, signal_delay_s: 30, {launcher}}}
"""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = slurm_cluster.SlurmCluster(tmp_path_factory.mktemp("slurm"))
    old = os.environ.get("SLURM_CONF")
    try:
        c.start()
        os.environ["SLURM_CONF"] = str(c.conf)
        yield c
    finally:
        c.stop()
        if old is None:
            os.environ.pop("SLURM_CONF", None)
        else:
            os.environ["SLURM_CONF"] = old


def _launch(tmp_path: Path, name: str, seed: int = 0, frames: int = 1000, augs: str = "[none]",
            launcher: str = "cpus_per_task: 1") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(GRID.format(name=name, seed=seed, frames=frames, augs=augs, launcher=launcher))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-m", "study", "launch", str(path), "--db", _db(tmp_path),
                          "--run-root", str(tmp_path / "runs"), "--no-progress"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return path


def _db(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'study.db'}"


def _wait_done(store: Store, cluster, run_root: Path, timeout: float = 200) -> None:
    """Until every run is done, landing the jobs' journals as `study status` would (they write nothing else)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        store.sync(run_root)
        runs = reading.runs(store)
        if set(runs["status"]) == {"done"}:
            return
        assert "failed" not in set(runs["status"]), runs[["run_id", "status", "error", "job_id"]].to_string()
        time.sleep(1)
    pytest.fail("runs not done in time:\n" + reading.runs(store)[["run_id", "status", "job_id"]].to_string()
                + "\n" + cluster.run("squeue") + cluster.log("slurmctld")[-2000:])


def _wait_journals(paths: list[Path], cluster, timeout: float = 200) -> None:
    """Until each journal of ``paths`` says its run is done (read from the files: not through the database)."""
    deadline = time.time() + timeout
    while not all(journal.finished(p, p.parent.name) for p in paths):
        assert time.time() < deadline, cluster.run("squeue") + "".join(
            p.read_text()[-2000:] for p in paths[0].parents[1].rglob("*_log.err"))
        time.sleep(1)


def test_packed_runs_share_one_job(cluster, tmp_path):
    # runs_per_job: 2 -> one array task holding both runs, each in its own process with one of the two CPUs
    _launch(tmp_path, "packed", augs="[none, {name: pad_crop, pad: 4}]", launcher="cpus_per_task: 2, runs_per_job: 2")
    store = Store(_db(tmp_path))
    _wait_done(store, cluster, tmp_path / "runs")
    runs = reading.runs(store)
    assert len(runs) == 2 and len(set(runs["job_id"])) == 1, runs[["run_id", "job_id"]]
    assert [r["threads"] for r in runs["runtime"]] == [1, 1]
    assert len(reading.episodes(store, "packed")) == 4


def test_usr2_requeues_and_resumes_exactly(cluster, tmp_path):
    # The twin is the same run (same resolved configuration, same run id): it trains in a database and run
    # root of its own, uninterrupted, while the other is preempted.
    twin_root, tmp_path = tmp_path / "twin", tmp_path / "preempted"
    twin_root.mkdir()
    tmp_path.mkdir()
    _launch(twin_root, "twin", seed=5, frames=2000)
    path = _launch(tmp_path, "preempted", seed=5, frames=2000)
    run_id = load_grid(path).runs[0].run_id
    store, twin_store = Store(_db(tmp_path)), Store(_db(twin_root))
    job_id = store.run_states([run_id])[run_id]["job_id"]
    ckpt = Checkpoint(tmp_path / "runs" / "preempted" / run_id / "checkpoint")
    deadline = time.time() + 200
    while time.time() < deadline:
        try:
            info = ckpt.info()
        except (OSError, RuntimeError, EOFError):
            info = None
        if info and info["frame"] >= 1000:
            break
        time.sleep(0.3)
    else:
        pytest.fail("no checkpoint at frame 1000 in time\n" + cluster.run("squeue"))
    cluster.run("scancel", "--signal=USR2", job_id)
    _wait_done(store, cluster, tmp_path / "runs", timeout=240)
    _wait_done(twin_store, cluster, twin_root / "runs", timeout=120)
    assert reading.runs(store).attempt.tolist() == [1] and reading.runs(twin_store).attempt.tolist() == [1]
    logs = "".join(p.read_text() for p in (tmp_path / "runs" / "preempted").rglob("*_log.out"))
    assert f"run {run_id} resumes attempt 1 from its checkpoint at frame 1000" in logs, logs[-3000:]
    cols = ["frame", "episode", "return", "length"]
    pre = [tuple(r) for r in reading.episodes(store, "preempted")[cols].itertuples(index=False)]
    twin = [tuple(r) for r in reading.episodes(twin_store, "twin")[cols].itertuples(index=False)]
    assert [r[0] for r in twin] == [0, 1000, 2000] and pre == twin


def test_retry_and_probe_run_on_slurm_with_the_grids_resources(cluster, tmp_path):
    # The grid asks for resources Slurm's defaults would not give (2 CPUs, 15 minutes, a comment), and holds
    # its jobs (sbatch --hold) so that the test sees them queued. Its run is cancelled before it starts; `study
    # retry --failed` must submit it again with the grid's resources (read back from the scheduler), and
    # `study probe` must run on Slurm too.
    path = tmp_path / "retried.yaml"
    path.write_text(GRID.format(name="retried", seed=0, frames=1000, augs="[none]",
                                launcher="cpus_per_task: 2, sbatch: {comment: augstudy-retry, hold: true}")
                    + "probe:\n  episodes: 1\n  include:\n    - {augmentation: {name: pad_crop, pad: 4}}\n")
    run_root = tmp_path / "runs"
    _study(tmp_path, "launch", str(path), "--run-root", str(run_root), "--no-progress")
    store = Store(_db(tmp_path))
    rid = load_grid(path).runs[0].run_id
    first_job = store.run_states([rid])[rid]["job_id"]
    _study(tmp_path, "cancel", "--study", "retried")
    assert reading.runs(store).error.tolist() == ["cancelled with study cancel"]

    out = _study(tmp_path, "retry", "--failed", "--run-root", str(run_root), "--no-progress")
    assert "retried 1: 1 submitted to Slurm" in out, out
    state = store.run_states([rid])[rid]
    assert state["job_id"] != first_job and state["run_dir"] == str(run_root.resolve() / "retried" / rid)
    assert state["status"] == "pending" and reading.runs(store).error.isna().all()  # queued, not "failed"
    job = cluster.run("scontrol", "show", "job", state["job_id"])
    assert "TimeLimit=00:15:00" in job and "NumCPUs=2" in job and "Comment=augstudy-retry" in job, job
    cluster.run("scontrol", "release", state["job_id"])
    _wait_done(store, cluster, run_root)
    assert reading.runs(store).attempt.tolist() == [1]

    out = _study(tmp_path, "probe", str(path), "--run-root", str(run_root), "--no-progress")
    assert "submitted 1 probe jobs to Slurm for 1 runs" in out, out
    assert "jobs write their journals only (Slurm jobs run on other hosts" in out, out
    held = cluster.run("squeue", "-h", "-o", "%i").split()
    assert len(held) == 1 and "Comment=augstudy-retry" in cluster.run("scontrol", "show", "job", held[0])
    # A probe job, like a training job, never opens the SQLite file from a compute node: taken away while the
    # job runs, the probe still ends with its results in the run's journal, which sync lands once it is back.
    store.close()
    away = tmp_path / "away"
    away.mkdir()
    db_files = sorted(tmp_path.glob("study.db*"))  # with SQLite's -wal and -shm, if any
    for f in db_files:
        f.rename(away / f.name)
    cluster.run("scontrol", "release", held[0])
    deadline = time.time() + 150
    while cluster.run("squeue", "-h", "-o", "%i").split():
        assert time.time() < deadline, cluster.run("squeue")
        time.sleep(1)
    logs = "".join(p.read_text()[-2000:] for p in run_root.rglob("*_log.err"))
    probed, _ = journal.read(run_root / "retried" / rid / journal.JOURNAL_NAME)
    ops = [rec["value"]["op_spec"]["name"] for _, rec in probed if rec["kind"] == "probe"]
    assert sorted(ops) == ["none", "pad_crop"], logs
    assert not list(tmp_path.glob("study.db*")) and (run_root / "retried" / rid / "probe.json").exists()
    for f in db_files:
        (away / f.name).rename(f)
    assert reading.probes(store).empty
    assert "2 records landed" in _study(tmp_path, "sync", "--run-root", str(run_root))
    assert sorted(reading.probes(store).op) == ["none", "pad_crop"]


def _study(tmp_path: Path, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-m", "study", *args, "--db", _db(tmp_path)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout + out.stderr


def test_a_job_array_that_cannot_start_fails_with_why_then_retried_lands_through_sync(cluster, tmp_path):
    # One launch of two runs as one job array, neither of which can start: one asks for a CUDA device its node
    # lacks (the launcher cannot check another host's devices), fails in its device setup and says why in its
    # journal; the other cannot write its journal (a folder where the file goes: not even root writes it), so
    # it leaves no record at all and its run is failed with how Slurm says the job ended and the job's log.
    path = tmp_path / "array.yaml"
    path.write_text(GRID.format(name="array", seed=0, frames=1000, augs="[none, {name: pad_crop, pad: 4}]",
                                launcher="cpus_per_task: 1").replace("device: cpu", "device: cuda"))
    cuda, blocked = (r.run_id for r in load_grid(path).runs)
    run_root = tmp_path / "runs"
    (run_root / "array" / blocked / journal.JOURNAL_NAME).mkdir(parents=True)
    said = _study(tmp_path, "launch", str(path), "--run-root", str(run_root), "--no-progress")
    assert "2 submitted" in said and "jobs write their journals only (Slurm jobs run on other hosts" in said, said
    store = Store(_db(tmp_path))
    jobs = {rid: state["job_id"] for rid, state in store.run_states([cuda, blocked]).items()}
    deadline = time.time() + 150
    while set(jobs.values()) & set(cluster.run("squeue", "-h", "-r", "-o", "%i").split()):
        assert time.time() < deadline, cluster.run("squeue")
        time.sleep(1)
    said = _study(tmp_path, "status", "--run-root", str(run_root))
    runs = reading.runs(store).set_index("run_id")
    assert runs.status.to_dict() == {cuda: "failed", blocked: "failed"}, said
    assert "Torch not compiled with CUDA enabled" in runs.loc[cuda, "error"] and runs.loc[cuda, "attempt"] == 1
    error = runs.loc[blocked, "error"]
    assert f"its Slurm job {jobs[blocked]} ended (FAILED, exit code 1:0) before the run wrote any record" in error
    log = Path(error.rsplit("see the job's log ", 1)[1])
    assert log.name == f"{jobs[blocked]}_0_log.err" and "IsADirectoryError" in log.read_text()

    # Retried on the CPU, both run, as one array of jobs that write their journals only (a SQLite database and
    # jobs on other hosts: each job as submitit hands it to Slurm says so), which `study status` lands.
    (run_root / "array" / blocked / journal.JOURNAL_NAME).rmdir()
    out = _study(tmp_path, "retry", "--failed", "--device", "cpu", "--run-root", str(run_root), "--no-progress")
    assert "retried 2: 2 submitted to Slurm" in out, out
    job_ids = list(reading.runs(store)["job_id"])
    arrays = {j.split("_")[0] for j in job_ids}
    assert len(arrays) == 1 and arrays != {jobs[cuda].split("_")[0]}  # one new array
    assert {j.split("_")[1] for j in job_ids} == {"0", "1"}
    retried = [DelayedSubmission.load(p).function for p in (run_root / "array" / "submitit").rglob("*_submitted.pkl")
               if p.name.split("_")[0] in arrays]
    assert len(retried) == 2 and {j.direct_db for j in retried} == {False} and all(j.config for j in retried)
    _wait_journals([run_root / "array" / rid / journal.JOURNAL_NAME for rid in (cuda, blocked)], cluster)
    assert set(reading.runs(store)["status"]) == {"pending"} and reading.episodes(store, "array").empty  # not written
    _study(tmp_path, "status", "--run-root", str(run_root))  # lands them
    runs = reading.runs(store).set_index("run_id")
    assert set(runs.status) == {"done"} and runs.attempt.to_dict() == {cuda: 2, blocked: 1}
    evals = reading.episodes(store, "array")
    assert sorted(set(evals["frame"])) == [0, 1000] and len(evals) == 4
    assert list(reading.runs(store)["job_id"]) == job_ids
    # Relaunching a finished grid submits nothing.
    assert "0 to launch" in _study(tmp_path, "launch", str(path), "--run-root", str(run_root), "--no-progress")
    assert list(reading.runs(store)["job_id"]) == job_ids


def test_a_waiting_adaptive_launcher_submits_each_wave_as_the_last_ends_and_a_killed_one_loses_nothing(
        cluster, tmp_path, monkeypatch, capsys):
    # Real runs on a grid whose first wave decides CycAug's claim and leaves Rand PR's open whatever the seeds
    # (tests/study/tiny_grids.py): the launcher is SIGKILLed while Slurm holds wave 1, one launch with --no-wait
    # submits nothing twice, and a waiting one submits wave 2 as wave 1 ends: PadCrop's and Rand PR's third seed,
    # not CycAug's (skipped, never submitted).
    from study.grid import parse_grid
    from study.launch import in_waves
    from tests.conftest import study_main
    from tests.study.processes import child_env, run_or_kill_at
    from tests.study.tiny_grids import decided_after_one_wave_grid

    path = tmp_path / "dmc.yaml"
    path.write_text(decided_after_one_wave_grid(
        "{executor: slurm, device: cpu, timeout_min: 15, cpus_per_task: 1}"))
    grid = parse_grid(path.read_text(), str(path))
    label = {c.key: c.label for c in grid.cells}
    cell = {r.run_id: label[r.cell_key].split("(")[0].split(",")[0] for r in grid.runs}
    args = ["launch", str(path), "--db", _db(tmp_path), "--run-root", str(tmp_path / "runs"), "--no-progress"]
    out = run_or_kill_at([sys.executable, "-m", "study", *args], child_env(), kill_at="waiting for dmc wave 1")
    assert "6 to launch" in out and "submitted 6 runs" in out, out  # wave 1 submitted, then the launcher killed
    store = Store(_db(tmp_path))
    runs = reading.runs(store, "dmc").set_index("run_id")
    first = runs.job_id[runs.seed < 2]
    assert first.notna().all() and runs.job_id[runs.seed == 2].isna().all(), runs
    code, out = study_main(monkeypatch, capsys, *args, "--no-wait")  # one wave per launch: it is Slurm's, back
    assert code == 0 and "0 to launch" in out and "in wave 1 of 2" in out, out
    monkeypatch.setattr(in_waves, "POLL_MAX_SECONDS", 2.0)  # these waves take seconds, a paper grid's hours
    code, out = study_main(monkeypatch, capsys, *args)  # started again: waits, then submits wave 2 as wave 1 ends
    assert code == 0, out
    said = " ".join(out.split())
    assert said.index("waiting for dmc wave 1") < said.index("cell augmentation=cycling, agent.lr=1.0, train_frames="
                                                            "2000: stopped after wave 1 (2 seeds)") \
        < said.index("wave 2: 2 runs of 2 cells") < said.index("every wave done, 1 runs skipped"), out
    assert "dmc: adaptive, 8/9 runs done, 1 skipped, every wave done" in said, out
    runs = reading.runs(store, "dmc").set_index("run_id")
    assert runs.job_id[first.index].tolist() == first.tolist(), runs  # wave 1 not resubmitted
    third = runs[runs.seed == 2]
    assert {cell[rid]: status for rid, status in third.status.items()} == {
        "augmentation=pad_crop": "done", "augmentation=rand_pr": "done", "augmentation=cycling": "skipped"}, third
    skipped = third.index[third.status == "skipped"]
    assert third.job_id[skipped].isna().all() and third.started_at[skipped].isna().all(), third  # never submitted
    ran = third.index[third.status == "done"]
    assert (third.started_at[ran] >= runs.finished_at[runs.seed < 2].max()).all(), runs[["started_at", "finished_at"]]
    store.close()
