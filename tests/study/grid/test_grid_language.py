"""The grid language: axes, zipped groups, includes/excludes, per-task overrides, base profiles."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from study.errors import GridError
from study.grid import load_grid, parse_grid

HEAD = """\
study: t
tasks: [cartpole_balance, cartpole_swingup]
seeds: 2
train_frames: 8000
"""


def grid(body: str, tmp_path: Path | None = None, name: str = "g.yaml"):
    text = HEAD + textwrap.dedent(body)
    if tmp_path is None:
        return parse_grid(text, "g.yaml")
    path = tmp_path / name
    path.write_text(text)
    return load_grid(path)


def test_product_of_axes():
    g = grid("""
        axes:
          augmentation: [none, pad_crop]
          agent.lr: [0.0001, 0.001]
        """)
    assert len(g.cells) == 4 and len(g.runs) == 4 * 2 * 2
    assert len({r.run_id for r in g.runs}) == 16


def test_zip_groups_values_together():
    g = grid("""
        augmentation: pad_crop
        zip:
          - {augmentation.pad: [2, 4, 8], agent.lr: [0.001, 0.0005, 0.0001]}
        """)
    assert [(c.params["augmentation.pad"], c.params["agent.lr"]) for c in g.cells] == \
        [(2, 0.001), (4, 0.0005), (8, 0.0001)]
    assert {r.config.augmentation["pad"] for r in g.runs} == {2, 4, 8}


def test_zip_lengths_must_match():
    with pytest.raises(GridError, match=r"g.yaml:\d+: zip\[0\]: .*equal lengths"):
        grid("""
            augmentation: pad_crop
            zip:
              - {augmentation.pad: [2, 4], agent.lr: [0.001]}
            """)


def test_exclude_and_include():
    g = grid("""
        axes:
          augmentation.name: [pad_crop, none]
          agent.lr: [0.0001, 0.001]
        exclude:
          - {augmentation.name: none, agent.lr: 0.001}
        include:
          - {augmentation: {name: pad_crop, pad: 8}}
        """)
    labels = [c.label for c in g.cells]
    assert len(labels) == 4 and "augmentation=pad_crop(pad=8)" in labels
    assert not any("none" in lab and "0.001" in lab for lab in labels)


def test_exclude_that_matches_nothing_is_an_error():
    with pytest.raises(GridError, match=r"exclude\[0\]: matches no cell"):
        grid("""
            axes:
              augmentation.name: [pad_crop, none]
            exclude:
              - {augmentation.name: rand_pr}
            """)


def test_per_task_override_applies_to_that_task_only():
    g = grid("""
        axes:
          augmentation: [none, {name: pad_crop, pad: 4}]
        per_task:
          cartpole_swingup: {augmentation.pad: 2, agent.lr: 0.001}
        """)
    by = {(r.config.task, r.config.augmentation["name"]): r.config for r in g.runs}
    assert by["cartpole_swingup", "pad_crop"].augmentation["pad"] == 2
    assert by["cartpole_balance", "pad_crop"].augmentation["pad"] == 4
    assert by["cartpole_swingup", "none"].augmentation == {"name": "none"}  # no 'pad' parameter: unchanged
    assert by["cartpole_swingup", "none"].agent.lr == 0.001
    assert by["cartpole_balance", "none"].agent.lr == 0.0001


def test_per_task_names_a_task_of_the_grid():
    with pytest.raises(GridError, match=r"per_task.walker_walk: task 'walker_walk' is not in this grid's tasks"):
        grid("""
            augmentation: none
            per_task:
              walker_walk: {agent.lr: 0.001}
            """)


def test_base_profile_is_merged_and_overridden(tmp_path):
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "p.yaml").write_text("eval: {every_frames: 1000, episodes: 3}\n"
                                                  "agent: {batch_size: 16, lr: 0.001}\n"
                                                  "launcher: {executor: debug, max_parallel: 3}\n")
    g = grid("""
        base: p
        augmentation: none
        agent: {lr: 0.0003}
        """, tmp_path)
    cfg = g.runs[0].config
    assert (cfg.eval_every_frames, cfg.eval_episodes, cfg.agent.batch_size, cfg.agent.lr) == (1000, 3, 16, 0.0003)
    assert g.launcher.executor == "debug" and g.launcher.max_parallel == 3


def test_error_in_a_profile_names_the_profile(tmp_path):
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "p.yaml").write_text("agent:\n  batch_sise: 16\n")
    with pytest.raises(GridError) as e:
        grid("base: p\naugmentation: none\n", tmp_path)
    assert "profiles/p.yaml:2" in str(e.value) and "batch_size" in str(e.value)


def test_unknown_profile_lists_the_known_ones(tmp_path):
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "known.yaml").write_text("seeds: 3\n")
    with pytest.raises(GridError, match=r"base: no profile 'nope'.*valid: known"):
        grid("base: nope\naugmentation: none\n", tmp_path)


def test_seeds_as_list():
    g = grid("augmentation: none\n").runs
    assert sorted({r.config.seed for r in g}) == [0, 1]
    g2 = parse_grid(HEAD.replace("seeds: 2", "seeds: [3, 7]") + "augmentation: none\n", "g.yaml")
    assert sorted({r.config.seed for r in g2.runs}) == [3, 7]


def test_micro_grid_ids_are_stable():
    # Run ids are part of every database; the language's extensions must not change them. (It changed once, on
    # purpose, when runs got DrQ-v2's per-task settings: cartpole_balance's easy exploration schedule; and again
    # when a run's identity became its resolved configuration alone, without the study's name: schema 4.)
    g = load_grid(Path(__file__).resolve().parents[3] / "grids" / "micro.yaml")
    assert len(g.runs) == 4 and g.runs[0].run_id == "de9d6a738845f65c"
    assert g.runs[0].config.agent.stddev_schedule == "linear(1.0,0.1,100000)"


def test_drqv2_task_settings_lie_under_the_grids_own():
    text = ("study: t\ntasks: [walker_walk, cheetah_run]\nseeds: 1\ntrain_frames: 8000\naugmentation: none\n"
            "agent: {batch_size: 64}\nper_task: {cheetah_run: {agent.nstep: 5}}\n")
    agents = {r.config.task: r.config.agent for r in parse_grid(text, "t.yaml").runs}
    walker, cheetah = agents["walker_walk"], agents["cheetah_run"]
    assert (walker.nstep, walker.batch_size, walker.stddev_schedule) == (1, 64, "linear(1.0,0.1,100000)")
    assert (cheetah.nstep, cheetah.batch_size, cheetah.stddev_schedule) == (5, 64, "linear(1.0,0.1,500000)")


def test_dry_run_prints_counts_and_writes_nothing(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from study import cli

    cli.register_commands()
    monkeypatch.chdir(tmp_path)
    grid_file = Path(__file__).resolve().parents[3] / "grids" / "micro.yaml"
    result = CliRunner().invoke(cli.cli, ["launch", str(grid_file), "--dry-run", "--fps", "100",
                                          "--db", f"sqlite:///{tmp_path / 'x.db'}"])
    assert result.exit_code == 0, result.output
    assert "2 cells x 1 tasks x 2 seeds = 4 runs, 8,000 frames" in result.output
    assert list(tmp_path.iterdir()) == []
