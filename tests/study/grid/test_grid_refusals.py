"""The grid reader's refusals at their edges (study/grid/: syntax, settings, axes), in-process on small texts: the
line of a mistake, what a probe and a zipped group may say, how many cells a grid may hold."""

from __future__ import annotations

import pytest

from study.errors import GridError
from study.grid import axes, parse_grid, yamlsource

HEAD = """\
study: edges
tasks: [cartpole_balance]
seeds: 1
train_frames: 8000
eval: {every_frames: 1000, episodes: 2}
"""
TWO_CELLS = HEAD + "axes:\n  augmentation: [none, pad_crop]\n"


def refusal(text: str) -> GridError:
    with pytest.raises(GridError) as refused:
        parse_grid(text, "g.yaml")
    return refused.value


@pytest.mark.parametrize(("text", "line", "problem"), [
    ("study: a\ntasks: [cartpole_balance]\nseeds: 2: 3\ntrain_frames: 1000\n", 3,
     "mapping values are not allowed here (column 9)"),
    ("study: a\ntasks: [cartpole_balance\nseeds: 1\n", 3,
     "expected ',' or ']', but got ':' (column 6) while parsing a flow sequence that starts at line 2, column 8"),
    ("study: a\n\ttasks: [cartpole_balance]\n", 2, "found character '\\t' that cannot start any token (column 1)"),
    ("study: 'a\ntasks: [cartpole_balance]\n", 3,
     "found unexpected end of stream (column 1) while scanning a quoted scalar that starts at line 1, column 8"),
])
def test_text_that_is_not_yaml_is_refused_in_one_line_at_the_line_and_column_of_the_mistake(text, line, problem):
    """PyYAML's own text spans lines (each place quoted, a caret under it): the refusal is one line."""
    e = refusal(text)
    assert (e.line, str(e)) == (line, f"g.yaml:{line}: yaml: not valid YAML: {problem}")


@pytest.mark.parametrize(("key", "line"), [
    ("launcher.gpus[5]", 3),  # an item the list lacks: the list's line, not its section's
    ("launcher.gpus[1][0]", 5),  # under an item: the item's
    ("launcher.gpus[1].id", 5),
    ("launcher.cpus", 1),  # a key the section lacks: the section's
    ("augmentation.pad", None),  # nothing of it written
])
def test_a_key_the_text_does_not_write_is_placed_at_the_deepest_line_of_its_path_it_does(key, line):
    doc = yamlsource.load("launcher:\n  executor: local\n  gpus:\n    - 0\n    - 1\n", "g.yaml")
    assert doc.line(key) == line


def test_a_probe_of_one_episode_is_read():
    grid = parse_grid(TWO_CELLS + "probe: {episodes: 1, include: [{augmentation: pad_crop}]}\n", "g.yaml")
    assert grid.probe.episodes == 1 and [a["name"] for a in grid.probe.augmentations] == ["pad_crop"]


def test_a_probe_that_varies_anything_but_the_augmentation_is_refused_naming_that_axis():
    e = refusal(TWO_CELLS + "probe: {episodes: 2, axes: {agent.lr: [0.1, 0.2]}}\n")
    assert (e.key, e.line) == ("probe.axes.agent.lr", 8) and "a probe varies only the augmentation" in str(e)


def test_a_zipped_group_that_lists_one_combination_twice_is_refused():
    e = refusal(TWO_CELLS + "zip:\n  - {agent.lr: [0.1, 0.2, 0.1], agent.batch_size: [8, 16, 8]}\n")
    assert (e.key, e.line) == ("zip[0]", 9) and "lists the same combination twice" in str(e)
    assert len(parse_grid(TWO_CELLS + "zip:\n  - {agent.lr: [0.1, 0.1], agent.batch_size: [8, 16]}\n",
                          "g.yaml").cells) == 4  # a value repeated in another combination is not a repeat


@pytest.mark.parametrize(("values", "refused"), [(6, False), (7, True)])
def test_a_grid_may_make_as_many_cells_as_it_may_hold_runs_and_not_one_more(monkeypatch, values, refused):
    """The limit lowered to 6 for the test: at the real 100,000 the product takes 9 s to build; the rule is the
    same comparison."""
    monkeypatch.setattr(axes, "MAX_RUNS", 6)
    lrs = ", ".join(f"0.{i + 1}" for i in range(values))
    text = HEAD + f"augmentation: none\naxes:\n  agent.lr: [{lrs}]\n"
    if refused:
        assert "the axes make 7 cells; a grid holds at most 6 runs" in str(refusal(text))
    else:
        assert len(parse_grid(text, "g.yaml").cells) == 6


def test_an_empty_include_is_refused():
    e = refusal(HEAD + "augmentation: none\ninclude: []\n")
    assert e.key == "include" and "must be a non-empty list of cells" in str(e)


def test_a_task_overridden_under_its_short_and_its_suite_name_is_refused():
    text = HEAD.replace("cartpole_balance", "cup_catch") + (
        "augmentation: none\nper_task:\n  cup_catch: {agent.lr: 0.1}\n  ball_in_cup_catch: {agent.lr: 0.2}\n")
    e = refusal(text)
    assert e.key == "per_task.ball_in_cup_catch" and "overrides task cup_catch twice" in str(e)


def test_a_grid_whose_cells_set_no_augmentation_is_refused():
    e = refusal(HEAD + "axes:\n  agent.lr: [0.1]\n")
    assert (e.key, e.line) == ("axes", 6) and "no augmentation: give an 'augmentation' axis" in str(e)


def test_two_cells_that_resolve_to_the_same_run_are_refused_naming_both():
    """An axis value equal to the default and an include that leaves it at the default: one run, two cells."""
    text = HEAD + "augmentation: none\naxes:\n  agent.lr: [0.0001, 0.5]\ninclude:\n  - {agent.batch_size: 256}\n"
    e = refusal(text)
    assert e.key == "axes" and "cells agent.lr=0.0001 and agent.batch_size=256 resolve to the same run" in str(e)


@pytest.mark.parametrize(("seeds", "refused"), [(3, False), (4, True)])
def test_a_grid_may_hold_as_many_runs_as_cells_times_tasks_times_seeds_and_not_one_more(monkeypatch, seeds, refused):
    """The limit lowered to 6 for the test (at the real 100,000 the runs take seconds to build): 2 cells x 1 task x
    3 seeds is at it, 4 seeds past it."""
    from study.grid import assemble

    monkeypatch.setattr(assemble, "MAX_RUNS", 6)
    text = TWO_CELLS.replace("seeds: 1", f"seeds: {seeds}")
    if refused:
        e = refusal(text)
        assert e.key == "seeds" and "2 cells x 1 tasks x 4 seeds is more than the 6 runs a grid may hold" in str(e)
    else:
        assert len(parse_grid(text, "g.yaml").runs) == 6
