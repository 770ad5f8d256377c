"""The launcher with real submitit executors and real (tiny) runs: 32x32 frames, no updates, action repeat 10
(an evaluation episode is 100 rendered steps, not 500: these tests are about launching, not learning)."""

import contextlib
import dataclasses
import io
import os
import pickle
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rich.console import Console

from study.errors import SchemaVersionError
from study.grid import parse_grid
from study.grid.launcher_settings import LauncherSettings
from study.job.runner import RunJob
from study.launch import launcher, pool
from study.launch.launcher import LaunchReport, launch
from study.store import Store, reading
from tests.conftest import ROOT, one_line_error, study_cmd, study_main

TINY = """
study: tiny
tasks: [cartpole_balance]
seeds: {seeds}
train_frames: 200
eval: {{every_frames: 200, episodes: 1}}
env: {{image_size: 32, action_repeat: 10}}
agent: {{replay_capacity: {capacity}, seed_frames: 100}}
axes:
  augmentation: [none]
launcher: {{executor: {executor}, max_parallel: 1, device: cpu}}
"""


def tiny(tmp_path, seeds=1, executor="debug", capacity=1000):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(seeds=seeds, executor=executor, capacity=capacity))
    return path


def test_debug_executor_runs_and_records(tmp_path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    text = tiny(tmp_path).read_text().replace("device: cpu}", "device: cpu, speed: {channels_last: false, native_augment: false}}")
    grid = parse_grid(text, "tiny.yaml")
    report = launch(grid, url, run_root=tmp_path / "runs", progress=False)
    assert report.ok and report.done == 1
    store = Store(url)
    runs = reading.runs(store, "tiny")
    (run,) = runs.itertuples()
    assert run.status == "done" and run.attempt == 1 and run.frames_done == 200
    assert run.host and run.device == "cpu" and run.code_version and run.started_at <= run.finished_at
    assert run.config["env"]["image_size"] == 32
    # what the attempt ran with: the checked rendering backend, torch, and the grid's speed settings
    assert run.runtime["rendering"]["backend"] == os.environ.get("MUJOCO_GL", "egl")
    assert run.runtime["torch"] and run.runtime["threads"] >= 1
    assert run.runtime["speed"]["channels_last"] is False and run.runtime["speed"]["fused_optim"] is True
    assert run.runtime["augment_kernels"]["kernels"] == "torch"  # the grid switched the compiled ones off
    eps = reading.episodes(store, "tiny")
    assert eps.frame.tolist() == [0, 200] and (eps.length == 100).all()  # agent steps: 1000 frames / repeat 10
    ckpts = store.checkpoints(run.run_id)  # recorded through the journal as the run writes them
    resume, policy = ckpts[ckpts.kind == "resume"], ckpts[ckpts.kind == "policy"]
    assert resume.frame.tolist() == [0] and resume.path.item().endswith("checkpoint/checkpoint.pt")
    assert policy.frame.tolist() == [200] and policy.path.item().endswith("checkpoint/final_policy.pt")
    assert ckpts.deleted_at.notna().all() and (ckpts.bytes > 0).all()  # done: released (the grid probes nothing)
    again = launch(grid, url, run_root=tmp_path / "runs", progress=False)
    assert again.launched == 0 and again.already_done == 1
    assert reading.runs(store, "tiny").equals(runs) and reading.episodes(store, "tiny").equals(eps)


def test_a_failing_run_is_marked_failed_with_its_error(tmp_path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    # A replay smaller than one episode fails at agent step 10, after the first evaluation.
    grid = parse_grid(tiny(tmp_path, capacity=10).read_text(), "tiny.yaml")
    report = launch(grid, url, run_root=tmp_path / "runs", progress=False)
    assert not report.ok and report.failed == [grid.runs[0].run_id]
    run = reading.runs(Store(url), "tiny").iloc[0]
    assert run.status == "failed" and "smaller than one episode" in run.error
    assert "Traceback" in run.error


@dataclasses.dataclass
class SegfaultingRunJob(RunJob):
    """A real run whose process dies of SIGSEGV, as a crash in native code would: just after it starts
    (``when="start"``), or once its results have landed (``when="exit"``)."""

    when: str = "start"

    def _start(self, *args, **kwargs):
        checkpoint = super()._start(*args, **kwargs)
        if self.when == "start":
            os.kill(os.getpid(), signal.SIGSEGV)
        return checkpoint

    def __call__(self) -> dict:
        summary = super().__call__()
        os.kill(os.getpid(), signal.SIGSEGV)
        return summary


def _run_segfaulting(tmp_path, monkeypatch, when: str) -> tuple[LaunchReport, str, str]:
    """Execute one tiny run through the local executor as a SegfaultingRunJob; (report, run id, console)."""
    # The job's process unpickles SegfaultingRunJob from this module, which pytest imports by its basename.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), str(Path(__file__).parent)]))
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    grid = parse_grid(tiny(tmp_path, executor="local").read_text(), "tiny.yaml")
    store = Store(url, migrate=True)
    store.register(grid)
    store.close()
    rid = grid.runs[0].run_id
    job = SegfaultingRunJob(run_id=rid, db_url=url, run_dir=str(tmp_path / "runs" / rid), device="cpu", when=when)
    out = io.StringIO()
    outcomes = launcher.run_jobs([job], LauncherSettings(executor="local", max_parallel=1, timeout_min=30),
                                 console=Console(file=out, width=200))
    report = LaunchReport(total=1, already_done=0, held=0, outcomes=tuple(outcomes))
    return report, rid, out.getvalue()


def test_a_run_whose_process_dies_is_marked_failed_with_the_end_of_its_log(tmp_path, monkeypatch):
    report, rid, said = _run_segfaulting(tmp_path, monkeypatch, when="start")
    assert report.failed == [rid] and report.done == 0
    run = reading.runs(Store(f"sqlite:///{tmp_path / 'db.sqlite'}"), "tiny").iloc[0]
    assert run.status == "failed"  # not left 'running' by a process that cannot say so any more
    # submitit's account of the dead job, and the Python stack that faulthandler wrote to the job's log
    for text in (run.error, said):
        assert "has not produced any output" in text and "Segmentation fault" in text and "_start" in text
    assert len(run.error.splitlines()) <= 2 + pool.JOB_LOG_LINES


def test_a_job_that_dies_after_its_run_finished_counts_the_run_done(tmp_path, monkeypatch):
    report, rid, said = _run_segfaulting(tmp_path, monkeypatch, when="exit")
    assert report.failed == [] and report.done == 1
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}")
    run = reading.runs(store, "tiny").iloc[0]
    assert run.status == "done" and run.error is None and run.frames_done == 200
    assert reading.episodes(store, "tiny").frame.tolist() == [0, 200]
    assert "ended badly after its runs finished" in said and rid in said


def _counts(url):
    runs = reading.runs(Store(url), "tiny")
    return dict(runs.status.value_counts())


@pytest.mark.slow
def test_killed_launch_relaunch_finishes_only_the_missing_runs(tmp_path, subprocess_env):
    grid_path = tiny(tmp_path, seeds=3, executor="local")
    url = subprocess_env["AUGSTUDY_DB"]
    cmd = study_cmd("launch", str(grid_path), "--run-root", str(tmp_path / "runs"), "--no-progress")
    proc = subprocess.Popen(cmd, env=subprocess_env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 300
    while time.time() < deadline:
        time.sleep(1)
        if (tmp_path / "study.db").exists():
            try:
                c = _counts(url)
            except SchemaVersionError:  # the launcher has created the file and is writing its schema now
                continue
            if c.get("done", 0) >= 1 and c.get("running", 0) >= 1:
                break
    else:
        proc.kill()
        pytest.fail(f"the launch did not get going: {proc.communicate()[0]}")
    first_done = reading.runs(Store(url), "tiny").query("status == 'done'").run_id.tolist()
    os.killpg(proc.pid, signal.SIGKILL)  # the launcher and its running job die at once
    proc.wait()
    runs = reading.runs(Store(url), "tiny")
    killed = runs.query("status == 'running'").run_id.tolist()
    assert len(killed) == 1

    out = subprocess.run(cmd, env=subprocess_env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"{len(first_done)} done" in out.stderr and f"{3 - len(first_done)} to launch" in out.stderr
    after = reading.runs(Store(url), "tiny").set_index("run_id")
    assert (after.status == "done").all()
    for rid in first_done:  # untouched
        assert after.loc[rid, "attempt"] == 1
        assert after.loc[rid, "started_at"] == runs.set_index("run_id").loc[rid, "started_at"]
    assert after.loc[killed[0], "attempt"] == 2  # rerun from scratch
    eps = reading.episodes(Store(url), "tiny")
    assert len(eps) == 3 * 2  # two evaluations of one episode per run, no duplicates


def test_cli_rejects_a_bad_grid_and_writes_nothing(tmp_path, subprocess_env):
    bad = tmp_path / "bad.yaml"
    bad.write_text(tiny(tmp_path).read_text().replace("augmentation: [none]", "augmentation: [nonee]"))
    out = subprocess.run(study_cmd("launch", str(bad)), env=subprocess_env, capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 2
    assert "axes.augmentation[0].name" in out.stderr and "nonee" in out.stderr and "pad_crop" in out.stderr
    assert str(bad) in out.stderr
    assert not (tmp_path / "study.db").exists() and not (tmp_path / "runs").exists()


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this torch sees a GPU")
def test_a_launch_on_a_device_torch_lacks_refuses_in_one_line_before_writing(tmp_path, monkeypatch, capsys):
    grid_path = tiny(tmp_path, executor="local")
    code, out = study_main(monkeypatch, capsys, "launch", str(grid_path), "--device", "cuda", "--no-progress",
                           "--db", f"sqlite:///{tmp_path / 'study.db'}", "--run-root", str(tmp_path / "runs"))
    one_line_error(code, out, "not launched: launcher.device", "torch sees no GPU", "CPU only")
    assert len(out.strip().splitlines()) == 1, out
    assert not (tmp_path / "study.db").exists() and not (tmp_path / "runs").exists()  # nothing claimed, submitted


def test_jobs_that_die_before_their_first_record_are_failed_with_why_and_retried(tmp_path, monkeypatch, capsys):
    # Two real jobs of the local executor that cannot start their runs, past the launcher's own checks: one
    # asks for a CUDA device this torch lacks (it fails in the job's device setup and records why), the
    # other cannot write its journal (a folder where the file goes: not even root writes it), so it leaves
    # no record at all and the launcher fails it with the job's account. `study retry --failed` runs both.
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    grid_path = tiny(tmp_path, seeds=2, executor="local")
    grid = parse_grid(grid_path.read_text(), str(grid_path))
    store = Store(url, migrate=True)
    store.register(grid)
    cuda, blocked = (r.run_id for r in grid.runs)
    run_dirs = {rid: tmp_path / "runs" / "tiny" / rid for rid in (cuda, blocked)}
    (run_dirs[blocked] / "journal.jsonl").mkdir(parents=True)
    jobs = [RunJob(run_id=rid, db_url=url, run_dir=str(run_dirs[rid]), device="cuda" if rid == cuda else "cpu")
            for rid in (cuda, blocked)]
    said = io.StringIO()
    outcomes = launcher.run_jobs(jobs, LauncherSettings(executor="local", max_parallel=2, timeout_min=30),
                                 console=Console(file=said, width=200), store=store)
    assert [o.state for o in outcomes] == ["failed", "failed"], said.getvalue()
    runs = reading.runs(store, "tiny").set_index("run_id")
    assert runs.loc[cuda, "status"] == "failed" and runs.loc[cuda, "attempt"] == 1  # an attempt that never ran
    assert "Torch not compiled with CUDA enabled" in runs.loc[cuda, "error"]
    assert runs.loc[cuda, "device"] == "cuda" and runs.loc[cuda, "frames_done"] == 0
    assert runs.loc[blocked, "status"] == "failed" and runs.loc[blocked, "attempt"] == 0
    assert "IsADirectoryError" in runs.loc[blocked, "error"] and "journal.jsonl" in runs.loc[blocked, "error"]
    assert reading.episodes(store, "tiny").empty

    # Retried (in this process: quick), the first runs on the grid's CPU; the second, its journal still
    # blocked, is run again and fails again with the same reason.
    code, out = study_main(monkeypatch, capsys, "retry", "--failed", "--db", url, "--run-root",
                           str(tmp_path / "runs"), "--no-progress", "--executor", "debug")
    assert code == 1 and f"retried 2: 1 done, 1 failed: {blocked}" in out, out
    runs = reading.runs(store, "tiny").set_index("run_id")
    assert runs.status.to_dict() == {cuda: "done", blocked: "failed"} and runs.loc[cuda, "attempt"] == 2
    assert "IsADirectoryError" in runs.loc[blocked, "error"] and runs.loc[blocked, "attempt"] == 0
    assert len(reading.episodes(store, "tiny")) == 2


def test_a_job_whose_run_another_launcher_holds_comes_back_claimed_not_failed(tmp_path):
    # A real local job (a child process) whose run another launcher claimed before the job started: the job does
    # not run it and hands that back through submitit's pickle as a value; the launcher counts the run claimed
    # (still running elsewhere), says so, and leaves the run as the other launcher holds it.
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    grid = parse_grid(tiny(tmp_path, executor="local").read_text(), "tiny.yaml")
    store = Store(url, migrate=True)
    store.register(grid)
    rid = grid.runs[0].run_id
    assert store.claim([rid], "elsewhere:1:other") == [rid]
    job = RunJob(run_id=rid, db_url=url, run_dir=str(tmp_path / "runs" / rid), device="cpu", lease="here:2:mine")
    said = io.StringIO()
    outcomes = launcher.run_jobs([job], LauncherSettings(executor="local", max_parallel=1, timeout_min=30),
                                 console=Console(file=said, width=200), store=store)
    assert [o.state for o in outcomes] == ["claimed"], said.getvalue()
    report = LaunchReport(total=1, already_done=0, held=0, outcomes=tuple(outcomes))
    assert report.ok and report.still_running == 1 and report.launched == 0
    assert f"{rid}: claimed by another launcher before the job started; not run twice" in said.getvalue()
    assert store.run_states([rid])[rid]["status"] == "pending" and not store.run_error(rid)
    assert store.claim([rid], "here:2:mine") == []  # the other launcher's claim still holds


class _Raises:
    def __init__(self, error):
        self.error, self.run_id = error, "a"

    def __call__(self):
        raise self.error


def test_a_packs_claimed_runs_come_back_as_a_value_and_its_other_failures_as_its_error():
    from study.errors import LaunchError, PackFailedError, RunClaimedError

    mixed = PackFailedError("2 of 3 packed runs failed: ...", ("b",), 2)
    back = pickle.loads(pickle.dumps(mixed))  # as a pack's error crosses a process
    assert (type(back), str(back), back.claimed, back.failures) == (PackFailedError, str(mixed), ("b",), 2)
    assert pool.ClaimAware(_Raises(mixed))() == pool.NotRun(("b",), error=f"PackFailedError: {mixed}")
    assert pool.ClaimAware(_Raises(PackFailedError("1 of 2", ("b",), 1)))() == pool.NotRun(("b",))
    assert pool.ClaimAware(_Raises(RunClaimedError("run a is claimed")))() == pool.NotRun(("a",))
    for error in (PackFailedError("1 of 2 packed runs failed", (), 1), LaunchError("not a claim")):
        with pytest.raises(type(error)):  # a failure that is no claim stays the job's failure
            pool.ClaimAware(_Raises(error))()


@pytest.mark.parametrize("told", ["the job, orphaned", "a pack's job, orphaned", "the launcher's process group"])
def test_a_local_job_told_to_terminate_stops_at_once_and_records_it_was_interrupted(tmp_path, told):
    """SIGTERM is how a process is asked to stop (``kill PID``, ``timeout``, a service manager): a local job ends
    within seconds of it, not only on SIGKILL, whether it was orphaned by a SIGKILLed launcher (a pack's job
    passes it on to its runs' processes) or its launcher's whole process group was told; each run records that
    it was interrupted (journal and database), preempted, as after Ctrl-C, so that the next launch resumes it."""
    from tests.study.processes import alive, child_env, parent_of, until
    from tests.study.tiny_grids import training_grid

    runs = 2 if told.startswith("a pack") else 1
    grid = tmp_path / "tiny.yaml"
    grid.write_text(training_grid(f"{{executor: local, max_parallel: 1, device: cpu, runs_per_job: {runs}}}")
                    .replace("train_frames: 1000", "train_frames: 50000").replace("seeds: [1]", f"seeds: {[1, 2][:runs]}"))
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    launcher_proc = subprocess.Popen(study_cmd("launch", str(grid), "--db", url, "--run-root", str(tmp_path / "runs"),
                                               "--no-progress"), cwd=tmp_path, env=child_env(), text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        def training():
            """every run's process wrote its start record"""
            assert launcher_proc.poll() is None, launcher_proc.communicate()[0]
            started = [j for j in (tmp_path / "runs").rglob("journal.jsonl") if '"kind":"start"' in j.read_text()]
            return started if len(started) == runs else None

        journals = until(training, 120)
        run_id = journals[0].parent.name
        job = Store(url).run_states([run_id])[run_id]["pid"]  # the process of the run
        job = parent_of(job) if runs > 1 else job  # the pack's, whose runs' processes are its children
        if told == "the launcher's process group":
            os.killpg(launcher_proc.pid, signal.SIGTERM)
            out = launcher_proc.communicate(timeout=30)[0]
            assert launcher_proc.returncode == 130 and out.rstrip().endswith("aborted"), out
        else:
            os.kill(launcher_proc.pid, signal.SIGKILL)  # the launcher alone: its job trains on
            launcher_proc.wait()
            os.kill(job, signal.SIGTERM)

        def ended():
            """the job ended on SIGTERM"""
            return not alive(job)

        until(ended, 20)
    finally:
        with contextlib.suppress(ProcessLookupError):  # whatever is left of the launch: controller, job, runs
            os.killpg(launcher_proc.pid, signal.SIGKILL)
        launcher_proc.wait()
    for journal in journals:
        assert '"kind":"fail"' in journal.read_text().splitlines()[-1], journal.read_text()[-2000:]
    for _, state in reading.runs(Store(url), "tiny").iterrows():
        assert state["status"] == "preempted" and "SIGTERM" in state["error"], state
