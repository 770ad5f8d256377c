"""study logs: a run's log (or a cell's) read where the run recorded it, through the real path: the micro grid
registered, each run started through the real recorder (journal only, as on a Slurm node), and the command
landing those journals itself (its sync) before reading runs.log_path."""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import threading
import time

import pytest
from click.testing import CliRunner

from study.cli import cli, register_commands
from study.grid import load_grid
from study.job.recorder import JournaledRecorder
from study.store import Store
from tests.conftest import ROOT, study_cmd

register_commands()


@pytest.fixture
def study(tmp_path):
    """The micro grid at 9 seeds registered (two cells, 18 runs: two ids share a first digit), none started."""
    url = f"sqlite:///{tmp_path / 'study.db'}"
    grid = load_grid(ROOT / "grids" / "micro.yaml", {"seeds": 9})
    store = Store(url, migrate=True)
    store.register(grid)
    database = store.database_id
    store.close()
    # In seed order, as the command lists a cell's runs.
    runs = {cell.label: [r.run_id for r in sorted(grid.runs, key=lambda r: r.config.seed) if r.cell_key == cell.key]
            for cell in grid.cells}

    class Study:
        root = tmp_path / "runs"
        cells = runs

        @staticmethod
        def start(run_id: str, log_path, host: str = socket.gethostname(), device: str = "cpu") -> None:
            """Start ``run_id`` as a job on ``host`` logging to ``log_path`` (what runner.RunJob records)."""
            rec = JournaledRecorder(run_id, tmp_path / "runs" / "micro" / run_id, url, direct=False,
                                    database=database)
            rec.start(host=host, pid=1, device=device, job_id="7", code_version="test",
                      log_path=None if log_path is None else str(log_path))
            rec.close()

        @staticmethod
        def logs(*args: str):
            return CliRunner().invoke(cli, ["logs", *args, "--db", url, "--run-root", str(tmp_path / "runs")])

        argv = staticmethod(lambda *args: study_cmd("logs", *args, "--db", url, "--run-root", str(tmp_path / "runs")))

    return Study


def _notes(result) -> str:
    """What the command said on stderr, less its sync's account of the journals it landed first."""
    return "\n".join(line for line in result.stderr.splitlines() if not line.startswith("synced "))


def _log(path, lines: int, tag: str = "line"):
    path.write_text("".join(f"{tag} {i}\n" for i in range(lines)))
    return path


def test_the_last_n_lines_of_one_run_by_a_unique_prefix(study, tmp_path):
    run = study.cells["augmentation=none"][0]
    study.start(run, _log(tmp_path / "7_0_log.out", 200))
    (tmp_path / "7_0_log.err").write_text("Traceback: boom\n")
    result = study.logs(run[:12], "--lines", "3")
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines() == ["line 197", "line 198", "line 199"]
    assert f"run {run[:8]} (micro, augmentation=none, running, attempt 1" in result.stderr
    default = study.logs(run)
    assert default.stdout.splitlines() == [f"line {i}" for i in range(150, 200)]  # 50 by default
    assert study.logs(run, "--err").stdout == "Traceback: boom\n"


def test_a_long_log_is_read_from_its_end(study, tmp_path):
    run = study.cells["augmentation=none"][0]
    log = tmp_path / "big_log.out"
    with log.open("w") as f:  # 20 MB: more than the command ever reads for a tail
        f.write(("x" * 99 + "\n") * 200_000)
        f.write("last line, unfinished")
    study.start(run, log)
    result = study.logs(run, "-n", "2")
    assert result.exit_code == 0 and result.stdout.splitlines() == ["x" * 99, "last line, unfinished"]


def test_a_cell_prefixes_each_line_with_its_run(study, tmp_path):
    a, b = study.cells["augmentation=pad_crop"][:2]
    study.start(a, _log(tmp_path / "a_log.out", 5, "from a"))
    study.start(b, _log(tmp_path / "b_log.out", 5, "from b"))
    study.start(study.cells["augmentation=none"][0], _log(tmp_path / "other_log.out", 5, "other"))
    result = study.logs("--study", "micro", "--cell", "augmentation=pad_crop", "-n", "2")
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines() == [f"{a[:8]} | from a 3", f"{a[:8]} | from a 4",
                                          f"{b[:8]} | from b 3", f"{b[:8]} | from b 4"]


def test_unknown_ambiguous_and_malformed_selections_are_one_line_errors(study):
    runs = [r for cell in study.cells.values() for r in cell]
    unknown = study.logs("0" * 16)
    assert unknown.exit_code != 0 and len(unknown.output.strip().splitlines()) == 1
    assert "no run id starts with '0000000000000000'" in unknown.output and "and 8 more" in unknown.output
    empty = study.logs("")  # every id starts with the empty prefix: refused as not a run id
    assert empty.exit_code != 0 and "RUN_ID must be" in empty.output
    digit = next(d for d in "0123456789abcdef" if sum(r.startswith(d) for r in runs) > 1)  # 18 ids, 16 digits
    many = study.logs(digit.upper())
    assert many.exit_code != 0 and len(many.output.strip().splitlines()) == 1 and "is ambiguous" in many.output
    assert all(r in many.output for r in runs if r.startswith(digit))
    bad = study.logs("../etc")
    assert bad.exit_code != 0 and "hex digits" in bad.output and "Traceback" not in bad.output
    cell = study.logs("--study", "micro", "--cell", "nope")
    assert cell.exit_code != 0 and len(cell.output.strip().splitlines()) == 1
    assert "no cell 'nope'" in cell.output and "'augmentation=none', 'augmentation=pad_crop'" in cell.output
    other = study.logs("--study", "nope", "--cell", "x")
    assert other.exit_code != 0 and "studies: micro" in other.output
    both = study.logs(runs[0], "--study", "micro", "--cell", "augmentation=none")
    assert both.exit_code != 0 and "not both" in both.output
    neither = study.logs()
    assert neither.exit_code != 0 and "give RUN_ID or --study NAME --cell LABEL" in neither.output


def test_a_log_on_another_host_names_where_it_is(study, tmp_path):
    run = study.cells["augmentation=none"][0]
    study.start(run, "/scratch/job7/7_0_log.out", host="node7")
    result = study.logs(run)
    assert result.exit_code == 1 and result.stdout == ""
    assert _notes(result) == (
        f"run {run[:8]}: its log is /scratch/job7/7_0_log.out on host node7, not reachable from this machine "
        f"(this is host {socket.gethostname()}); on node7: tail -f /scratch/job7/7_0_log.out")
    err = study.logs(run, "--err")
    assert err.exit_code == 1 and "tail -f /scratch/job7/7_0_log.err" in err.stderr


@pytest.mark.parametrize("kind", ["directory", "fifo", "symlink"])
def test_a_log_path_that_is_not_a_regular_file_is_refused(study, tmp_path, kind):
    run = study.cells["augmentation=none"][0]
    path = tmp_path / "weird_log.out"
    {"directory": path.mkdir, "fifo": lambda: os.mkfifo(path),
     "symlink": lambda: path.symlink_to(_log(tmp_path / "secret", 3))}[kind]()
    study.start(run, path)
    result = study.logs(run)  # a fifo would block a plain open(): this returning at all is part of the test
    assert result.exit_code == 1 and result.stdout == ""
    assert _notes(result) == (f"run {run[:8]}: its log path {path} is a {kind}, not a regular file; "
                                     "refusing to read it")


def test_runs_without_a_log_file_say_why(study):
    debug, simulated = study.cells["augmentation=none"][:2]
    study.start(debug, None)
    study.start(simulated, None, device="simulated")
    result = study.logs(debug)
    assert result.exit_code == 1 and _notes(result) == (
        f"run {debug[:8]}: no log file: it ran in-process (debug executor) on host {socket.gethostname()}, so "
        "its output went to the terminal that launched it")
    assert "simulate executor" in study.logs(simulated).stderr
    pending = study.cells["augmentation=pad_crop"][0]
    assert "not started yet (pending)" in study.logs(pending).stderr
    cell = study.logs("--study", "micro", "--cell", "augmentation=none")  # none of its runs has a log to show
    assert cell.exit_code == 1 and len(_notes(cell).splitlines()) == len(study.cells["augmentation=none"])


def _lines(stream) -> queue.Queue:
    out: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [out.put(line) for line in stream], daemon=True).start()
    return out


def _until(lines: queue.Queue, *wanted: str, seconds: float = 15.0) -> list[str]:
    """The lines read until every one of ``wanted`` was (queue.Empty past ``seconds``)."""
    seen, deadline = [], time.monotonic() + seconds
    while not set(wanted) <= set(seen):
        seen.append(lines.get(timeout=max(0.01, deadline - time.monotonic())).rstrip("\n"))
    return seen


def test_follow_prints_lines_appended_later_until_ctrl_c(study, tmp_path, subprocess_env):
    a, b = study.cells["augmentation=pad_crop"][:2]
    log_a, log_b = _log(tmp_path / "a_log.out", 3, "a"), _log(tmp_path / "b_log.out", 3, "b")
    study.start(a, log_a)
    study.start(b, log_b)
    proc = subprocess.Popen(study.argv("--study", "micro", "--cell", "augmentation=pad_crop", "-n", "1", "-f"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=subprocess_env,
                            cwd=tmp_path)
    try:
        out = _lines(proc.stdout)
        assert _until(out, f"{b[:8]} | b 2") == [f"{a[:8]} | a 2", f"{b[:8]} | b 2"]
        with log_b.open("a") as f:
            f.write("b later\nb unfin")
        assert _until(out, f"{b[:8]} | b later")[-1] == f"{b[:8]} | b later"
        with log_a.open("a") as f:
            f.write("a later\n")
        with log_b.open("a") as f:
            f.write("ished\n")
        assert sorted(_until(out, f"{a[:8]} | a later", f"{b[:8]} | b unfinished")) == sorted([
            f"{a[:8]} | a later", f"{b[:8]} | b unfinished"])  # the unfinished line waited for its end
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=10)
    finally:
        proc.kill()
    stderr = proc.stderr.read()
    assert rc == 0 and "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr


def test_following_picks_up_the_new_log_of_a_run_started_again(study, tmp_path):
    """A requeued or retried run logs to its new job's file: --follow re-reads the database for it."""
    from study.commands import logs

    run = study.cells["augmentation=none"][0]
    study.start(run, _log(tmp_path / "1_0_log.out", 2, "first job"))
    store = Store(f"sqlite:///{tmp_path / 'study.db'}")
    store.sync(study.root)
    select = lambda: logs.runs_by_id(store, run)  # noqa: E731
    notes: set[str] = set()
    first = logs.sources_of(select(), False, False, notes)
    reselect = logs._quiet_reselect(store, str(study.root), select, False, False, notes)
    assert reselect(set(first)) == {}  # nothing new
    study.start(run, _log(tmp_path / "2_0_log.out", 2, "second job"))  # attempt 2, in a new job
    new = reselect(set(first))
    assert list(new) == [str(tmp_path / "2_0_log.out")]
    assert new[str(tmp_path / "2_0_log.out")].tail(5, keep_partial=True) == ["second job 0", "second job 1"]
    store.close()
