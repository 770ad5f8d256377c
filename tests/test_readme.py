"""The README's quickstart stays what CI runs (tests/test_doc_examples.py runs it and checks every command
the README and docs/ name)."""

import re

from tests.conftest import ROOT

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


def test_the_micro_grid_exists():
    assert (ROOT / "grids" / "micro.yaml").exists()
