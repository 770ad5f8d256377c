"""Misuse a careful, hostile user tried, each through the real command line: a one-line error
naming the file and what is allowed, no traceback, nothing written; paths and names from files never lead
outside the run root or the report folder."""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

import pytest

import study.launch.launcher  # noqa: F401  (submitit binds its log handlers at import)
from study import cli
from study.grid import parse_grid
from study.journal import records
from study.launch.launcher import retry
from study.store import Store, reading
from tests.conftest import ROOT, one_line_error, study_main
from tests.study.attempts import begin
from tests.study.test_results import build_small_db

DRQV2_CSV = ROOT.parent / "shared" / "reference" / "drqv2-curves" / "dmc_cartpole_balance.csv"


def export_of(tmp_path: Path, edit=None) -> Path:
    """A real export of a small study, each line passed through ``edit(obj) -> obj`` first."""
    url = build_small_db(tmp_path / "source.db")
    out = tmp_path / "study.jsonl"
    cli.register_commands()
    from study.store.exchange import export_study

    export_study(Store(url), "small", out)
    if edit:
        lines = [json.loads(line) for line in out.read_text().splitlines()]
        out.write_text("".join(json.dumps(edit(obj)) + "\n" for obj in lines))
    return out


@pytest.mark.parametrize("name", ["../../../x", "a/b", ".hidden", "x" * 101, "caf\u00e9", ""])
def test_import_under_a_bad_study_name_is_refused(tmp_path, monkeypatch, capsys, name):
    db = tmp_path / "db.sqlite"
    code, out = study_main(monkeypatch, capsys, "import", "drqv2-curves", str(DRQV2_CSV), "--study", name,
                           "--db", f"sqlite:///{db}")
    one_line_error(code, out, "--study", "a study name is 1 to 100 ASCII letters")
    assert not db.exists()


def test_load_of_an_export_naming_another_folder_is_refused(tmp_path, monkeypatch, capsys):
    def rename(obj):
        if obj.get("format"):
            obj["study"]["name"] = "../../evil"
        return obj

    exported, db = export_of(tmp_path, rename), tmp_path / "target.db"
    code, out = study_main(monkeypatch, capsys, "db", "load", str(exported), "--db", f"sqlite:///{db}")
    one_line_error(code, out, f"{exported}:1: study.name", "'../../evil'")
    assert not db.exists()


def test_load_of_a_run_id_that_is_a_path_is_refused(tmp_path, monkeypatch, capsys):
    def traverse(obj):
        return {**obj, "run_id": "../../../etc/x"} if obj.get("type") == "run" else obj

    exported, db = export_of(tmp_path, traverse), tmp_path / "target.db"
    code, out = study_main(monkeypatch, capsys, "db", "load", str(exported), "--db", f"sqlite:///{db}")
    one_line_error(code, out, f"{exported}:", "run_id: a run id is 16 lowercase hex digits")
    assert not db.exists()


def test_load_of_a_run_whose_config_was_edited_is_refused(tmp_path, monkeypatch, capsys):
    def tamper(obj):
        if obj.get("type") == "run" and obj["seed"] == 0:
            obj["config"]["agent"]["lr"] = 0.5  # trained as the run's id says it would not be
        return obj

    exported, db = export_of(tmp_path, tamper), tmp_path / "target.db"
    code, out = study_main(monkeypatch, capsys, "db", "load", str(exported), "--db", f"sqlite:///{db}")
    one_line_error(code, out, f"{exported}:", "its configuration is run", "a run id names one configuration")
    assert not db.exists()


def test_a_truncated_gzip_export_is_one_line(tmp_path, monkeypatch, capsys):
    exported = export_of(tmp_path)
    packed = tmp_path / "study.jsonl.gz"
    packed.write_bytes(gzip.compress(exported.read_bytes())[:-40])
    code, out = study_main(monkeypatch, capsys, "db", "load", str(packed), "--db", f"sqlite:///{tmp_path / 't.db'}")
    one_line_error(code, out, f"{packed}: cannot read the export")


TINY = """
study: tiny
tasks: [cartpole_balance]
seeds: 1
train_frames: 200
eval: {every_frames: 200, episodes: 1}
env: {image_size: 32, action_repeat: 10}
agent: {seed_frames: 100}
augmentation: none
"""


def test_retry_never_follows_a_recorded_directory_outside_the_run_root(tmp_path):
    url, root = f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path / "runs"
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "checkpoint").mkdir(parents=True)
    victim = elsewhere / "checkpoint" / "checkpoint.pt"
    victim.write_bytes(b"someone else's file")
    store = Store(url, migrate=True)
    grid = parse_grid(TINY, "tiny.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    # as an imported export or an edited row would say: the run's directory is some other folder
    attempt = begin(store, rid, host="h", code_version="v", run_dir=str(elsewhere))
    store.ingest([("test", records.fail(rid, attempt, error="boom"))])
    from io import StringIO

    from rich.console import Console

    console = Console(file=StringIO(), width=300)
    report = retry(url, overrides={"executor": "debug", "device": "cpu"}, console=console,
                   progress=False, run_root=root)
    assert report.ok and report.done == 1
    said = console.file.getvalue()
    assert f"its recorded directory {elsewhere} is outside the run root" in said, said
    assert victim.read_bytes() == b"someone else's file" and sorted(p.name for p in elsewhere.rglob("*")) == [
        "checkpoint", "checkpoint.pt"]
    run_dir = Path(Store(url).run_states([rid])[rid]["run_dir"])
    assert run_dir == root.resolve() / "tiny" / rid and (run_dir / "journal.jsonl").exists()


def test_reports_of_every_study_go_to_folders_of_their_own_and_never_outside(tmp_path, monkeypatch, capsys):
    import sqlite3

    url = build_small_db(tmp_path / "r.db")
    store = Store(url)
    store.register(parse_grid(TINY.replace("study: tiny", "study: other"), "other.yaml"))
    con = sqlite3.connect(tmp_path / "r.db")  # a row written by something else: its name is a path
    con.execute("UPDATE studies SET name = '../escaped' WHERE name = 'other'")
    con.commit()
    con.close()
    out = tmp_path / "reports"
    code, said = study_main(monkeypatch, capsys, "report", "study", "--db", url, "--out", str(out), "--reps", "100",
                            "--run-root", str(tmp_path / "runs"))
    assert code == 0 and "Traceback" not in said, said
    assert "warning: study '../escaped'" in said and "not reported: a study name is" in said
    assert sorted(p.name for p in out.iterdir()) == ["small"]
    assert (out / "small" / "final_returns.md").exists() and not (tmp_path / "escaped").exists()


def test_a_sync_racing_a_live_resumed_run_deletes_nothing_it_did_not_read(tmp_path):
    """A resumed run writes its ``resume`` straight to the database; a sync that read the
    journal just before the run's next evaluation applied that resume again and deleted the evaluation."""
    from study import journal
    from study.job.recorder import JournaledRecorder

    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    store = Store(url, migrate=True)
    grid = parse_grid(TINY, "tiny.yaml")
    store.register(grid)
    rid, run_dir = grid.runs[0].run_id, tmp_path / "runs" / "tiny" / grid.runs[0].run_id
    where = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)
    first = JournaledRecorder(rid, run_dir, url)
    attempt = first.start(**where)
    for frame in (0, 50, 100):  # within the budget of 200 frames
        first.evaluation(frame, [float(frame)], [100])
    first.close()  # the process dies after its checkpoint at frame 50
    live = JournaledRecorder(rid, run_dir, url)
    live.resume(attempt, frame=50, step=5, **where)
    live.evaluation(100, [100.0], [100])
    read, _ = journal.read(journal.journal_path(run_dir))  # a `study sync` reads the journal here ...
    live.evaluation(150, [150.0], [100])  # ... the live run writes its next evaluation ...
    store.ingest(read)  # ... and the sync applies what it read
    live.finish(frames=150, wall_seconds=1.0)
    live.close()
    assert reading.episodes(store, "tiny").frame.tolist() == [0, 50, 100, 150]
    assert store.sync(tmp_path / "runs").inserted == 0  # and it is all there: nothing left to land
    assert reading.episodes(store, "tiny")["return"].tolist() == [0.0, 50.0, 100.0, 150.0]


@pytest.mark.parametrize("url, fragment", [
    ("garbage", "no results database at sqlite:///"),  # a path: of a file that is not there
    ("mysql://u@localhost/x", "no driver"),
    ("postgresql+nosuchdriver://u@localhost/x", "no driver"),
])
def test_an_unusable_database_url_is_one_line(tmp_path, monkeypatch, capsys, url, fragment):
    monkeypatch.chdir(tmp_path)
    code, out = study_main(monkeypatch, capsys, "status", "--db", url)
    one_line_error(code, out, fragment)
    assert list(tmp_path.iterdir()) == []


def test_a_text_file_named_db_is_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "notes.db").write_text("not a database\n" * 100)
    code, out = study_main(monkeypatch, capsys, "status", "--db", f"sqlite:///{tmp_path / 'notes.db'}")
    one_line_error(code, out, "notes.db", "not a database")
    assert (tmp_path / "notes.db").read_text() == "not a database\n" * 100


def test_report_into_an_unwritable_place_is_one_line(tmp_path, monkeypatch, capsys):
    url = build_small_db(tmp_path / "r.db")
    (tmp_path / "file").write_text("a file, not a folder")
    code, out = study_main(monkeypatch, capsys, "report", "study", "small", "--db", url, "--out",
                           str(tmp_path / "file" / "reports"), "--reps", "100", "--run-root", str(tmp_path / "runs"))
    one_line_error(code, out, str(tmp_path / "file"))


def test_a_grid_that_is_not_utf8_is_one_line(tmp_path, monkeypatch, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(TINY.replace("study: tiny", "study: tiny # caf\u00e9").encode("latin-1"))
    code, out = study_main(monkeypatch, capsys, "launch", str(path), "--dry-run")
    one_line_error(code, out, str(path), "not UTF-8")


def _two_runs_with_journals(tmp_path: Path) -> tuple[str, Path, list[str]]:
    """Two finished tiny runs whose results are in their journals only (as on a journal-only cluster)."""
    from study.job.recorder import JournaledRecorder

    url, root = f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path / "runs"
    store = Store(url, migrate=True)
    grid = parse_grid(TINY.replace("seeds: 1", "seeds: 2"), "tiny.yaml")
    store.register(grid)
    ids = [r.run_id for r in grid.runs]
    for rid in ids:
        rec = JournaledRecorder(rid, root / "tiny" / rid, url, direct=False)
        rec.start(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)
        rec.evaluation(0, [1.0], [100])
        rec.finish(frames=200, wall_seconds=1.0)
        rec.close()
    store.close()
    return url, root, ids


def test_one_malformed_journal_is_set_aside_and_the_others_land(tmp_path, monkeypatch, capsys):
    url, root, (good, bad) = _two_runs_with_journals(tmp_path)
    bad_journal = root / "tiny" / bad / "journal.jsonl"
    with open(bad_journal, "ab") as f:
        f.write(b'{"run_id": "' + bad.encode() + b'", "torn and not json\n')
    first = sorted([good, bad])[0]  # the bad one may sort first: the others land all the same
    code, out = study_main(monkeypatch, capsys, "sync", "--db", url, "--run-root", str(root))
    assert code == 1 and "Traceback" not in out, out
    assert f"set aside: {bad_journal} (byte " in out and "malformed journal line" in out, out
    runs = reading.runs(Store(url), "tiny").set_index("run_id")
    assert runs.loc[good, "status"] == "done", (first, out)
    # status and report go on, with the warning
    code, out = study_main(monkeypatch, capsys, "status", "--db", url, "--run-root", str(root))
    assert code == 0 and f"set aside: {bad_journal}" in out, out


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "other-file"])
def test_a_journal_that_is_not_a_regular_file_under_the_run_root_is_not_read(tmp_path, monkeypatch, capsys, kind):
    import os

    url, root, (good, other) = _two_runs_with_journals(tmp_path)
    strange = root / "tiny" / "strange"
    strange.mkdir()
    target = strange / "journal.jsonl"
    secret = tmp_path / "secret.txt"
    secret.write_text('{"run_id": "SECRET-FIRST-LINE"}\n')
    if kind == "fifo":
        os.mkfifo(target)
    else:
        target.symlink_to("/dev/zero" if kind == "dev-zero" else secret)
    code, out = study_main(monkeypatch, capsys, "sync", "--db", url, "--run-root", str(root))
    assert "Traceback" not in out and "SECRET" not in out, out
    assert f"set aside: {target}: not a regular file inside the run root" in out, out
    assert set(reading.runs(Store(url), "tiny").status) == {"done"}


def _append(journal_path: Path, **record) -> int:
    """Append one record to a run's journal as a person editing it would; returns its byte offset."""
    offset = journal_path.stat().st_size
    with open(journal_path, "a") as f:
        f.write(json.dumps(record) + "\n")
    return offset


@pytest.mark.parametrize(("record", "fragment"), [
    ({"attempt": 1, "kind": "eval", "key": "0", "value": {"returns": ["9"], "lengths": [100]}},
     "returns must be a list of 1 to 10,000 values, each a number"),
    ({"attempt": 1, "kind": "eval", "key": "400", "value": {"returns": [9.0], "lengths": [100]}},
     "at frame 400, past the run's budget of 200 frames"),
    ({"attempt": 99, "kind": "eval", "key": "0", "value": {"returns": [9.0], "lengths": [100]}},
     "eval of attempt 99 of run"),
    ({"attempt": 1, "kind": "metrics", "key": "100", "value": {"critic_loss": "x"}}, "critic_loss must be a number"),
])
def test_a_journal_record_that_breaks_its_schema_is_set_aside_with_its_offset(tmp_path, monkeypatch, capsys,
                                                                              record, fragment):
    url, root, (first, _) = _two_runs_with_journals(tmp_path)
    assert study_main(monkeypatch, capsys, "sync", "--db", url, "--run-root", str(root))[0] == 0
    before = _evaluations(url)
    path = root / "tiny" / first / "journal.jsonl"
    offset = _append(path, run_id=first, **record)
    code, out = study_main(monkeypatch, capsys, "sync", "--db", url, "--run-root", str(root))
    assert code == 1 and "Traceback" not in out, out
    assert f"set aside: {path} (byte {offset}): " in out and fragment in out, out
    assert reading.runs(Store(url), "tiny").set_index("run_id").loc[first, "status"] == "done"
    assert _evaluations(url) == before  # nothing of it landed




def _evaluations(url: str) -> list[tuple]:
    import sqlite3

    with sqlite3.connect(url.removeprefix("sqlite:///")) as db:
        return db.execute("SELECT run_id, attempt, frame, episode, return FROM eval_episodes ORDER BY 1, 2, 3, 4"
                          ).fetchall()


def test_an_export_of_a_newer_schema_is_refused(tmp_path, monkeypatch, capsys):
    exported, db = export_of(tmp_path, lambda o: {**o, "schema_version": 99} if o.get("format") else o), \
        tmp_path / "target.db"
    code, out = study_main(monkeypatch, capsys, "db", "load", str(exported), "--db", f"sqlite:///{db}")
    one_line_error(code, out, f"{exported}: exported from a database of schema 99", "upgrade augstudy")
    assert not db.exists()


def test_an_export_record_of_the_wrong_type_is_refused_before_any_database(tmp_path, monkeypatch, capsys):
    def stringly(obj):
        if obj.get("type") == "record" and obj["kind"] == "eval":
            obj["value"]["returns"] = [str(r) for r in obj["value"]["returns"]]
        return obj

    exported, db = export_of(tmp_path, stringly), tmp_path / "target.db"
    code, out = study_main(monkeypatch, capsys, "db", "load", str(exported), "--db", f"sqlite:///{db}")
    one_line_error(code, out, f"{exported}:", "returns must be a list")
    assert not db.exists()


def test_a_refused_load_leaves_nothing_of_the_study(tmp_path, monkeypatch, capsys):
    """db load registers and ingests in one transaction: a record refused at the end (a result of an attempt
    that never started) leaves no study, cell or run behind."""
    seen = []

    def orphan_last_run(obj):
        if obj.get("type") == "record" and obj["kind"] == "eval":
            seen.append(obj)
        return obj

    exported = export_of(tmp_path, orphan_last_run)
    lines = exported.read_text().splitlines()
    last = json.loads(lines[-1])
    orphan = {**seen[-1], "attempt": 99}
    lines.append(json.dumps(orphan))
    exported.write_text("\n".join(lines) + "\n")
    url = f"sqlite:///{tmp_path / 'target.db'}"
    Store(url, migrate=True).close()
    code, out = study_main(monkeypatch, capsys, "db", "load", str(exported), "--db", url)
    one_line_error(code, out, f"{exported}:{len(lines)}", "of attempt 99 of run")
    import sqlite3

    with sqlite3.connect(url.removeprefix("sqlite:///")) as db:
        assert [db.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0]
                for t in ("studies", "cells", "runs", "study_runs", "eval_episodes")] == [0, 0, 0, 0, 0], last


def test_journals_of_another_database_are_left_alone(tmp_path, monkeypatch, capsys):
    """One grid launched against two databases with one run root: the run ids are the same (a run is its
    config), the runs are not. Each journal carries its database's id; the second database neither lands the
    first's journals nor lets its own runs append to them, and report and status go on."""
    grid = tmp_path / "tiny.yaml"
    grid.write_text(TINY)
    root, first, second = tmp_path / "runs", f"sqlite:///{tmp_path / 'a.db'}", f"sqlite:///{tmp_path / 'b.db'}"
    code, out = study_main(monkeypatch, capsys, "launch", str(grid), "--db", first, "--run-root", str(root),
                           "--executor", "simulate", "--no-progress")
    assert code == 0, out
    journals = sorted(root.rglob("journal.jsonl"))
    assert journals and all(f'"database":"{Store(first).database_id}"' in p.read_text() for p in journals)
    Store(second, migrate=True).register(parse_grid(TINY, str(grid)))
    code, out = study_main(monkeypatch, capsys, "sync", "--db", second, "--run-root", str(root))
    assert code == 0 and "Traceback" not in out, out
    assert f"left alone: {journals[0]}: written for the results database {Store(first).database_id}" in out, out
    assert set(reading.runs(Store(second), "tiny").status) == {"pending"}  # nothing of the other database landed
    code, out = study_main(monkeypatch, capsys, "status", "--db", second, "--run-root", str(root))
    assert code == 0 and "belong to another results database; left alone" in out, out
    # a run of the second database does not write into the first's run folder
    code, out = study_main(monkeypatch, capsys, "launch", str(grid), "--db", second, "--run-root", str(root),
                           "--executor", "simulate", "--no-progress")
    assert code == 1 and "a run folder belongs to one database: give this database its own --run-root" in out, out
    assert "Traceback" not in out, out
    assert all(p.read_text().count('"kind":"start"') == 1 for p in journals)


@pytest.mark.parametrize("damage", ["truncated", "refused-pickle"])
def test_an_unreadable_checkpoint_says_why_and_retry_from_scratch_restarts(tmp_path, monkeypatch, capsys, damage):
    """A run died after a checkpoint that can no longer be read: the relaunch fails it with the real reason (not
    a stale 'its process died'), and ``study retry --failed --from-scratch`` trains it over as a new attempt."""
    import pathlib

    import torch

    from tests.study.launch.test_launcher_plans import TINY as TRAINABLE  # a real run of a few seconds
    from tests.study.launch.test_launcher_plans import _dead_pid

    grid_path, url, root = tmp_path / "tiny.yaml", f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path / "runs"
    grid_path.write_text(TRAINABLE)
    grid = parse_grid(TRAINABLE, str(grid_path))
    store = Store(url, migrate=True)
    store.register(grid)
    rid = grid.runs[0].run_id
    run_dir = root / "tiny" / rid
    begin(store, rid, host=__import__("socket").gethostname(), pid=_dead_pid(), run_dir=str(run_dir))
    checkpoint = run_dir / "checkpoint" / "checkpoint.pt"
    checkpoint.parent.mkdir(parents=True)
    torch.save({"frame": 1000, "counters": {"step": 100}, "tag": {"attempt": 1}, "x": pathlib.PurePosixPath("x")},
               checkpoint)
    if damage == "truncated":
        checkpoint.write_bytes(checkpoint.read_bytes()[:100])
    code, out = study_main(monkeypatch, capsys, "launch", str(grid_path), "--db", url, "--run-root", str(root),
                           "--no-progress")
    assert code == 1 and f"{checkpoint}: cannot be read (" in out and "Traceback" not in out, out
    state = reading.runs(Store(url), "tiny").iloc[0]
    assert state["status"] == "failed" and f"{checkpoint}: cannot be read" in state["error"], state["error"]
    assert "study retry --failed --from-scratch" in state["error"] and "died" not in state["error"]
    code, out = study_main(monkeypatch, capsys, "retry", "--failed", "--from-scratch", "--executor", "debug",
                           "--device", "cpu", "--db", url, "--run-root", str(root), "--no-progress")
    assert code == 0 and "retried 1: 1 done" in out, out
    state = reading.runs(Store(url), "tiny").iloc[0]
    assert (state["status"], state["attempt"]) == ("done", 2)


def test_a_preempted_run_says_it_was_requeued_not_systemexit():
    from study.job.runner import REQUEUED, _failure

    assert _failure(SystemExit(-1)) == (REQUEUED, "preempted")
    error, status = _failure(RuntimeError("boom"))
    assert status == "failed" and error.startswith("RuntimeError: boom")


def test_ctrl_c_on_launch_says_aborted_without_a_traceback(tmp_path):
    """Ctrl-C reaches the whole terminal's process group: the launcher, submitit's job controller and the run.
    The launcher prints 'aborted'; the controller's own traceback goes to its file beside the job's logs; the
    run records that it was interrupted and resumes when launched again."""
    import os
    import signal
    import subprocess
    import time

    from tests.study.launch.test_launcher_plans import TINY as TRAINABLE

    grid = tmp_path / "tiny.yaml"
    grid.write_text(TRAINABLE.replace("executor: debug", "executor: local").replace("train_frames: 1000",
                                                                                       "train_frames: 50000"))
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    launcher = subprocess.Popen([sys.executable, "-m", "study", "launch", str(grid), "--db", url, "--run-root",
                                 str(tmp_path / "runs"), "--no-progress"], cwd=tmp_path, env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline:  # the run's process trains (it wrote its start record)
        journals = list((tmp_path / "runs").rglob("journal.jsonl"))
        if journals and '"kind":"start"' in journals[0].read_text():
            break
        time.sleep(0.3)
    time.sleep(2)
    os.killpg(launcher.pid, signal.SIGINT)  # what the terminal does on Ctrl-C
    out = launcher.communicate(timeout=120)[0]
    assert launcher.returncode == 130 and out.rstrip().endswith("aborted") and "Traceback" not in out, out
    state = reading.runs(Store(url), "tiny").iloc[0]
    assert state["status"] == "preempted", state


def test_a_run_never_resumes_from_another_databases_run_folder(tmp_path):
    from study.errors import DatabaseError
    from study.job.recorder import JournaledRecorder

    rid, run_dir = "0123456789abcdef", tmp_path / "run"
    theirs = JournaledRecorder(rid, run_dir, None, direct=False, database="a" * 32)
    theirs.start(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)
    theirs.close()
    ours = JournaledRecorder(rid, run_dir, None, direct=False, database="b" * 32)
    for step in (ours.last_attempt, lambda: ours.resume(1, frame=0, step=0, host="h", pid=2, device="cpu",
                                                        job_id=None, code_version="v", log_path=None)):
        with pytest.raises(DatabaseError, match="a run folder belongs to one database"):
            step()
    ours.close()
    assert (run_dir / "journal.jsonl").read_text().count("\n") == 1  # nothing appended
