"""docs/your-augmentation.md as a user runs it: its files written from its code blocks (```lang file=PATH) into an
empty folder outside the package, then its commands (``$ study ...`` lines of its console blocks), in order.

The commands run in one fresh process (the plugin registers its ops there, never in this one), each through the
CLI's own entry point, so a refused command is its exit code and its one line. A launch that would train gets
``--executor simulate`` (planted results in seconds: the tutorial says so)."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys

import yaml

from tests.conftest import ROOT

DOC = ROOT / "docs" / "your-augmentation.md"
FILE_BLOCK = re.compile(r"^```\w+ file=(\S+)\n(.*?)^```$", re.S | re.M)
CONSOLE_BLOCK = re.compile(r"^```console\n(.*?)^```$", re.S | re.M)
DRIVER = """
import json, sys
from study import cli
codes = []
for argv in json.loads(sys.argv[1]):
    print("$", " ".join(argv), flush=True)
    sys.argv = ["study", *argv]
    try:
        cli.main()
        codes.append(0)
    except SystemExit as e:
        codes.append(e.code or 0)
print("codes", json.dumps(codes), flush=True)
"""


def files_and_commands() -> tuple[dict[str, str], list[list[str]]]:
    text = DOC.read_text()
    files = {path: body for path, body in FILE_BLOCK.findall(text)}
    commands = [shlex.split(line[2:]) for block in CONSOLE_BLOCK.findall(text) for line in block.splitlines()
                if line.startswith("$ ")]
    return files, commands


def test_the_tutorials_grid_holds_the_rethinking_setting_and_the_papers_hardness_levels():
    files, _ = files_and_commands()
    grid = yaml.safe_load(files["stripe.yaml"])
    profile = yaml.safe_load((ROOT / "grids" / "profiles" / "rethinking.yaml").read_text())
    for key in ("tasks", "seeds", "train_frames", "eval"):
        assert grid[key] == profile[key], key
    hardness = yaml.safe_load((ROOT / "grids" / "hardness.yaml").read_text())
    assert grid["axes"]["augmentation.rows"] == hardness["axes"]["augmentation.strength"]


def test_the_tutorials_commands_run_and_give_its_figures(tmp_path, subprocess_env):
    files, commands = files_and_commands()
    for path, body in files.items():
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(body)
    assert [c[0] for c in commands] == ["study"] * len(commands)
    argvs = [c[1:] + (["--executor", "simulate"] if c[1] == "launch" and "--dry-run" not in c else [])
             for c in commands]
    done = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(argvs)], cwd=tmp_path, env=subprocess_env,
                          capture_output=True, text=True, timeout=600)
    output = done.stdout + done.stderr
    codes = json.loads(output.split("codes ", 1)[1].splitlines()[0])
    assert codes == [0] * len(argvs), output
    assert "270 runs" in output  # the dry run of the paper-scale grid
    for png in ("stripe.png", "stripe_hd.png", "reports/stripe_micro/hardness.png",
                "reports/stripe_micro/learning_curves.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG", png
    assert "augmentation.name=stripe, augmentation.rows=12" in (tmp_path / "reports/stripe_micro/final_returns.md").read_text()
    for claim in ("over-none", "over-padcrop", "hardness"):  # the claims the tutorial names, on the micro study
        assert f"| yours:stripe_micro:stripe:{claim} |" in output, claim
