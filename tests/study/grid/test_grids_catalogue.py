"""Every grid in grids/ loads and has the paper's counts; a catalogue of grid mistakes, each a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest

from agent import augment
from study.grid import load_grid, parse_grid

GRIDS = Path(__file__).resolve().parents[3] / "grids"
PAPER_OPS = ("none", "pad_crop", "rand_pr", "pad_resize_hd", "crop_shift_hd", "translate_hd", "rotate", "cutout",
             "color_jitter", "composing", "sampling", "mixing", "cycling")
ALL_OPS = all(op in augment.AUGMENTATIONS for op in PAPER_OPS)

# grid -> (cells, tasks, seeds, runs, train frames per run)
PAPER_COUNTS = {
    "micro": (2, 1, 2, 4, 2000),
    "motivation": (2, 4, 10, 80, 1_500_000),
    "hardness": (31, 3, 10, 930, 500_000),  # 3 ops x 2 fixed diversities x 5 strengths + w/o DA
    "strength": (31, 3, 10, 930, 500_000),  # 3 ops x 2 fixed spatial diversities x 5 strength ranges + w/o DA
    "spatial": (42, 3, 10, 1260, 500_000),
    "fusion": (51, 1, 10, 510, 1_500_000),
    "dmc": (3, 12, 10, 360, 1_500_000),  # the paper's Table 1 columns: PadCrop, Rand PR, CycAug
    "dmc_without_da": (1, 12, 10, 120, 1_500_000),  # opt-in: Table 1's w/o DA (ours) column
    "stability": (4, 1, 10, 40, 1_500_000),
    "scalability": (9, 1, 10, 90, 1_500_000),
    "hardness_probe": (1, 1, 10, 10, 500_000),
    "carla": (4, 4, 5, 80, 800_000),  # 4 methods x 4 weathers x 5 seeds, 200k agent steps x action repeat 4
    "fidelity": (1, 1, 3, 3, 60_000),  # not the paper's: our DrQ-v2 against the published curve (GPU proof)
}


def test_every_grid_file_is_in_the_table():
    assert sorted(p.stem for p in GRIDS.glob("*.yaml")) == sorted(PAPER_COUNTS)


@pytest.mark.parametrize("name", ["micro", "motivation"])
def test_grids_of_the_base_operations(name):
    cells, tasks, seeds, runs, frames = PAPER_COUNTS[name]
    g = load_grid(GRIDS / f"{name}.yaml")
    assert (len(g.cells), len(g.tasks), len(g.seeds), len(g.runs)) == (cells, tasks, seeds, runs)
    assert {r.config.train_frames for r in g.runs} == {frames}


@pytest.mark.skipif(not ALL_OPS, reason="needs every operation of the augmentation library (agent/augment/): "
                                        f"missing {[op for op in PAPER_OPS if op not in augment.AUGMENTATIONS]}")
@pytest.mark.parametrize("name", sorted(PAPER_COUNTS))
def test_paper_grid_counts(name):
    cells, tasks, seeds, runs, frames = PAPER_COUNTS[name]
    g = load_grid(GRIDS / f"{name}.yaml")
    assert (len(g.cells), len(g.tasks), len(g.seeds), len(g.runs)) == (cells, tasks, seeds, runs)
    assert {r.config.train_frames for r in g.runs} == {frames}
    assert len({r.run_id for r in g.runs}) == runs
    if name == "dmc":
        intervals = {r.config.task: r.config.augmentation["interval_steps"] for r in g.runs
                     if r.config.augmentation["name"] == "cycling"}
        assert {t for t, v in intervals.items() if v == 200_000} == {"quadruped_walk", "quadruped_run", "hopper_hop"}
        assert {v for t, v in intervals.items()} == {100_000, 200_000}
    if name == "fusion":
        schemes = [c.params.get("augmentation.name", "single") for c in g.cells]
        assert {s: schemes.count(s) for s in set(schemes)} == {"composing": 15, "sampling": 15, "mixing": 15,
                                                                "single": 6}
    if name == "strength":  # every op x range at Spatial D inf and 4 (Finding 2's qualifier), and the gray line
        cells = {(a["name"], a.get("diversity"), tuple(a.get("strength", ()))) for a in
                 (r.config.augmentation for r in g.runs)}
        assert {d for _, d, _ in cells} == {None, 4} and len(cells) == 31 and ("none", None, ()) in cells
        assert all(a.get("seed", None) is None for a in (r.config.augmentation for r in g.runs))  # banks per run
    if name == "dmc":
        assert "none" not in {r.config.augmentation["name"] for r in g.runs}  # the paper's Table 1 has no w/o DA
    if name == "hardness_probe":
        assert g.probe is not None and len(g.probe.augmentations) == 20


# Runs the paper's studies share: a run's identity is its resolved configuration, so a run two grids
# describe alike is one run, trained once (the motivation figure's 80 runs are all dmc runs).
SHARED = {("motivation", "dmc"): 40, ("motivation", "dmc_without_da"): 40, ("fusion", "dmc"): 20,
          ("scalability", "dmc"): 10, ("hardness", "spatial"): 450, ("hardness", "strength"): 30,
          ("motivation", "fusion"): 10}


def test_the_paper_grids_hold_3827_distinct_runs():
    ids = {p.stem: [r.run_id for r in load_grid(p).runs] for p in sorted(GRIDS.glob("*.yaml"))}
    every = [i for grid in ids.values() for i in grid]
    # carla's 80 runs share none (other tasks); fidelity's 3 none (no other grid runs 60k frames)
    assert (len(every), len(set(every))) == (4417, 3827)
    paper = [i for name, grid in ids.items() if name != "dmc_without_da" for i in grid]  # without the opt-in
    assert (len(paper), len(set(paper))) == (4297, 3747)


@pytest.mark.skipif(not ALL_OPS, reason="needs every operation of the augmentation library")
@pytest.mark.parametrize("pair", sorted(SHARED))
def test_runs_shared_across_the_paper_grids(pair):
    a, b = (load_grid(GRIDS / f"{name}.yaml") for name in pair)
    assert len({r.run_id for r in a.runs} & {r.run_id for r in b.runs}) == SHARED[pair]


# -- a catalogue of grid mistakes: each gives one clear error naming the file, line, key (and what is allowed),
#    and nothing is written -------------------------------------------------------------------------------
OK = """\
study: cat
tasks: [cartpole_balance]
seeds: 2
train_frames: 8000
eval: {every_frames: 1000, episodes: 2}
axes:
  augmentation: [none, {name: pad_crop, pad: 4}]
"""


def _edit(old: str, new: str) -> str:
    assert old in OK, old
    return OK.replace(old, new)


# name -> (grid text, key named in the error, fragment of the message: what is allowed or what is wrong)
MISTAKES = {
    "unknown top-level key": (OK + "sedes: 3\n", "sedes", "valid: adaptive, agent, augmentation, axes, base"),
    "missing required key": (_edit("tasks: [cartpole_balance]\n", ""), "tasks", "a grid needs: study, tasks"),
    "bad study name": (_edit("study: cat", "study: my study!"), "study", "letters, digits"),
    "tasks not a list": (_edit("[cartpole_balance]", "cartpole_balance"), "tasks", "non-empty list"),
    "unknown task": (_edit("[cartpole_balance]", "[cartpole_balanse]"), "tasks[0]", "valid: acrobot_swingup"),
    "task twice": (_edit("[cartpole_balance]", "[cartpole_balance, cartpole_balance]"), "tasks", "twice"),
    "zero seeds": (_edit("seeds: 2", "seeds: 0"), "seeds", ">= 1"),
    "negative seed": (_edit("seeds: 2", "seeds: [1, -2]"), "seeds", "integers >= 0"),
    "seed twice": (_edit("seeds: 2", "seeds: [1, 1]"), "seeds", "twice"),
    "frames as text": (_edit("train_frames: 8000", "train_frames: 2k"), "train_frames", "must be int"),
    "zero frames": (_edit("train_frames: 8000", "train_frames: 0"), "train_frames", "must be in [1, "),
    "unknown eval key": (_edit("every_frames: 1000", "every: 1000"), "eval.every", "valid: episodes, every_frames"),
    "zero eval episodes": (_edit("episodes: 2", "episodes: 0"), "eval.episodes", "must be in [1, 100]"),
    "unknown agent field": (OK + "agent: {lr_rate: 0.1}\n", "agent.lr_rate", "valid: batch_size"),
    "agent field of the wrong type": (OK + "agent: {batch_size: 3.5}\n", "agent.batch_size", "must be int"),
    "negative learning rate": (OK + "agent: {lr: -0.1}\n", "agent.lr", ">= 0"),
    "unparsable stddev schedule": (OK + "agent: {stddev_schedule: 'lin(1,0)'}\n", "agent.stddev_schedule",
                                   "linear(init,final,duration_steps)"),
    "unknown env field": (OK + "env: {frame_skip: 4}\n", "env.frame_skip", "valid: action_repeat"),
    "unknown augmentation": (_edit("none, {name", "nothing, {name"), "axes.augmentation[0].name",
                             "unknown augmentation 'nothing'; valid:"),
    "unknown augmentation parameter": (_edit("pad: 4", "padd: 4"), "axes.augmentation[1]", "valid: pad"),
    "bad augmentation parameter": (_edit("pad: 4", "pad: -4"), "axes.augmentation[1]",
                                   "pad_crop: pad must"),
    "pad past any image": (_edit("pad: 4", "pad: 100000000"), "axes.augmentation[1]", "and <= 512; got 100000000"),
    "no augmentation": (_edit("axes:\n  augmentation: [none, {name: pad_crop, pad: 4}]\n", "axes: {agent.lr: [0.1]}\n"),
                        "axes", "no augmentation"),
    "unknown axis": (OK + "  agent.lrr: [0.1, 0.2]\n", "axes.agent.lrr", "valid: augmentation"),
    "axis not a list": (OK + "  agent.lr: 0.1\n", "axes.agent.lr", "non-empty list"),
    "axis value twice": (OK + "  agent.lr: [0.1, 0.1]\n", "axes.agent.lr", "twice"),
    "zip of unequal lengths": (OK + "zip:\n  - {agent.lr: [0.1, 0.2], agent.batch_size: [8]}\n", "zip[0]",
                               "equal lengths"),
    "zip of one axis": (OK + "zip:\n  - {agent.lr: [0.1, 0.2]}\n", "zip[0]", "at least two axes"),
    "axis in axes and zip": (OK + "zip:\n  - {augmentation: [none, pad_crop], agent.lr: [0.1, 0.2]}\n",
                             "zip[0].augmentation", "given twice"),
    "exclude names no axis": (OK + "exclude:\n  - {agent.lr: 0.1}\n", "exclude[0].agent.lr", "axes: augmentation"),
    "exclude matches nothing": (OK + "exclude:\n  - {augmentation: rotate_not}\n", "exclude[0].augmentation.name",
                                "unknown augmentation 'rotate_not'; valid:"),
    "include of an unknown axis": (OK + "include:\n  - {agent.lrr: 0.1}\n", "include[0].agent.lrr",
                                   "valid: augmentation"),
    "per-task override of another task": (OK + "per_task:\n  walker_walk: {agent.lr: 0.1}\n",
                                          "per_task.walker_walk", "valid: cartpole_balance"),
    "per-task override of a whole augmentation": (OK + "per_task:\n  cartpole_balance: {augmentation: none}\n",
                                                  "per_task.cartpole_balance.augmentation", "augmentation.<param>"),
    "unknown base profile": ("base: nope\n" + OK, "base", "no profile 'nope'"),
    "unknown executor": (OK + "launcher: {executor: kubernetes}\n", "launcher.executor",
                         "valid: debug, local, slurm"),
    "unknown launcher key": (OK + "launcher: {gpus: 1}\n", "launcher.gpus", "valid: array_parallelism"),
    "sbatch options not a mapping": (OK + "launcher: {sbatch: [--qos=high]}\n", "launcher.sbatch",
                                     "mapping option -> value"),
    "unknown speed setting": (OK + "launcher: {speed: {turbo: true}}\n", "launcher.speed.turbo",
                              "valid: amp, channels_last"),
    "speed setting of the wrong type": (OK + "launcher: {speed: {compile: 1}}\n", "launcher.speed.compile",
                                        "must be bool"),
    "unknown mixed-precision mode": (OK + "launcher: {speed: {amp: fp8}}\n", "launcher.speed",
                                     "valid: off, bf16"),
    "probe without episodes": (OK + "probe: {include: [{augmentation: pad_crop}]}\n", "probe.episodes",
                               "integer > 0"),
    "not YAML": (OK + "axes: [unclosed\n", "yaml", "not valid YAML"),
    # degenerate values are refused where they are written, before anything is registered
    "zero batch size": (OK + "agent: {batch_size: 0}\n", "agent.batch_size", "must be in [1, "),
    "zero action repeat": (OK + "env: {action_repeat: 0}\n", "env.action_repeat", "must be in [1, "),
    "tiny frames": (OK + "env: {image_size: 0}\n", "env.image_size", "must be in [16, "),
    "zero replay": (OK + "agent: {replay_capacity: 0}\n", "agent.replay_capacity", "must be in [1, "),
    "zero update interval": (OK + "agent: {update_every_steps: 0}\n", "agent.update_every_steps", "must be in [1, "),
    "zero n-step": (OK + "agent: {nstep: 0}\n", "agent.nstep", "must be in [1, "),
    "zero hidden width": (OK + "agent: {hidden_dim: 0}\n", "agent.hidden_dim", "must be in [1, "),
    "zero frame stack": (OK + "env: {frame_stack: 0}\n", "env.frame_stack", "must be in [1, "),
    "discount above one": (OK + "agent: {discount: 1.5}\n", "agent.discount", "must be in [0, 1]"),
    "axis of zero frames": (OK + "  train_frames: [0, 1000]\n", "axes.train_frames[0]", "must be in [1, "),
    "per-task zero batch": (OK + "per_task:\n  cartpole_balance: {agent.batch_size: 0}\n",
                            "per_task.cartpole_balance.agent.batch_size", "must be in [1, "),
    "too many evaluation episodes": (_edit("episodes: 2", "episodes: 100000"), "eval.episodes", "must be in [1, 100]"),
    "seed too large for the database": (_edit("seeds: 2", "seeds: [99999999999999999999]"), "seeds", "2147483647"),
    "a billion seeds": (_edit("seeds: 2", "seeds: 1000000000"), "seeds", "at most"),
    "study name too long": (_edit("study: cat", "study: " + "c" * 300), "study", "1 to 100 ASCII letters"),
    # part 6: small inputs, big costs
    "duplicate key": (OK + "train_frames: 3000\n", "train_frames", "given twice (lines 4 and 8)"),
    "alias": ("x: &a [1, 2]\n" + OK + "seeds: *a\n", "yaml", "aliases"),
    "alias bomb": ('a: &a ["x","x","x","x","x","x","x","x","x"]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n'
                   'c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n' + OK, "yaml", "aliases"),
    "self-referencing alias": ("x: &a [*a]\n" + OK, "yaml", "aliases"),
    "huge file": (OK + "# " + "x" * 1_100_000 + "\n", "file", "larger than"),
}


REAL_LAUNCH_CASE = "missing required key"


def test_numbers_written_as_people_write_them_are_accepted():
    # YAML 1.1 reads 1e-4 (no dot) as a string; a grid means the number
    g = parse_grid(OK + "agent: {lr: 1e-4, discount: 9.9e-1}\n", "ok.yaml")
    assert {r.config.agent.lr for r in g.runs} == {1e-4} and {r.config.agent.discount for r in g.runs} == {0.99}


@pytest.mark.parametrize("name", sorted(MISTAKES))
def test_mistake_gives_a_clear_error_and_writes_nothing(name, tmp_path, monkeypatch):
    from click.testing import CliRunner

    from study import cli
    from study.errors import GridError

    text, key, fragment = MISTAKES[name]
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "dmc_defaults.yaml").write_text("seeds: 3\n")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    monkeypatch.chdir(tmp_path)
    cli.register_commands()
    # The grid is read, and refused, before launch or --dry-run part ways; --dry-run is what a broken refusal
    # costs nothing with (a real launch would train the grid's four runs). One case, whose grid could not be
    # launched even if accepted, shows a real launch refusing before it writes anything.
    dry_run = [] if name == REAL_LAUNCH_CASE else ["--dry-run"]
    result = CliRunner().invoke(cli.cli, ["launch", str(path), "--db", f"sqlite:///{tmp_path / 'study.db'}",
                                          "--run-root", str(tmp_path / "runs"), *dry_run])
    error = result.exception
    assert isinstance(error, GridError), (result.output, error)
    message = str(error)
    assert message.startswith(str(path)), message
    assert error.key == key, message
    assert fragment in message, message
    if fragment.endswith("valid:"):
        assert "pad_crop" in message.partition("valid:")[2], message  # the allowed values are listed
    if key in ("sedes", "study", "seeds", "train_frames", "agent.lr_rate", "launcher.executor", "tasks[0]"):
        assert error.line is not None and f"{path}:{error.line}:" in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "profiles"]  # nothing written


def _refusal(text: str):
    from study.errors import GridError

    with pytest.raises(GridError) as refused:
        parse_grid(text, "bad.yaml")
    return refused.value


def test_an_alias_is_refused_at_the_line_that_uses_it():
    text = "x: &a [1, 2]\n" + OK + "seeds: *a\n"
    error = _refusal(text)
    assert (error.key, error.line) == ("yaml", text.splitlines().index("seeds: *a") + 1), str(error)


def test_a_grid_nested_too_deeply_is_a_one_line_refusal_not_a_recursion_error():
    error = _refusal(OK + "include: " + "[" * 1000 + "]" * 1000 + "\n")
    assert (error.key, str(error)) == ("yaml", "bad.yaml: yaml: nested too deeply")


def test_a_key_inside_a_list_item_is_placed_at_the_item_it_belongs_to():
    """A message about a key the file does not write (a default's, a member's) names the line of the nearest
    enclosing key or list item that it does write."""
    from study.grid.syntax import parse_yaml

    text = "eval: {every_frames: 1000, episodes: 2}\naxes:\n  augmentation:\n    - none\n    - name: pad_crop\n      pad: 4\n"
    doc = parse_yaml(text, "ok.yaml")
    assert doc.line("axes.augmentation[1].pad") == 6  # written: its own line
    assert doc.line("axes.augmentation[1].strength_per_sample") == 5  # the item's
    assert doc.line("eval.seed") == 1  # the mapping's
    assert doc.line("nowhere") is None
