"""Adaptive studies (study/launch/adaptive.py): the waves key read with one-line errors, the schedule on simulated
arrays, its calibration under no effect over every look, and a real adaptive launch through the command line
whose launcher is SIGKILLed between its waves, launched again, then launched without waves."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from study import results
from study.errors import ConfigError
from study.grid import parse_grid
from study.launch import adaptive, calibration
from study.read import claim_verdicts, claims, verdicts
from study.reports.verdicts import lines, panel_html
from study.store import Store
from tests.conftest import ROOT, study_cmd, study_main
from tests.study.processes import run_or_kill_at

GRIDS = ROOT / "grids"

# Table 1's three cells on two tasks, six seeds in two waves. Under the simulate executor's default plant CycAug
# is far above PadCrop (its claim is decided after the first wave), and Rand PR at strength 20 is planted level
# with PadCrop (its claim stays undecided): CycAug stops, PadCrop and Rand PR get the second wave.
GRID = """
study: dmc
tasks: [cartpole_balance, walker_walk]
seeds: 6
train_frames: 1000
eval: {every_frames: 500, episodes: 1}
env: {image_size: 32, action_repeat: 10}
agent: {seed_frames: 990}
axes:
  augmentation:
    - {name: pad_crop, pad: 4}
    - {name: rand_pr, strength: [20, 20]}
    - {name: cycling, ops: [{name: pad_crop, pad: 4}, {name: rand_pr, strength: [0, 16]}], interval_steps: 100000}
adaptive: {waves: [3, 6]}
launcher: {executor: simulate}
"""


@pytest.mark.parametrize("waves, message", [
    ("[3, 3, 6]", "must increase"), ("[3, 5]", "the last wave must be the grid's seed count (6)"),
    ("[1, 6]", "at least 2 seeds"), ("3", "must be a list"), ("[3, x]", "seed counts")])
def test_waves_are_checked_with_a_one_line_error(waves, message):
    text = GRID.replace("adaptive: {waves: [3, 6]}", f"adaptive: {{waves: {waves}}}")
    with pytest.raises(ConfigError) as e:
        parse_grid(text, "dmc.yaml")
    assert message in str(e.value) and "dmc.yaml:" in str(e.value) and "adaptive.waves" in str(e.value)
    assert "\n" not in str(e.value)


def test_schedule_stops_exactly_the_cells_whose_every_part_is_decided():
    source = calibration.PlantSource(GRIDS, "as_paper", 8, 10)
    grid, _ = source._grid("fusion")
    cells = [c.key for c in grid.cells]
    got = adaptive.schedule(source, "fusion", cells, (3, 5, 10), reps=300)
    assert got.look == 3
    stopped = got.stopped >= 0
    assert stopped.any() and (~stopped).any()  # the point of it: some cells stop, some run on
    assert (got.seeds[stopped] == np.array([3, 5])[got.stopped[stopped]]).all()
    assert (got.seeds[~stopped] == 10).all()
    # the last look's undecided parts (first simulation) kept their cells running
    for cell in got.undecided:
        assert got.stopped[cells.index(cell), 0] < 0


def test_a_study_no_claim_rests_on_runs_every_wave():
    source = calibration.PlantSource(GRIDS, "as_paper", 2, 10)
    grid, _ = source._grid("motivation")
    got = adaptive.schedule(source, "motivation", [c.key for c in grid.cells], (3, 5, 10))
    assert got.look == 3 and (got.seeds == 10).all() and (got.stopped < 0).all()


def test_under_no_effect_wrong_verdicts_over_every_look_stay_under_the_level():
    rates = [adaptive.rehearse(GRIDS, study, "null", 40, (3, 5, 10), reps=300) for study in ("fusion", "dmc")]
    print("\n" + "\n".join(f"{r['study']}: decided at some look {r['decided_any_look']:.3f}, full study "
                           f"{r['decided_full']:.3f}, {r['parts']} parts x {r['sims']} studies" for r in rates))
    assert all(r["looks"] == 3 for r in rates)
    assert np.mean([r["decided_any_look"] for r in rates]) <= verdicts.LEVEL


def test_a_killed_adaptive_launch_continues_from_the_database(tmp_path, subprocess_env, monkeypatch, capsys):
    path = tmp_path / "dmc.yaml"
    path.write_text(GRID.replace("adaptive: {waves: [3, 6]}", ""))  # the waves on the first command line only
    grid = parse_grid(GRID, str(path))
    db = f"sqlite:///{tmp_path / 'study.db'}"
    cmd = study_cmd("launch", str(path), "--db", db, "--run-root", str(tmp_path / "runs"), "--no-progress")
    env = {**subprocess_env, "AUGSTUDY_SIMULATE_PROFILE": "planted"}
    monkeypatch.setenv("AUGSTUDY_SIMULATE_PROFILE", "planted")
    monkeypatch.chdir(tmp_path)
    label = {c.key: c.label for c in grid.cells}
    rank = {r.run_id: grid.seeds.index(r.config.seed) for r in grid.runs}
    cycling = {r.run_id for r in grid.runs if "cycling" in label[r.cell_key]}

    first = run_or_kill_at([*cmd, "--adaptive", "3,6"], env, kill_at="wave 2:")  # killed as the second wave is about to start
    assert "cell augmentation=cycling: stopped after wave 1 (3 seeds)" in first, first
    assert "every wave done" not in first, first
    states = Store(db).run_states([r.run_id for r in grid.runs])
    assert all(states[rid]["status"] == "done" for rid in rank if rank[rid] < 3)

    code, again = study_main(monkeypatch, capsys, *cmd[3:])  # launched again, in this process, as registered
    assert code == 0, again
    store = Store(db)
    states = store.run_states([r.run_id for r in grid.runs])
    done = {rid for rid, s in states.items() if s["status"] == "done"}
    assert done == {rid for rid in rank if rank[rid] < 3 or rid not in cycling}, again
    assert "6 runs skipped" in again and "augmentation=cycling" in again, again
    assert "adaptive, 30/36 runs done, 6 skipped, every wave done" in again, again
    now = adaptive.plan(store, grid, grid.waves, reps=300)
    assert set(now.skipped) == {rid for rid in cycling if rank[rid] >= 3} and now.complete
    assert "stopped after wave 1" in next(iter(now.skipped.values()))
    listed = results.skipped(store)  # stored as skipped, with why
    assert set(listed.run_id) == set(now.skipped) and (listed.cell == "augmentation=cycling").all()
    assert {states[rid]["status"] for rid in now.skipped} == {"skipped"}
    assert listed.reason.str.startswith("adaptive study dmc: cell augmentation=cycling stopped after wave 1 (3 "
                                        "seeds): every claim part it serves was decided (table1-cycaug: ").all()
    excluded = results.excluded(store, study="dmc")
    assert set(excluded.run_id) == set(now.skipped) and excluded.reason.str.startswith("skipped: adaptive").all()
    scores = results.final_scores(store, protocol="runs")  # the skipped seeds are in no score
    assert {cell: m.shape for cell, m in scores.items()} == {
        c.label: (3 if "cycling" in c.label else 6, 2) for c in grid.cells}
    assert not np.isnan(np.concatenate(list(scores.values()))).any()
    by_claim, _ = claim_verdicts.verdicts(claim_verdicts.StoreSource(store), [claims.CLAIMS['table1-cycaug'], claims.CLAIMS['table1-randpr']], reps=300)
    said = "\n".join(lines(by_claim))
    assert "adaptive study dmc: seeds in waves 3/6; its claims judged at 0.05/2 = 0.025 per look" in said, said
    assert "Adaptive study dmc: seeds in waves 3/6" in panel_html(store, 200, 0, {})  # the site's index
    store.close()
    code, shown = study_main(monkeypatch, capsys, "status", "--db", db, "--runs", "0")
    assert code == 0 and "dmc: adaptive (waves 3/6, level 0.025 per look), every wave done" in shown, shown
    assert "6 runs skipped" in " ".join(shown.split()), shown

    code, full = study_main(monkeypatch, capsys, *cmd[3:], "--adaptive", "off")  # the skipped seeds still run
    assert code == 0 and "6 to launch" in full and "6 runs an adaptive study skipped are wanted here" in full, full
    assert {s["status"] for s in Store(db).run_states(list(rank)).values()} == {"done"}
    kept = results.runs(Store(db), study="dmc").set_index("run_id").skip_reason[sorted(now.skipped)]
    assert kept.str.contains("stopped after wave 1 .*; launched after all for study dmc at ").all(), kept


def test_a_real_adaptive_launch_killed_between_its_waves_starts_only_the_undecided_cells_seeds(
        tmp_path, monkeypatch, capsys):
    # Real DrQ-v2 runs through the local executor, on a grid whose first wave decides CycAug's claim and leaves
    # Rand PR's open whatever the seeds (tests/study/tiny_grids.py says why): the launcher is SIGKILLed as it
    # reaches wave 2 (with any job it had started), launched again, and wave 2 runs PadCrop's and Rand PR's third
    # seed only; CycAug's stays skipped, never started.
    from study.clock import utcnow
    from tests.study.processes import child_env
    from tests.study.tiny_grids import decided_after_one_wave_grid

    path = tmp_path / "dmc.yaml"
    path.write_text(decided_after_one_wave_grid("{executor: local, max_parallel: 2, device: cpu}"))
    grid = parse_grid(path.read_text(), str(path))
    db = f"sqlite:///{tmp_path / 'study.db'}"
    cmd = study_cmd("launch", str(path), "--db", db, "--run-root", str(tmp_path / "runs"), "--no-progress")
    label = {c.key: c.label for c in grid.cells}
    rank = {r.run_id: grid.seeds.index(r.config.seed) for r in grid.runs}
    cycling = {r.run_id for r in grid.runs if label[r.cell_key].startswith("augmentation=cycling")}
    first_wave = {rid for rid in rank if rank[rid] < 2}

    first = run_or_kill_at(cmd, child_env(), kill_at="wave 2:", timeout=300, with_children=True)
    assert "cell augmentation=cycling, agent.lr=1.0, train_frames=2000: stopped after wave 1 (2 seeds)" in first, first
    store = Store(db)
    states = store.run_states(list(rank))
    assert {rid for rid, s in states.items() if s["status"] == "done"} == first_wave, states
    (skipped,) = cycling - first_wave
    assert states[skipped]["status"] == "skipped", states[skipped]
    store.close()

    before = utcnow()
    code, again = study_main(monkeypatch, capsys, *cmd[3:])  # launched again, in this process, as registered
    assert code == 0 and "dmc: adaptive, 8/9 runs done, 1 skipped, every wave done" in again, again
    store = Store(db)
    runs = results.runs(store, study="dmc").set_index("run_id")
    started_again = set(runs.index[runs.started_at >= before])
    assert started_again == {rid for rid in rank if rank[rid] == 2} - cycling, runs[["cell", "seed", "started_at"]]
    assert runs.status[skipped] == "skipped" and pd.isna(runs.started_at[skipped]) and runs.attempt[skipped] == 0
    _, by_part = claim_verdicts.verdicts(claim_verdicts.StoreSource(store), [claims.CLAIMS["table1-cycaug"],
                                         claims.CLAIMS["table1-randpr"]], reps=300)
    deciding = by_part[~by_part.detail.astype(bool)].set_index("claim").verdict
    assert deciding.to_dict() == {"table1-cycaug": "CONTRADICTED", "table1-randpr": "UNDECIDED"}, by_part
    store.close()


def test_dry_run_prints_the_worst_expected_and_least_case_and_writes_nothing(tmp_path, monkeypatch, capsys):
    path = tmp_path / "dmc.yaml"
    path.write_text(GRID)
    db = tmp_path / "never.db"
    code, out = study_main(monkeypatch, capsys, "launch", str(path), "--dry-run", "--db", str(db))
    assert code == 0, out
    said = " ".join(out.split())
    assert "adaptive (waves 3/6, level 0.025 per look): worst case" in said and "at least" in said, out
    assert "as_paper plant" in said and not db.exists()
    code, out = study_main(monkeypatch, capsys, "launch", str(path), "--dry-run", "--adaptive", "3,4")
    assert code == 2 and "the last wave must be the grid's seed count (6)" in out, out


def test_a_run_one_study_skips_runs_for_another_that_wants_it_and_is_not_skipped_again(tmp_path):
    from study.launch.launcher import launch
    from tests.study.tiny_grids import tiny_grid

    db = f"sqlite:///{tmp_path / 'shared.db'}"
    first, second = (parse_grid(tiny_grid(name, seeds="[1, 2, 3]"), f"{name}.yaml") for name in ("a", "b"))
    ids = [r.run_id for r in first.runs]
    assert ids == [r.run_id for r in second.runs]  # the same configurations: the two studies share the runs
    store = Store(db, migrate=True)
    store.register(first)
    store.register(second)
    store.claim([ids[2]], "host:1:launcher")  # another launcher is about to run it: not skipped under it
    assert store.skip({rid: "adaptive study a: cell none stopped after wave 1" for rid in ids[1:]}) == [ids[1]]
    listed = results.skipped(store)
    assert list(listed.study) == ["a", "b"] and set(listed.run_id) == {ids[1]}  # under each study that holds it
    assert results.excluded(store, study="b").set_index("run_id").reason[ids[1]] == \
        "skipped: adaptive study a: cell none stopped after wave 1"
    store.release("host:1:launcher")
    assert store.unskip([ids[1]], "study b") == [ids[1]]  # b's launch takes it back (here by hand, as it does)
    assert store.skip({ids[1]: "adaptive study a: again"}) == []  # wanted once: a's next look leaves it pending
    report = launch(second, db, run_root=tmp_path / "runs", progress=False)  # study b wants every seed
    assert report.ok and report.done == 3
    states = store.run_states(ids)
    assert {s["status"] for s in states.values()} == {"done"}
    why = results.runs(store, study="a").set_index("run_id").skip_reason
    assert why[ids[1]].startswith("adaptive study a: cell none stopped after wave 1; launched after all for study b")
    store.close()


def test_a_study_registered_without_waves_and_launched_again_adaptive_is_recorded_adaptive(tmp_path, monkeypatch,
                                                                                           capsys):
    from study.read.waves import registered_waves
    from tests.study.tiny_grids import tiny_grid

    path = tmp_path / "plain.yaml"
    path.write_text(tiny_grid("plain", seeds="[1, 2, 3]"))
    db = f"sqlite:///{tmp_path / 'plain.db'}"
    store = Store(db, migrate=True)
    store.register(parse_grid(path.read_text(), str(path)))  # a first, plain launch registered it (then stopped)
    assert registered_waves(store, "plain") is None
    code, out = study_main(monkeypatch, capsys, "launch", str(path), "--db", db, "--run-root", str(tmp_path / "runs"),
                           "--no-progress", "--adaptive", "2,3")
    assert code == 0 and "plain: adaptive, 3/3 runs done" in out, out
    assert registered_waves(store, "plain") == (2, 3)  # the database knows, so do status and the report
    assert store.study_grid("plain")[1].rstrip().endswith("adaptive: {waves: [2, 3]}  # study launch --adaptive")
    code, shown = study_main(monkeypatch, capsys, "status", "--db", db, "--runs", "0")
    assert code == 0 and "plain: adaptive (waves 2/3" in shown, shown
    store.close()
