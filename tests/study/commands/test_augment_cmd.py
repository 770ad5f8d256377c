"""``study augment`` and ``study bench augment`` (study/commands/augment.py, study/reports/illustrate.py, agent/augment/bench.py)."""

from __future__ import annotations

import json

import matplotlib
import pytest
from click.testing import CliRunner

from agent.augment.bench import BENCH_SPECS, run_bench
from study.cli import cli, register_commands

matplotlib.use("Agg")
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runner():
    register_commands()
    return CliRunner()


@pytest.fixture(scope="module")
def frame():
    from study.reports.illustrate import render_frame

    return render_frame("cartpole_balance", seed=0, size=32)


def test_augment_writes_a_png_of_a_real_frame(runner, tmp_path):
    out = tmp_path / "pr.png"
    result = runner.invoke(cli, ["augment", "--op", "rand_pr", "--strength", "0:16", "--task", "cartpole_balance",
                                 "--n", "3", "--seed", "0", "--size", "48", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == PNG


def test_augment_takes_params_diversity_and_abbreviations(runner, tmp_path):
    out = tmp_path / "tr.png"
    result = runner.invoke(cli, ["augment", "--op", "Tr", "--strength", "6", "--diversity", "2", "--param", "seed=3",
                                 "--n", "2", "--size", "32", "--one-batch", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == PNG


@pytest.mark.parametrize("task", ["cup_catch", "ball_in_cup_catch"])
def test_augment_takes_the_papers_and_the_suites_task_names_and_prints_the_short_one(runner, tmp_path, task):
    out = tmp_path / "cup.png"
    result = runner.invoke(cli, ["augment", "--op", "pad_crop", "--task", task, "--n", "1", "--size", "32",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == PNG


@pytest.mark.parametrize("args, words", [
    (["--op", "nope"], ["nope", "valid", "rand_pr"]),
    (["--op", "rotate", "--param", "angle=3"], ["angle", "degrees"]),
    (["--op", "none", "--strength", "3"], ["--strength", "none"]),
    (["--op", "rand_pr", "--diversity", "2"], ["--diversity", "pad_resize_hd"]),
    (["--op", "rand_pr", "--strength", "a:b"], ["--strength", "a:b"]),
    (["--op", "pad_crop", "--task", "cup_catsh"], ["cup_catsh", "valid", "cup_catch"]),
])
def test_augment_reports_bad_options(runner, tmp_path, args, words):
    result = runner.invoke(cli, ["augment", *args, "--n", "1", "--size", "16", "--out", str(tmp_path / "x.png")])
    assert result.exit_code != 0
    message = result.output + str(result.exception)
    for word in words:
        assert word in message


def test_augment_lists_every_op_with_its_parameters(runner):
    from agent.augment import AUGMENTATIONS

    result = runner.invoke(cli, ["augment", "--list"])
    assert result.exit_code == 0, result.output
    for name in AUGMENTATIONS:
        assert f"\n{name}" in "\n" + result.output
    assert "rand_pr (PR)" in result.output and "diversity = None" in result.output
    assert runner.invoke(cli, ["augment", "--op", "rand_pr"]).exit_code != 0  # --out is needed


def test_every_option_has_help(runner):
    from study.commands.augment import augment_command, bench_augment_command

    for command in (augment_command, bench_augment_command):
        assert command.help
        for param in command.params:
            assert getattr(param, "help", None), f"{command.name} {param.name}"


def test_draw_augmentations_on_a_figure_and_on_axes(frame):
    import matplotlib.pyplot as plt
    import torch

    from agent.augment import build
    from study.reports.illustrate import augment_samples, draw_augmentations

    op = build({"name": "crop_shift_hd", "strength": 8, "diversity": 2})
    fig = plt.figure()
    axes = draw_augmentations(fig, frame, op, 4, torch.Generator().manual_seed(0), title="t")
    assert len(axes) == 5
    fig2, row = plt.subplots(1, 3)
    assert len(draw_augmentations(row, frame, op, 2, torch.Generator())) == 3
    plt.close("all")
    samples = augment_samples(frame, op, 64, torch.Generator().manual_seed(0), one_batch=True)
    assert samples.shape == (64, 32, 32, 3) and samples.dtype.name == "uint8"
    assert len({s.tobytes() for s in samples}) == 2  # D = 2 on a real frame


def test_bench_json_at_tiny_sizes(runner):
    result = runner.invoke(cli, ["bench", "augment", "--batch", "4", "--repeats", "1", "--frame", "3,12,12",
                                 "--op", "pad_crop", "--op", "rand_pr", "--op", "cycling", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)  # progress lines go to stderr
    assert [(r["op"], r["dtype"]) for r in rows] == [(o, d) for d in ("uint8", "float32")
                                                      for o in ("pad_crop", "rand_pr", "cycling")]
    for r in rows:
        assert r["ms"] > 0 and r["naive_ms"] > 0 and r["yardstick_ms"] > 0
        assert r["vs_yardstick"] == pytest.approx(r["ms"] / r["yardstick_ms"])
        assert r["speedup"] == pytest.approx(r["naive_ms"] / r["ms"])


def test_bench_says_which_kernels_and_memory_it_timed(runner):
    from agent import memory
    from agent.augment import native

    args = ["bench", "augment", "--batch", "20", "--repeats", "1", "--frame", "3,12,12", "--op", "rand_pr", "--no-naive",
            "--dtype", "uint8", "--json"]
    torch_rows = json.loads(runner.invoke(cli, [*args, "--kernels", "torch", "--reuse-memory"]).stdout)
    assert [(r["kernels"], r["memory"]) for r in torch_rows] == [("torch", "reused")]
    rows = json.loads(runner.invoke(cli, args).stdout)
    assert [(r["kernels"], r["memory"]) for r in rows] == [(native.status()["kernels"], "glibc")]
    assert native.is_enabled() and memory.reuse_freed_cpu_memory(False)  # both put back


def test_bench_table_and_every_entry_runs(runner):
    rows = run_bench((3,), repeats=1, dtypes=("uint8",), frame=(3, 10, 10))
    assert [r["op"] for r in rows] == list(BENCH_SPECS)
    result = runner.invoke(cli, ["bench", "augment", "--batch", "2", "--repeats", "1", "--frame", "3,10,10",
                                 "--op", "rotate", "--no-naive"])
    assert result.exit_code == 0, result.output
    assert "rotate" in result.output and "yardstick" in result.output
