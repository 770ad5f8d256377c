import hashlib
import json
from pathlib import Path

import pytest

from agent.config import AgentConfig
from study.errors import GridError
from study.grid import load_grid, parse_grid

ROOT = Path(__file__).resolve().parents[3]
MICRO = (ROOT / "grids" / "micro.yaml").read_text()


def test_micro_grid_cells_and_runs():
    grid = load_grid(ROOT / "grids" / "micro.yaml")
    assert grid.name == "micro"
    assert [c.label for c in grid.cells] == ["augmentation=none", "augmentation=pad_crop"]
    assert len(grid.runs) == 4 and len({r.run_id for r in grid.runs}) == 4
    run = grid.runs[-1].config
    assert run.augmentation["name"] == "pad_crop" and run.augmentation["pad"] == 4
    assert run.agent.batch_size == 16 and run.agent.lr == AgentConfig().lr  # overrides only where named
    assert run.train_frames == 2000 and run.eval_episodes == 1


def test_run_ids_are_stable_and_depend_on_the_config():
    a, b = parse_grid(MICRO, "a.yaml"), parse_grid(MICRO, "b.yaml")
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs]  # not on the file's path
    c = parse_grid(MICRO.replace("batch_size: 16", "batch_size: 64"), "c.yaml")
    assert not {r.run_id for r in a.runs} & {r.run_id for r in c.runs}
    # Spelling a default explicitly resolves to the same run.
    d = parse_grid(MICRO.replace("{name: pad_crop, pad: 4}", "pad_crop"), "d.yaml")
    assert [r.run_id for r in a.runs] == [r.run_id for r in d.runs]


def test_a_run_id_is_sixteen_hex_digits_of_the_sha256_of_its_canonical_config():
    """The identity the database, the run folders and the journals share: the first 16 hex digits of the SHA-256
    of ``{"config": ...}`` as compact JSON with sorted keys (computed here with hashlib, not with our digest)."""
    for run in parse_grid(MICRO, "micro.yaml").runs:
        canonical = json.dumps({"config": run.config.to_dict()}, sort_keys=True, separators=(",", ":"))
        assert run.run_id == hashlib.sha256(canonical.encode()).hexdigest()[:16]
        assert len(run.run_id) == 16 and set(run.run_id) <= set("0123456789abcdef")


@pytest.mark.parametrize("change, key, valid", [
    (("batch_size: 16", "batchsize: 16"), "agent.batchsize", "batch_size"),
    (("{name: pad_crop, pad: 4}", "{name: padcrop}"), "axes.augmentation[1].name", "pad_crop"),
    (("{name: pad_crop, pad: 4}", "{name: pad_crop, pads: 4}"), "axes.augmentation[1]", "valid: pad"),
    (("tasks: [cartpole_balance]", "tasks: [cartpole_balanse]"), "tasks[0]", "cartpole_balance"),
    (("seeds: 2", "seeds: two"), "seeds", "a count"),
    (("train_frames: 2000", "train_frames: 2e3"), "train_frames", "must be int"),
    (("executor: local", "executor: kubernetes"), "launcher.executor", "debug, local, slurm"),
    (("study: micro", "study: micro\nseed: 3"), "seed", "seeds"),
    (("  episodes: 1", "  episodes: 1\n  every: 3"), "eval.every", "every_frames"),
    (("axes:", "axes:\n  agent.batchsize: [1]\n"), "axes.agent.batchsize", "agent.batch_size"),
])
def test_mistakes_name_file_line_key_and_valid_values(change, key, valid):
    with pytest.raises(GridError) as e:
        parse_grid(MICRO.replace(*change), "grids/bad.yaml")
    message = str(e.value)
    assert message.startswith("grids/bad.yaml:") and key in message and valid in message
    assert e.value.line is not None


def test_missing_required_key():
    with pytest.raises(GridError, match="study"):
        parse_grid("tasks: [cartpole_balance]\nseeds: 1\ntrain_frames: 10\n", "x.yaml")


def test_invalid_yaml_is_a_grid_error():
    with pytest.raises(GridError, match="not valid YAML"):
        parse_grid("study: [unclosed\n", "x.yaml")


def test_a_grid_takes_the_suites_task_names_as_the_papers_short_names():
    """One vocabulary: ``ball_in_cup_catch`` (the suite's) is ``cup_catch`` (the paper's and DrQ-v2's), in tasks and
    per_task, with DrQ-v2's settings for it and the same run ids; both in one grid are one task listed twice."""
    grid = parse_grid(MICRO.replace("[cartpole_balance]", "[cup_catch]"), "x.yaml")
    suite = parse_grid(MICRO.replace("[cartpole_balance]", "[ball_in_cup_catch]")
                       + "per_task:\n  ball_in_cup_catch: {agent.nstep: 3}\n", "x.yaml")
    assert {r.config.task for r in suite.runs} == {"cup_catch"} and suite.tasks == ("cup_catch",)
    assert [r.run_id for r in suite.runs] == [r.run_id for r in grid.runs]
    assert {r.config.agent.stddev_schedule for r in suite.runs} == {"linear(1.0,0.1,100000)"}  # DrQ-v2: easy
    with pytest.raises(GridError, match="lists a task twice"):
        parse_grid(MICRO.replace("[cartpole_balance]", "[cup_catch, ball_in_cup_catch]"), "x.yaml")


def test_axes_product_and_seed_list():
    text = MICRO.replace("seeds: 2", "seeds: [3, 5]").replace("axes:", "axes:\n  agent.nstep: [1, 3]")
    grid = parse_grid(text, "x.yaml")
    assert len(grid.cells) == 4 and grid.seeds == (3, 5)
    assert {r.config.agent.nstep for r in grid.runs} == {1, 3}
