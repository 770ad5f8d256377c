"""TensorBoard: runs write event files as they train when the grid's ``launcher: {tensorboard:
true}`` asks, and ``study export tensorboard`` writes any study of the database, one TensorBoard run per
training run (``OUT/<study>/<cell>/<task>/seed<k>``), with the same tags. Events are read back with
tensorboard's own reader and compared with the database."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

import study.launch.launcher  # noqa: E402,F401 - submitit binds its log handlers to the streams it is imported under
from agent.errors import EnvironmentSetupError  # noqa: E402
from study.errors import GridError  # noqa: E402
from study.grid import load_grid, parse_grid  # noqa: E402
from study.job import tensorboard_events  # noqa: E402
from study.job.progress import ProgressRecorder  # noqa: E402
from study.store import Store, reading  # noqa: E402
from tests.conftest import ROOT, one_line_error, study_main  # noqa: E402

MICRO = ROOT / "grids" / "micro.yaml"
TINY = """\
study: tiny
tasks: [cartpole_balance]
seeds: 1
train_frames: 2000
eval: {every_frames: 1000, episodes: 2}
agent: {seed_frames: 1000}
augmentation: none
"""


def events(folder: Path) -> EventAccumulator:
    acc = EventAccumulator(str(folder))
    acc.Reload()
    return acc


def series(acc: EventAccumulator, tag: str) -> list[tuple[int, float]]:
    return [(e.step, e.value) for e in acc.Scalars(tag)]


def close(a: float, b: float) -> bool:  # events hold float32
    return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-4)


@pytest.fixture(scope="module")
def micro(tmp_path_factory):
    """The micro grid simulated (the real recorder, journal and ingest path) with the tensorboard setting on."""
    from rich.console import Console

    from study.launch.launcher import launch

    tmp = tmp_path_factory.mktemp("micro")
    url = f"sqlite:///{tmp / 'micro.db'}"
    grid = load_grid(MICRO, {"launcher": {"tensorboard": True}})
    assert grid.launcher.tensorboard is True and load_grid(MICRO).launcher.tensorboard is False
    settings = dataclasses.replace(grid.launcher, executor="simulate")
    report = launch(grid, url, run_root=tmp / "runs", console=Console(quiet=True), progress=False, settings=settings)
    assert report.ok and report.done == 4
    return tmp, url


def test_export_tensorboard_of_the_micro_database_reads_back_as_the_database(micro, monkeypatch, capsys):
    tmp, url = micro
    out = tmp / "tb"
    code, said = study_main(monkeypatch, capsys, "export", "tensorboard", "--study", "micro", "--db", url, "--out",
                            str(out), "--run-root", str(tmp / "runs"))
    assert code == 0, said
    assert f"{out / 'micro'}: study micro, 4 runs" in said and f"tensorboard --logdir {out}" in said
    store = Store(url)
    runs = reading.runs(store, "micro")
    episodes = reading.episodes(store, "micro")
    metrics = reading.train_metrics(store, "micro", None)
    folders = sorted(p.parent.relative_to(out).as_posix() for p in out.rglob("events.out.tfevents.*"))
    assert folders == sorted(f"micro/{r.cell}/{r.task}/seed{r.seed}" for r in runs.itertuples())
    assert set(runs.cell) == {"augmentation=none", "augmentation=pad_crop"}
    for run in runs.itertuples():
        acc = events(out / "micro" / run.cell / run.task / f"seed{run.seed}")
        eps = episodes[episodes.run_id == run.run_id]
        frames = sorted(set(eps.frame))
        assert frames == [0, 2000]  # the grid's evaluations
        means = series(acc, "eval/return_mean")
        assert [s for s, _ in means] == frames
        for (frame, value), (_, group) in zip(means, eps.groupby("frame"), strict=True):
            assert close(value, group["return"].mean()), (run.run_id, frame)
        stds = dict(series(acc, "eval/return_std"))
        assert all(close(stds[f], np.std(g["return"].to_numpy())) for f, g in eps.groupby("frame"))
        assert dict(series(acc, "eval/length_mean")) == {f: float(g["length"].mean()) for f, g in eps.groupby("frame")}
        mine = metrics[metrics.run_id == run.run_id]
        assert set(mine.name) == {"episode_return", "critic_loss"}
        for name, group in mine.groupby("name"):
            got = series(acc, f"train/{name}")
            assert [s for s, _ in got] == group.frame.tolist()
            assert all(close(v, w) for (_, v), w in zip(got, group.value, strict=True))
        text = acc.Tensors("run/config/text_summary")[0].tensor_proto.string_val[0].decode()
        assert f"`{run.run_id}`" in text and f"`{run.cell}`" in text and '"task": "cartpole_balance"' in text
        assert "_hparams_/session_start_info" in acc.PluginTagToContent("hparams")  # study, cell, task, seed
    # The live events the runs wrote as they (were simulated to) train carry the same tags and values.
    for run in runs.itertuples():
        live = events(tmp / "runs" / "micro" / run.run_id / "tensorboard")
        exported = events(out / "micro" / run.cell / run.task / f"seed{run.seed}")
        assert set(live.Tags()["scalars"]) == set(exported.Tags()["scalars"])
        for tag in exported.Tags()["scalars"]:
            assert series(live, tag) == series(exported, tag), tag
    # Exporting again replaces each run's events (one file per run, the same values).
    code, said = study_main(monkeypatch, capsys, "export", "tensorboard", "--db", url, "--out", str(out),
                            "--run-root", str(tmp / "runs"))
    assert code == 0, said
    assert len(list(out.rglob("events.out.tfevents.*"))) == 4


def test_export_refuses_an_unknown_study_in_one_line(micro, monkeypatch, capsys, tmp_path):
    _, url = micro
    code, said = study_main(monkeypatch, capsys, "export", "tensorboard", "--study", "mikro", "--db", url, "--out",
                            str(tmp_path / "tb"), "--run-root", str(tmp_path / "runs"))
    one_line_error(code, said, "no study 'mikro'", "studies there: micro")
    assert not (tmp_path / "tb").exists()


def test_without_tensorboard_the_export_and_the_setting_say_what_to_install(micro, monkeypatch, capsys, tmp_path):
    from rich.console import Console

    from study.launch.launcher import launch

    _, url = micro
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if tensorboard were not installed
    code, said = study_main(monkeypatch, capsys, "export", "tensorboard", "--study", "micro", "--db", url, "--out",
                            str(tmp_path / "tb"))
    one_line_error(code, said, 'pip install "augstudy[tensorboard]"')
    grid = parse_grid(TINY + "launcher: {executor: simulate, tensorboard: true}\n", "tiny.yaml")
    with pytest.raises(EnvironmentSetupError, match=r'pip install "augstudy\[tensorboard\]"'):
        launch(grid, f"sqlite:///{tmp_path / 't.db'}", run_root=tmp_path / "runs", console=Console(quiet=True),
               progress=False)
    assert not (tmp_path / "runs").exists()  # refused before any run started, and none left claimed
    runs = reading.runs(Store(f"sqlite:///{tmp_path / 't.db'}"), "tiny")
    assert runs.status.tolist() == ["pending"]
    from sqlalchemy import select

    from study.store.models import RunRow

    with Store(f"sqlite:///{tmp_path / 't.db'}").session() as s:
        assert s.scalars(select(RunRow.lease_owner)).all() == [None]


def test_importing_study_and_agent_needs_no_tensorboard():
    code = ("import sys; import agent.train, study.job.runner, study.launch.launcher, study.job.simulate, study.job.tensorboard_events; "
            "from study.cli import register_commands; register_commands(); "
            "bad = [m for m in sys.modules if m.split('.')[0] == 'tensorboard' or m == 'torch.utils.tensorboard']; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=120)


def test_the_grid_setting_is_validated_and_off_by_default():
    assert parse_grid(TINY, "tiny.yaml").launcher.tensorboard is False
    assert parse_grid(TINY + "launcher: {tensorboard: true}\n", "tiny.yaml").launcher.tensorboard is True
    with pytest.raises(GridError) as e:
        parse_grid(TINY + "launcher:\n  tensorboard: sometimes\n", "tiny.yaml")
    assert e.value.key == "launcher.tensorboard"
    assert str(e.value) == "tiny.yaml:9: launcher.tensorboard: must be bool; got 'sometimes'"
    with pytest.raises(GridError, match="launcher.tensorboards: unknown key 'tensorboards'; valid: .*tensorboard"):
        parse_grid(TINY + "launcher: {tensorboards: true}\n", "tiny.yaml")


# Trains for real in seconds: action repeat 10 makes a 1000-frame episode 100 agent steps on 48-pixel frames.
TRAINED = """\
study: tiny
tasks: [cartpole_balance]
seeds: 1
train_frames: 1000
eval: {every_frames: 1000, episodes: 1}
augmentation: none
env: {action_repeat: 10, image_size: 48}
agent: {seed_frames: 500, num_expl_steps: 20, batch_size: 8, hidden_dim: 32, feature_dim: 16, replay_capacity: 300}
"""


def same(events_series, rows) -> None:
    """The same frames, and values equal to float32 (events store float32)."""
    assert [int(f) for f, _ in events_series] == [int(f) for f, _ in rows] and rows
    assert [v for _, v in events_series] == pytest.approx([float(v) for _, v in rows], rel=1e-6)


def test_a_run_job_with_the_setting_on_writes_its_results_as_events(tmp_path, monkeypatch):
    """The real job, training for real: the recorder ``train`` gets is the progress lines around the TensorBoard
    tee around the journal, and the events say what the database says."""
    import agent.train
    from study.job.runner import RunJob

    given = []

    def train(config, recorder, **kw):  # the real loop; keeps the recorder it was given, to check the seam
        given.append(recorder)
        return real_train(config, recorder, **kw)

    real_train = agent.train.train
    monkeypatch.setattr("agent.train.train", train)
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    store = Store(url, migrate=True)
    grid = parse_grid(TRAINED, "tiny.yaml")
    store.register(grid)
    rid = grid.runs[0].run_id
    run_dir = tmp_path / "runs" / "tiny" / rid
    RunJob(run_id=rid, db_url=url, run_dir=str(run_dir), device="cpu", tensorboard=True, database=store.database_id)()
    assert isinstance(given[0], ProgressRecorder)  # the log's progress lines, around
    assert isinstance(given[0].inner, tensorboard_events.TensorBoardRecorder)  # the tee, around the journal
    assert reading.runs(store, "tiny").status.tolist() == ["done"]
    acc = events(run_dir / "tensorboard")
    evals = reading.episodes(store, "tiny").groupby("frame")
    same(series(acc, "eval/return_mean"), [(f, g["return"].mean()) for f, g in evals])
    same(series(acc, "eval/length_mean"), [(f, g["length"].mean()) for f, g in evals])
    assert [f for f, _ in series(acc, "eval/return_mean")] == [0, 1000]
    db = reading.train_metrics(store, "tiny", None)
    assert {"episode_return", "fps"} <= set(db.name)  # one episode ends (the updates wait for it: none yet)
    for name in sorted(set(db.name)):
        same(series(acc, f"train/{name}"), list(db[db.name == name][["frame", "value"]].itertuples(index=False)))
    assert f"`{rid}`" in acc.Tensors("run/config/text_summary")[0].tensor_proto.string_val[0].decode()
    # Off (the default): the job's recorder itself, and no events.
    with tensorboard_events.live(given[0].inner.recorder, tmp_path / "off", enabled=False, run_id=rid,
                                 config=grid.runs[0].config.to_dict()) as recorder:
        assert recorder is given[0].inner.recorder
    assert not (tmp_path / "off" / "tensorboard").exists() and RunJob.tensorboard is False


def test_a_resumed_run_hides_the_events_after_its_checkpoint_and_a_new_attempt_starts_empty(tmp_path):
    from study.job.recorder import JournaledRecorder

    folder = tmp_path / "run"
    rec = JournaledRecorder("0123456789abcdef", folder, durable=False)
    rec.start(host="h", pid=1, device="cpu", job_id=None, code_version="v", log_path=None)
    first = tensorboard_events.TensorBoardRecorder(rec, folder / "tensorboard", text="config")
    for frame in (0, 1000, 2000, 3000):
        first.evaluation(frame, [frame + 1.0], [10])
    first.close()  # interrupted after frame 3000; its checkpoint is at 1000
    time.sleep(1.05)  # event files are named by the second they were opened in
    second = tensorboard_events.TensorBoardRecorder(rec, folder / "tensorboard", resume_frame=1000)
    for frame in (2000, 3000):
        second.evaluation(frame, [frame + 7.0], [10])
    second.close()
    assert first.attempt == 1  # the rest of the recorder is the journal's
    acc = events(folder / "tensorboard")
    assert series(acc, "eval/return_mean") == [(0, 1.0), (1000, 1001.0), (2000, 2007.0), (3000, 3007.0)]
    fresh = tensorboard_events.TensorBoardRecorder(rec, folder / "tensorboard")  # a new attempt
    fresh.evaluation(0, [5.0], [10])
    fresh.close()
    assert series(events(folder / "tensorboard"), "eval/return_mean") == [(0, 5.0)]
    assert len(list((folder / "tensorboard").glob("events.out.tfevents.*"))) == 1
    rec.close()
    assert rec.journal.path.read_text().count('"kind":"eval"') == 7  # every record reached the journal too


def test_run_folders_never_lead_outside_the_export(tmp_path):
    from study.names import path_part

    out = tmp_path / "tb"
    for cell in ("../../escape", "a/b", "..", ".", "", "x" * 400, "augmentation=none, agent.lr=0.0001"):
        folder = tensorboard_events.run_folder(out, "s", cell, "../task", 0)
        assert folder.resolve().parent.parent.parent.parent == out.resolve(), folder
    assert path_part("augmentation=pad_crop") == "augmentation=pad_crop"  # a safe label is kept as it is
    assert path_part("a/b") != path_part("a_b")  # a changed one gets its hash: two labels, two folders
    assert len(path_part("x" * 400)) == 100


def test_a_study_whose_name_is_a_path_is_left_out_of_an_export_of_every_study(micro, monkeypatch, capsys, tmp_path):
    import sqlite3

    source, copy = sqlite3.connect(micro[0] / "micro.db"), sqlite3.connect(tmp_path / "copy.db")
    source.backup(copy)
    source.close()
    copy.execute("INSERT INTO studies (name, grid_path, grid_text, grid_hash, created_at) SELECT '../escaped', "
                 "grid_path, grid_text, grid_hash, created_at FROM studies WHERE name = 'micro'")
    copy.commit()
    copy.close()
    out = tmp_path / "tb"
    code, said = study_main(monkeypatch, capsys, "export", "tensorboard", "--db", f"sqlite:///{tmp_path / 'copy.db'}",
                            "--out", str(out), "--run-root", str(tmp_path / "runs"))
    assert code == 0 and "warning: study '../escaped'" in said and "not exported: a study name is" in said, said
    assert sorted(p.name for p in out.iterdir()) == ["micro"] and not (tmp_path / "escaped").exists()


def test_live_events_carry_the_speed_the_log_prints(tmp_path):
    import io

    class Kept:  # the run's own recorder (journal, database): not needed here
        def metrics(self, frame, values):
            pass

    tee = tensorboard_events.TensorBoardRecorder(Kept(), tmp_path / "tb")
    times, out = iter([100.0, 110.0, 120.0]), io.StringIO()
    progress = ProgressRecorder(tee, "abc", 10_000, out=out, clock=lambda: next(times), seed_frames=1000)
    for frame in (1000, 3000, 4000):  # the last seed-frame episode, then two of the update phase
        progress.metrics(frame, {"episode_return": 1.0})
    tee.close()
    assert series(events(tmp_path / "tb"), "train/speed") == [(3000, 200.0), (4000, 150.0)]
    lines = out.getvalue().splitlines()
    assert lines[1].endswith("· 200 frames/s · ETA 0:00:35") and lines[2].endswith("· 150 frames/s · ETA 0:00:40")
