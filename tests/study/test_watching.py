"""What a researcher sees while a study runs: one real tiny run launched as `study launch GRID KEY=VALUE... >
launch.log 2>&1` (stdout to a file, a real subprocess and its submitit job), read back three ways: the launch
log's stamped lines per run, the run's own log (its speed and ETA), and `study status` while it trains (the
same speed, the same ETA counted down)."""

from __future__ import annotations

import datetime as dt
import io
import re
import subprocess
import time

from click.testing import CliRunner
from rich.console import Console

from study import cli
from study.commands import doctor
from study.launch.launch_lines import LaunchLines
from study.store import Store, reading
from tests.conftest import one_line_error, study_cmd, study_main
from tests.study.tiny_grids import tiny_grid

STAMP = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d"
# An update phase of three episodes (1,000 frames each at action repeat 10) after one seed episode, at the
# smallest batch; evaluations only at frame 0 and at the end, so the ETA's frames are all training.
OVERRIDES = ["train_frames=4000", "agent.seed_frames=1000", "agent.batch_size=8", "eval.every_frames=4000",
             "launcher.max_parallel=1", "launcher.cpus_per_task=1"]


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
        time.sleep(2.0)
    raise AssertionError("the run ended before `study status` showed its speed")


def test_a_launch_to_a_file_says_each_run_and_its_eta_holds_and_agrees_with_status(tmp_path, subprocess_env):
    cli.register_commands()
    (tmp_path / "watch.yaml").write_text(tiny_grid("watch", launcher="{executor: local, device: cpu}"))
    url = subprocess_env["AUGSTUDY_DB"]
    with open(tmp_path / "launch.log", "w") as log:
        launcher = subprocess.Popen(study_cmd("launch", "watch.yaml", *OVERRIDES, "--run-root", "runs"),
                                    cwd=tmp_path, env=subprocess_env, stdout=log, stderr=subprocess.STDOUT)
        seen_at, status_fps, status_eta = _status_pace(url, launcher)
        assert launcher.wait(timeout=300) == 0, (tmp_path / "launch.log").read_text()
    said = (tmp_path / "launch.log").read_text()
    store = Store(url)
    (run,) = reading.runs(store, "watch").itertuples()
    assert run.status == "done" and run.train_frames == 4000, said  # the overrides reached the run
    rid = run.run_id

    # The launch log: a stamped line per run started, evaluated and finished, then the summary.
    assert re.search(rf"^{STAMP} started run {rid} \(1 running, 0/1 done\)$", said, re.M), said
    assert re.search(rf"^{STAMP} run {rid} evaluated at frame 4,000/4,000: return [\d.]+ \(1 episode\)$", said,
                     re.M), said
    finished = re.search(rf"^({STAMP}) finished run {rid}: done \(1/1 done\)$", said, re.M)
    assert finished, said
    assert re.search(rf"^{STAMP} watch: 1/1 runs done, 0 running, 0 failed, 0 to start · elapsed ", said, re.M)

    # The run's own log: stamped progress lines; no speed in the seed frames; then the update phase's.
    (run_log,) = (tmp_path / "runs" / "watch" / rid / "submitit").glob("*_log.out")
    lines = re.findall(rf"^({STAMP}) augstudy: run {rid} frame ([\d,]+)/4,000 .*?(?:· ([\d,]+) frames/s · ETA "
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

    # All done: `study status` still names the run (by the prefix `study logs` takes), and following its log
    # prints it and stops by itself.
    listed = CliRunner().invoke(cli.cli, ["status", "--db", url]).output
    assert "runs, all done" in listed and rid[:8] in listed and rid not in listed, listed
    started = time.monotonic()
    followed = subprocess.run(study_cmd("logs", rid[:8], "--follow", "--db", url), cwd=tmp_path, env=subprocess_env,
                              capture_output=True, text=True, timeout=60)
    assert followed.returncode == 0 and "every followed run has ended" in followed.stderr, followed.stderr
    assert "frame 4,000/4,000 (100.0%) evaluation return" in followed.stdout and time.monotonic() - started < 30


LONG = """
study: labels
tasks: [cartpole_balance]
seeds: [1, 2]
train_frames: 1000
eval: {every_frames: 500, episodes: 1}
env: {image_size: 32, action_repeat: 10}
agent: {seed_frames: 990}
axes:
  augmentation:
    - {name: pad_crop, pad: 6}
    - none
launcher: {executor: simulate}
"""


def test_status_off_a_terminal_keeps_every_label_whole_and_says_why_sync_skipped(monkeypatch, capsys, tmp_path):
    (tmp_path / "labels.yaml").write_text(LONG)
    url = f"sqlite:///{tmp_path / 's.db'}"
    monkeypatch.chdir(tmp_path)
    code, said = study_main(monkeypatch, capsys, "launch", "labels.yaml", "--db", url)
    assert code == 0, said
    # Off a terminal the launch says each run, stamped, and the summary (simulated runs: in-process, quick).
    assert len(re.findall(rf"^{STAMP} started run [0-9a-f]{{16}} \(1 running", said, re.M)) == 4, said
    assert len(re.findall(rf"^{STAMP} finished run [0-9a-f]{{16}}: done", said, re.M)) == 4, said
    assert re.search(rf"^{STAMP} labels: 4/4 runs done, 0 running, 0 failed, 0 to start", said, re.M), said
    code, out = study_main(monkeypatch, capsys, "status", "--db", url)
    assert code == 0 and "augmentation=pad_crop(pad=6)" in out and "…" not in out, out
    ids = reading.runs(Store(url), "labels").run_id
    assert all(rid[:8] in out for rid in ids), out
    code, out = study_main(monkeypatch, capsys, "sync", "--db", url)
    assert "4 journals (4 skipped: 4 unchanged since the last sync)" in out, out


def test_status_of_an_unknown_study_is_one_line_naming_the_studies(monkeypatch, capsys, tmp_path):
    url = f"sqlite:///{tmp_path / 'u.db'}"
    store = Store(url, migrate=True)
    store.register_rows({"name": "micro", "grid_path": "", "grid_text": "", "grid_hash": ""}, [], [])
    code, out = study_main(monkeypatch, capsys, "status", "--db", url, "--study", "mikro")
    one_line_error(code, out, "no study 'mikro'", "studies: micro")


def test_the_summary_line_comes_every_few_minutes_with_the_bars_facts():
    out = io.StringIO()
    now = [1000.0]
    lines = LaunchLines(Console(file=out, width=200), "micro", total=4, already_done=1, queued=3,
                        clock=lambda: now[0], every=300)
    lines.started(["a" * 16])
    now[0] += 299
    lines.poll()
    assert "runs done" not in out.getvalue()
    now[0] += 1
    lines.poll()
    lines.ended("a" * 16, "failed")
    said = out.getvalue().splitlines()
    assert said[0].endswith(f"started run {'a' * 16} (1 running, 1/4 done)")
    assert said[1].endswith("micro: 1/4 runs done, 1 running, 0 failed, 2 to start · elapsed 0:05:00")
    assert said[2].endswith(f"finished run {'a' * 16}: failed (1/4 done)")
    assert all(re.match(STAMP, line) for line in said)


def test_doctor_checks_the_c_compiler_of_the_augmentation_kernels(monkeypatch, tmp_path):
    from agent.augment import native

    assert doctor.check_native()[0] == doctor.OK  # this machine has one (cc)
    monkeypatch.setenv("PATH", str(tmp_path))  # none on the PATH, and the kernels not loaded yet
    monkeypatch.setitem(native._state, "loaded", False)
    monkeypatch.setitem(native._state, "lib", None)
    status, detail, advice = doctor.check_native()
    assert status == doctor.WARN and "no C compiler found" in detail and "install a C compiler" in advice
