"""PackedJob: k jobs in k real processes, threads split, one failure reported without losing the others."""

from __future__ import annotations

import dataclasses
import os

import pytest

from study.errors import LaunchError
from study.launch.packing import PackedJob, available_cpus, split_threads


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


def test_local_executor_packs_real_runs_into_one_job_with_split_threads(tmp_path):
    """Two real (tiny) runs packed into one local submitit job: both finish, each in its own process,
    each with half the job's threads, and a second launch starts nothing."""
    from study.grid import parse_grid
    from study.launch.launcher import launch
    from study.store import Store, reading
    from tests.study.launch.test_launcher import tiny

    text = tiny(tmp_path, seeds=2, executor="local").read_text().replace(
        "max_parallel: 1, device: cpu}", "max_parallel: 1, device: cpu, runs_per_job: 2, cpus_per_task: 2}")
    grid = parse_grid(text, "tiny.yaml")
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    report = launch(grid, url, run_root=tmp_path / "runs", progress=False)
    assert report.ok and report.done == 2
    store = Store(url)
    runs = reading.runs(store, "tiny")
    assert list(runs.status) == ["done", "done"]
    pids = {state["pid"] for state in store.run_states(list(runs.run_id)).values()}
    assert len(pids) == 2 and os.getpid() not in pids
    assert [r["threads"] for r in runs.runtime] == [1, 1]  # the job's 2 CPUs split between its 2 runs
    assert launch(grid, url, run_root=tmp_path / "runs", progress=False).launched == 0


def test_a_requeued_pack_skips_its_done_runs(tmp_path):
    from study.launch.packing import _already_done, done_runs
    from study.store import Store, reading
    from tests.study.test_results import build_small_db

    url = f"sqlite:///{tmp_path / 'small.db'}"
    build_small_db(url)
    runs = reading.runs(Store(url))
    done, other = runs[runs.status == "done"].run_id.iloc[0], runs[runs.status != "done"].run_id.iloc[0]
    job = dataclasses.make_dataclass("Job", ["run_id", "db_url"])
    assert _already_done(job(done, url)) and not _already_done(job(other, url))
    assert not _already_done(job(done, f"sqlite:///{tmp_path / 'missing' / 'x.db'}"))  # unknown: run it
    assert done_runs(url, [done, other]) == {done}
    assert done_runs(f"sqlite:///{tmp_path / 'missing' / 'x.db'}", [done]) is None


def test_omp_num_threads_caps_the_cpus_a_run_may_use(monkeypatch):
    affinity = len(os.sched_getaffinity(0))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert available_cpus() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", str(affinity + 5))
    assert available_cpus() == affinity
    for unset in ("", "zero", "0"):
        monkeypatch.setenv("OMP_NUM_THREADS", unset)
        assert available_cpus() == affinity


def test_a_pack_of_probe_jobs_probes_its_done_runs(tmp_path):
    """A probe job's run is done by design: a pack of two (``runs_per_job: 2``) probes both, in their own
    processes, never skipping them as a requeued pack of training jobs skips its done runs."""
    from study.grid import parse_grid
    from study.job.simulate import SimulatedProbeJob
    from study.launch.launcher import launch
    from study.store import Store, reading
    from tests.study.tiny_grids import tiny_grid

    probe = "probe:\n  episodes: 1\n  include:\n    - {augmentation: {name: pad_crop, pad: 4}}\n"
    grid = parse_grid(tiny_grid("packed", seeds="[1, 2]") + probe, "packed.yaml")
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    assert launch(grid, url, run_root=tmp_path / "runs", progress=False).done == 2
    store = Store(url)
    states = store.run_states([r.run_id for r in grid.runs])
    jobs = [SimulatedProbeJob(run_id=rid, db_url=url, run_dir=s["run_dir"], augmentations=list(grid.probe.augmentations),
                              episodes=1, direct_db=False, config=store.run_config(rid), database=store.database_id)
            for rid, s in states.items()]
    results = PackedJob(jobs, threads=2)()
    assert [r and r["run_id"] for r in results] == list(states)
    store.sync(tmp_path / "runs")
    assert len(reading.probes(store)) == 4  # clean and pad_crop, one episode each, for both runs
