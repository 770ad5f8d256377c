"""A claim is held or the job stops: a run trains in one process at a time, whatever becomes of the launcher
that claimed it or of the job's own lease. Real processes under a 10-second lease (``AUGSTUDY_LEASE_SECONDS``):
a local launch whose launcher alone is SIGKILLed (its submitit controller and job live on, reparented), a
second launch at once, then the job SIGSTOPped past its lease while a third launch takes the run, and
SIGCONTed beside the job that resumed it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest

from agent.checkpoint import Checkpoint
from study.grid import load_grid
from study.store import Store, reading
from tests.conftest import study_cmd
from tests.study.processes import alive, child_env, until

# action repeat 10: a 1000-frame episode is 100 agent steps; a checkpoint follows each evaluation. The budget
# leaves the job training for a while after its first checkpoint: a second launch starts and looks meanwhile.
GRID = """\
study: claims
tasks: [cartpole_balance]
seeds: [7]
train_frames: 5000
eval: {every_frames: 1000, episodes: 1}
augmentation: {name: pad_crop, pad: 4}
env: {action_repeat: 10, image_size: 32}
agent: {seed_frames: 500, num_expl_steps: 20, batch_size: 8, hidden_dim: 32, feature_dim: 16, replay_capacity: 300}
launcher: {executor: local, max_parallel: 1, device: cpu}
"""
LEASE = 10  # seconds: heartbeats every 2 s


def _env() -> dict:
    return child_env(AUGSTUDY_LEASE_SECONDS=str(LEASE))




def _records(journal: Path) -> list[dict]:
    return [json.loads(line) for line in journal.read_text().splitlines() if line.endswith("}")]


@pytest.mark.slow
def test_a_run_trains_once_whatever_becomes_of_its_launcher_or_its_lease(tmp_path):
    grid = tmp_path / "claims.yaml"
    grid.write_text(GRID)
    run_id = load_grid(grid).runs[0].run_id
    db, run_root = f"sqlite:///{tmp_path / 'claims.db'}", tmp_path / "runs"
    cmd = study_cmd("launch", str(grid), "--db", db, "--run-root", str(run_root), "--no-progress")
    journal = run_root / "claims" / run_id / "journal.jsonl"
    first = subprocess.Popen(cmd, cwd=tmp_path, env=_env(), start_new_session=True, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    others: list[subprocess.Popen] = []
    job = None
    try:
        ckpt = Checkpoint(run_root / "claims" / run_id / "checkpoint")

        def checkpointed():
            """a checkpoint of the running run at frame 1000"""
            assert first.poll() is None, first.communicate()[0]
            try:
                info = ckpt.info()
            except (OSError, RuntimeError, EOFError):  # being replaced right now
                return None
            return info is not None and info["frame"] >= 1000

        until(checkpointed, 240)
        job = Store(db).run_states([run_id])[run_id]["pid"]
        os.kill(first.pid, signal.SIGKILL)  # the launcher alone: its controller and job train on
        first.wait()

        # 1. a launch at once finds the run held by its live job, though its launcher is dead
        again = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=120)
        assert again.returncode == 0, again.stdout + again.stderr
        assert "1 running elsewhere, 0 to launch" in again.stderr, again.stderr
        assert alive(job) and Store(db).run_states([run_id])[run_id]["status"] == "running"

        # 2. the job frozen past its lease: a third launch takes the run and resumes it from its checkpoint
        os.kill(job, signal.SIGSTOP)
        until(lambda: Store(db).run_states([run_id])[run_id]["leased"] is None, LEASE + 10)
        others.append(subprocess.Popen(cmd, cwd=tmp_path, env=_env(), start_new_session=True,
                                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))

        def resumed():
            """the third launch's job resumed the run"""
            assert others[0].poll() is None, others[0].communicate()[0]
            return any(r["kind"] == "resume" for r in _records(journal))

        until(resumed, 120)
        os.kill(job, signal.SIGCONT)  # the frozen job wakes beside the one that took its run
        out = others[0].communicate(timeout=300)[0]
        assert others[0].returncode == 0, out
        until(lambda: not alive(job), 60)
    finally:
        if job is not None and alive(job):
            os.kill(job, signal.SIGCONT)
            os.kill(job, signal.SIGKILL)
        for p in [first, *others]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()

    records = _records(journal)
    kinds = [r["kind"] for r in records]
    assert kinds.count("start") == 1 and kinds.count("resume") == 1 and kinds.count("finish") == 1, kinds
    assert "fail" not in kinds, kinds  # the job that lost its claim wrote nothing more, not even its end
    after = kinds.index("resume")
    claims = {r.get("claim") for r in records[after:]}
    assert claims == {records[after]["claim"]}, claims  # every record after the resume is the new job's
    store = Store(db)
    run = reading.runs(store, "claims").iloc[0]
    assert run.status == "done" and run.attempt == 1, run
    assert reading.episodes(store, "claims").frame.tolist() == [0, 1000, 2000, 3000, 4000, 5000]
    logs = "".join(p.read_text(errors="replace") for p in run_root.rglob("*_log.*"))
    assert "lost its claim" in logs, logs[-3000:]
    synced = subprocess.run(study_cmd("sync", "--db", db, "--run-root", str(run_root)), env=_env(),
                            capture_output=True, text=True, timeout=120)
    assert synced.returncode == 0, synced.stdout + synced.stderr


def test_records_written_under_a_claim_the_attempt_went_on_without_are_refused(tmp_path):
    """The ingest side of the rule, on any journal: a resume under claim B takes the attempt over, and what a
    job under claim A wrote after it (a frozen job woken between its check and its write) is refused, with
    its place; the attempt's results are B's. A direct write under A is refused alike, by the run's claim."""
    from study.grid import parse_grid
    from study.journal import records

    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    run_id = parse_grid(GRID, "claims.yaml").runs[0].run_id
    store.register(parse_grid(GRID, "claims.yaml"))
    where = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", run_dir=None, log_path=None)

    def under(claim, rec):
        return {**rec, "claim": claim}

    lines = [under("A", records.start(run_id, 1, **where, database=store.database_id)),
             under("A", records.evaluation(run_id, 1, 0, [1.0], [100])),
             under("A", records.checkpoint(run_id, 1, 0, 0, "ckpt")),
             under("B", records.resume(run_id, 1, frame=0, step=0, **where, database=store.database_id)),
             under("A", records.evaluation(run_id, 1, 1000, [5.0], [100])),  # the job that lost its claim
             under("B", records.evaluation(run_id, 1, 1000, [2.0], [100])),
             under("B", records.finish(run_id, 1, frames=1000, wall_seconds=1.0))]
    folder = tmp_path / "runs" / "claims" / run_id
    folder.mkdir(parents=True)
    (folder / "journal.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    counts = store.sync(tmp_path / "runs")
    assert counts.set_aside == [] and len(counts.stale) == 1, counts
    assert str(folder / "journal.jsonl") in counts.stale[0] and "(byte " in counts.stale[0]
    assert "claim A" in counts.stale[0] and "claim B" in counts.stale[0]
    episodes = reading.episodes(store, "claims")
    assert episodes["return"].tolist() == [1.0, 2.0]
    assert reading.runs(store, "claims").status.tolist() == ["done"]
    late = store.ingest([("direct", under("A", records.metrics(run_id, 1, 1000, {"fps": 1.0})))])
    assert len(late.stale) == 1 and late.inserted == 0
