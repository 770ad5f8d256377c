"""The README's quickstart and command table stay true."""

import re
import shlex

from study.cli import _register, cli
from tests.conftest import ROOT

_register()
README = (ROOT / "README.md").read_text()


def quickstart_blocks() -> list[str]:
    m = re.search(r"^#+ .*quick\s*-?start.*$", README, re.I | re.M)
    assert m, "README has no Quickstart heading"
    return re.findall(r"```[a-z]*\n(.*?)```", README[m.end():], re.S)[:2]


def test_quickstart_has_the_two_commands():
    main, tests = quickstart_blocks()
    assert "study launch grids/micro.yaml" in main and "study report" in main
    assert "pip install" in main and "pip install" in tests
    assert "pytest" in tests.strip().splitlines()[-1]


def test_ci_runs_the_readmes_test_command():
    test_command = quickstart_blocks()[1].strip().splitlines()[-1]
    assert test_command in (ROOT / ".ci" / "run").read_text()


def test_commands_named_in_the_readme_exist():
    for block in quickstart_blocks():
        for part in re.split(r"&&|\n", block):
            words = shlex.split(part)
            if words and words[0] == "study":
                cmd = cli.commands.get(words[1])
                assert cmd is not None, part
                opts = {o for p in cmd.params for o in getattr(p, "opts", [])}
                for word in words[2:]:
                    if word.startswith("--"):
                        assert word in opts, f"{word} is not an option of study {words[1]}"
    for name in re.findall(r"^\| `study (\w+)", README, re.M):
        assert name in cli.commands, name


def test_the_micro_grid_exists():
    assert (ROOT / "grids" / "micro.yaml").exists()
