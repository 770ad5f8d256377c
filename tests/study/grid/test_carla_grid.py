"""The CARLA study across the seams a server is not needed for: grids/carla.yaml against the paper's table:CARLA
and caption, its runs simulated through the real launcher and drawn by the two CARLA artifacts (and
table:CARLA), and `study doctor`'s line, the one a run without a server fails with."""

from __future__ import annotations

import math
import socket

import pandas as pd
import pytest

from agent import carla
from study.grid import load_grid
from study.launch.rehearsal import simulate_grids
from study.reports.build import build
from study.reports.catalogue import load_all
from study.reports.paper import paper_csv
from study.reports.render import Context
from study.store import Store
from tests.conftest import ROOT

GRID = ROOT / "grids" / "carla.yaml"


@pytest.fixture(scope="module")
def grid():
    return load_grid(GRID)


def test_the_grid_is_4_weathers_x_4_methods_x_5_seeds(grid):
    assert (len(grid.cells), len(grid.tasks), len(grid.seeds), len(grid.runs)) == (4, 4, 5, 80)
    assert list(grid.tasks) == list(carla.WEATHERS)  # the paper's weathers, in its table's order
    specs = {r.config.augmentation["name"] for r in grid.runs}
    assert specs == {"none", "pad_crop", "rand_pr", "cycling"}
    config = grid.runs[0].config
    # 200k agent steps of 4 frames, 20 evaluation episodes, evaluated after 100k and 200k agent steps
    assert {r.config.train_steps for r in grid.runs} == {200_000}
    assert {r.config.eval_episodes for r in grid.runs} == {20}
    assert {100_000 * 4, 200_000 * 4} <= set(config.eval_frames())


def test_the_grid_has_the_papers_table_carla(grid):
    """Every value of table:CARLA (paper_data/hyperparameters.csv) is what each run's resolved config says."""
    paper = paper_csv("hyperparameters.csv")
    paper = paper[(paper.suite == "carla") & paper.key.notna()]
    assert len(paper) >= 15
    for r in grid.runs:
        cfg = r.config.to_dict()
        specs = [cfg["augmentation"], *[m for m in cfg["augmentation"].get("ops", []) if isinstance(m, dict)]]
        for row in paper.itertuples():
            head, _, field = row.key.partition(".")
            if head in ("agent", "env"):
                value = cfg[head][field]
            else:  # rand_pr.strength, cycling.interval_steps: inside the augmentation, where the op is
                found = [s[field] for s in specs if s["name"] == head]
                if not found:
                    continue
                value = found[0]
            assert str(value).replace(" ", "") == str(row.paper).replace(" ", ""), (r.config.task, row.key)


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """grids/carla.yaml simulated (2 seeds, evaluations at 0, 100k and 200k agent steps) and the CARLA
    artifacts drawn from it."""
    root = tmp_path_factory.mktemp("carla")
    url = f"sqlite:///{root / 'study.db'}"
    (small,) = simulate_grids([GRID], url, root / "runs", seeds=2, evaluations=2)
    arts = [a for a in load_all().values() if a.study == "carla"]
    outcomes, _ = build(Context(Store(url), reps=50), arts, str(root / "out"), index=False, code_version="test")
    return small, {o.artifact.label: o for o in outcomes}, root / "out"


def test_the_carla_artifacts_draw_every_simulated_run(drawn):
    small, outcomes, out = drawn
    assert {"CARLA Results", "CARLA Training", "table:CARLA"} <= set(outcomes)
    for label in ("CARLA Results", "CARLA Training", "table:CARLA"):
        o = outcomes[label]
        assert o.has_data and o.simulated, label
        assert set(o.run_ids) == {r.run_id for r in small.runs}, label  # 4 x 4 x 2 = 32 runs
    assert (out / "carla_training.png").stat().st_size > 10_000


def test_the_carla_table_reads_100k_and_200k_agent_steps(drawn):
    small, _, out = drawn
    table = pd.read_csv(out / "carla_results.csv")
    assert len(table) == 32 and table["mean"].notna().all() and set(table.runs) == {2}
    assert set(table.weather) == set(carla.WEATHERS.values()) and set(table.steps) == {"100k", "200k"}
    # the simulated curve rises as 1 - exp(-4 f / B): at 100k of 200k steps it is (1 - e^-2) / (1 - e^-4) of the end
    wide = table.pivot_table(index=["weather", "method"], columns="steps", values="mean")
    ratio = (1 - math.exp(-2)) / (1 - math.exp(-4))
    assert (wide["100k"] / wide["200k"]).between(ratio - 0.05, ratio + 0.05).all()
    best = table[table.steps == "200k"].loc[lambda t: t.groupby("weather")["mean"].idxmax()]
    assert set(best.method) == {"CycAug"}  # the planted order: CycAug best in every weather, as the paper's
    setup = pd.read_csv(out / "table_carla.csv").set_index("parameter")
    assert setup.loc["Replay buffer capacity", "runs used"] == "100000"
    assert setup.loc["Cycling interval of CycAug (agent steps)", "runs used"] == "20000"


def test_the_doctor_says_whether_a_server_answers(monkeypatch):
    from study.commands.doctor import WARN, check_carla

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv(carla.HOST_VAR, "127.0.0.1")
    monkeypatch.setenv(carla.PORT_VAR, str(port))
    monkeypatch.delenv(carla.EVAL_PORT_VAR, raising=False)
    status, detail, advice = check_carla()
    assert status == WARN and detail.startswith(f"no CARLA server answers at 127.0.0.1:{port}")
    assert "docs/carla.md" in advice
    monkeypatch.setattr(carla, "server_problem", lambda host, port: None)  # as if both answered
    status, detail, _ = check_carla()
    assert status == "ok" and detail == (f"CARLA {carla.CLIENT_VERSION} answers at 127.0.0.1:{port} (training) and "
                                         f"127.0.0.1:{port + 2} (evaluation)")
