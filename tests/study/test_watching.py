"""What a researcher sees while a study runs: one real tiny run launched as `study launch GRID KEY=VALUE... >
launch.log 2>&1` (stdout to a file, a real subprocess and its submitit job), read back three ways: the launch
log's stamped lines per run, the run's own log (its speed and ETA), and `study status` while it trains (the
same speed, the same ETA counted down)."""

from __future__ import annotations

import datetime as dt
import re
import subprocess
import time

from click.testing import CliRunner

from study import cli
from study.store import Store
from tests.conftest import study_cmd
from tests.study.tiny_grids import tiny_grid

STAMP = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d"
# An update phase of four episodes (1,000 frames each at action repeat 10) after one seed episode, at the
# smallest batch; evaluations only at frame 0 and at the end, so the ETA's frames are all training.
OVERRIDES = ["train_frames=5000", "agent.seed_frames=1000", "agent.batch_size=8", "eval.every_frames=5000",
             "launcher.max_parallel=1"]


def _time(stamp: str) -> float:
    return dt.datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S").timestamp()


def _seconds(clock: str) -> int:
    h, m, s = (int(x) for x in clock.split(":"))
    return 3600 * h + 60 * m + s


def _status_pace(url: str, launcher: subprocess.Popen) -> tuple[float, str, int]:
    """While the run trains: the first `study status` that shows a speed, as (when, frames/s, ETA seconds)."""
    while launcher.poll() is None:
        result = CliRunner().invoke(cli.cli, ["status", "--db", url])
        found = re.search(r"running\s*│.*│\s*([\d,]+)\s*│\s*(\d+:\d\d:\d\d)\s*│", result.output)
        if found:
            return time.time(), found.group(1), _seconds(found.group(2))
        time.sleep(1.0)
    raise AssertionError("the run ended before `study status` showed its speed")


def test_a_launch_to_a_file_says_each_run_and_its_eta_holds_and_agrees_with_status(tmp_path, subprocess_env):
    cli._register()
    (tmp_path / "watch.yaml").write_text(tiny_grid("watch", launcher="{executor: local, device: cpu}"))
    url = subprocess_env["AUGSTUDY_DB"]
    with open(tmp_path / "launch.log", "w") as log:
        launcher = subprocess.Popen(study_cmd("launch", "watch.yaml", *OVERRIDES, "--run-root", "runs"),
                                    cwd=tmp_path, env=subprocess_env, stdout=log, stderr=subprocess.STDOUT)
        seen_at, status_fps, status_eta = _status_pace(url, launcher)
        assert launcher.wait(timeout=300) == 0, (tmp_path / "launch.log").read_text()
    said = (tmp_path / "launch.log").read_text()
    store = Store(url)
    (run,) = store.runs_frame("watch").itertuples()
    assert run.status == "done" and run.train_frames == 5000, said  # the overrides reached the run
    rid = run.run_id

    # The launch log: a stamped line per run started, evaluated and finished, then the summary.
    assert re.search(rf"^{STAMP} started run {rid} \(1 running, 0/1 done\)$", said, re.M), said
    assert re.search(rf"^{STAMP} run {rid} evaluated at frame 5,000/5,000: return [\d.]+ \(1 episode\)$", said,
                     re.M), said
    finished = re.search(rf"^({STAMP}) finished run {rid}: done \(1/1 done\)$", said, re.M)
    assert finished, said
    assert re.search(rf"^{STAMP} watch: 1/1 runs done, 0 running, 0 failed, 0 to start · elapsed ", said, re.M)

    # The run's own log: stamped progress lines; no speed in the seed frames; then the update phase's.
    (run_log,) = (tmp_path / "runs" / "watch" / rid / "submitit").glob("*_log.out")
    lines = re.findall(rf"^({STAMP}) augstudy: run {rid} frame ([\d,]+)/5,000 .*?(?:· ([\d,]+) frames/s · ETA "
                       r"(\d+:\d\d:\d\d))?$", run_log.read_text(), re.M)
    assert lines, run_log.read_text()
    paced = [(stamp, fps, eta) for stamp, frame, fps, eta in lines if fps]
    assert all(not fps for _, frame, fps, _ in lines if int(frame.replace(",", "")) <= 1000), lines
    assert paced, lines
    first_stamp, _, first_eta = paced[0]
    remaining = _time(finished.group(1)) - _time(first_stamp)
    assert abs(_seconds(first_eta) - remaining) <= 0.5 * remaining, (first_eta, remaining, lines)

    # `study status`, read while the run trained, showed a speed the log printed and its ETA counted down.
    printed = {fps: (_time(stamp), _seconds(eta)) for stamp, fps, eta in paced if _time(stamp) <= seen_at + 1}
    assert status_fps in printed, (status_fps, paced)
    at, eta = printed[status_fps]
    assert abs(status_eta - max(0.0, eta - (seen_at - at))) <= 2.5, (status_eta, eta, seen_at - at)
