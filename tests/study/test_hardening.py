"""Misuse a careful, hostile user tried (issue 14), each through the real command line: a one-line error
naming the file and what is allowed, no traceback, nothing written; paths and names from files never lead
outside the run root or the report folder."""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

import pytest
from test_results import build_small_db  # tests/study is on sys.path

import study.launcher  # noqa: F401  (submitit binds its log handlers at import)
from study import cli
from study.grid import parse_grid
from study.launcher import retry
from study.settings import LauncherSettings
from study.store import Store
from tests.conftest import ROOT

DRQV2_CSV = ROOT.parent / "shared" / "reference" / "drqv2-curves" / "dmc_cartpole_balance.csv"


def study_main(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    """``study ARGS`` as a user runs it (``study.cli.main``): exit code and everything printed."""
    monkeypatch.setattr(sys, "argv", ["study", *args])
    code = 0
    try:
        cli.main()
    except SystemExit as e:
        code = e.code or 0
    out = capsys.readouterr()
    return code, out.out + out.err


def one_line_error(code: int, output: str, *fragments: str) -> None:
    assert code == 2 and "Traceback" not in output, output
    lines = [line for line in output.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, output
    for fragment in fragments:
        assert fragment in lines[0], (fragment, output)


def export_of(tmp_path: Path, edit=None) -> Path:
    """A real export of a small study, each line passed through ``edit(obj) -> obj`` first."""
    url = build_small_db(tmp_path / "source.db")
    out = tmp_path / "study.jsonl"
    cli._register()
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
    attempt = store.start_run(rid, host="h", pid=1, device="cpu", job_id=None, code_version="v",
                              run_dir=str(elsewhere), log_path=None)
    store.fail_run(rid, attempt, "boom")
    from io import StringIO

    from rich.console import Console

    console = Console(file=StringIO(), width=300)
    report = retry(url, settings=LauncherSettings(executor="debug", device="cpu"), console=console,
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
    code, said = study_main(monkeypatch, capsys, "report", "--db", url, "--out", str(out), "--reps", "100",
                            "--run-root", str(tmp_path / "runs"))
    assert code == 0 and "Traceback" not in said, said
    assert "warning: study '../escaped'" in said and "not reported: a study name is" in said
    assert sorted(p.name for p in out.iterdir()) == ["small"]
    assert (out / "small" / "final_returns.md").exists() and not (tmp_path / "escaped").exists()


def test_a_sync_racing_a_live_resumed_run_deletes_nothing_it_did_not_read(tmp_path):
    """Issue 14, 1b: a resumed run writes its ``resume`` straight to the database; a sync that read the
    journal just before the run's next evaluation applied that resume again and deleted the evaluation."""
    from study import journal
    from study.recorder import JournaledRecorder

    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    store = Store(url, migrate=True)
    grid = parse_grid(TINY, "tiny.yaml")
    store.register(grid)
    rid, run_dir = grid.runs[0].run_id, tmp_path / "runs" / "tiny" / grid.runs[0].run_id
    where = dict(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)
    first = JournaledRecorder(rid, run_dir, url)
    attempt = first.start(**where)
    for frame in (0, 1000, 2000):
        first.evaluation(frame, [float(frame)], [100])
    first.close()  # the process dies after its checkpoint at frame 1000
    live = JournaledRecorder(rid, run_dir, url)
    live.resume(attempt, frame=1000, step=100, **where)
    live.evaluation(2000, [2000.0], [100])
    read, _ = journal.read(journal.journal_path(run_dir))  # a `study sync` reads the journal here ...
    live.evaluation(3000, [3000.0], [100])  # ... the live run writes its next evaluation ...
    store.ingest(read)  # ... and the sync applies what it read
    live.finish(frames=3000, wall_seconds=1.0)
    live.close()
    assert store.episodes_frame("tiny").frame.tolist() == [0, 1000, 2000, 3000]
    assert store.sync(tmp_path / "runs").inserted == 0  # and it is all there: nothing left to land
    assert store.episodes_frame("tiny")["return"].tolist() == [0.0, 1000.0, 2000.0, 3000.0]


@pytest.mark.parametrize("url, fragment", [
    ("garbage", "not a database URL"),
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
    code, out = study_main(monkeypatch, capsys, "report", "--db", url, "--study", "small", "--out",
                           str(tmp_path / "file" / "reports"), "--reps", "100", "--run-root", str(tmp_path / "runs"))
    one_line_error(code, out, str(tmp_path / "file"))


def test_a_grid_that_is_not_utf8_is_one_line(tmp_path, monkeypatch, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(TINY.replace("study: tiny", "study: tiny # caf\u00e9").encode("latin-1"))
    code, out = study_main(monkeypatch, capsys, "launch", str(path), "--dry-run")
    one_line_error(code, out, str(path), "not UTF-8")


def _two_runs_with_journals(tmp_path: Path) -> tuple[str, Path, list[str]]:
    """Two finished tiny runs whose results are in their journals only (as on a journal-only cluster)."""
    from study.recorder import JournaledRecorder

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
    runs = Store(url).runs_frame("tiny").set_index("run_id")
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
    assert set(Store(url).runs_frame("tiny").status) == {"done"}
