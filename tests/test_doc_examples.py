"""Every example of the README and docs/*.md runs, as the markdown writes it, so the docs cannot drift.

Each fenced block is read from the markdown and run by its language: shell blocks (bash, sh, shell, or none)
command by command, each ``study`` command in-process (``study.cli.main``) against one shared, simulated micro
study (made once: the simulate executor, seconds) in a scratch folder whose ``grids/`` is this checkout's; each
must exit 0 without a traceback. ``yaml`` blocks are grids (parsed as if they were in ``grids/``), ``sql`` blocks
are queries run on the shared database (at least one row), ``json`` blocks journal records (``records.check``).

What an example cannot do here (Slurm, a GPU, hours, an install) is said in the markdown itself, visibly, by a
comment on the line before the block, which this test reads: ``<!-- example: DIRECTIVE; DIRECTIVE -->`` with

- ``not run: REASON``: the block is not run; each of its ``study`` commands is checked to exist with its options
  (a synopsis such as ``study status [--study NAME]`` is checked the same way);
- ``simulate``: ``study launch``/``retry``/``probe`` commands run with ``--executor simulate``;
- ``add ARGS to study COMMAND``: those commands run with ARGS added (``add --jobs 1 to study report paper``:
  one process, not a pool that costs more to start than its two drawings; COMMAND may name a subcommand);
- ``skip PROGRAM: REASON``: the block's commands of ``PROGRAM`` (``pip``, ``python``, ``tensorboard``) are not
  run; every other command is.

A command of another program than ``study`` with no ``skip`` for it fails the test: mark it, or make it run.
"""

from __future__ import annotations

import json
import re
import shlex
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from click.testing import CliRunner

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from study.cli import cli, register_commands
from study.grid import parse_grid
from study.journal import records
from tests.conftest import ROOT, study_main

# The tutorial's examples build on each other in one folder of the user's (the op's file, then the grid that names
# it, then the launch): tests/study/test_your_augmentation.py runs them in order, from the same markdown.
OWN_TEST = {"your-augmentation.md"}
DOCS = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").glob("*.md") if p.name not in OWN_TEST)]
SHELL = ("", "bash", "sh", "shell", "console")
FENCE = re.compile(r"^```(?P<lang>[\w-]*)(?P<info>[^\n`]*)\n(?P<body>.*?)^```[ \t]*$", re.S | re.M)
MARKER = re.compile(r"<!--\s*example:\s*(?P<directives>[^<>]*?)\s*-->[ \t]*\n\s*\Z")
LAUNCHING = ("launch", "retry", "probe")


@dataclass
class Example:
    doc: Path
    line: int
    lang: str
    body: str
    not_run: str | None = None
    simulate: bool = False
    skip: dict[str, str] = field(default_factory=dict)
    add: dict[tuple[str, ...], list[str]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


def examples() -> list[Example]:
    found = []
    for doc in DOCS:
        text = doc.read_text()
        for m in FENCE.finditer(text):
            example = Example(doc, text.count("\n", 0, m.start()) + 1, m["lang"], m["body"])
            marker = MARKER.search(text[:m.start()][-400:])
            for directive in marker["directives"].split(";") if marker else []:
                directive = directive.strip()
                if directive.startswith("not run:"):
                    example.not_run = directive.removeprefix("not run:").strip()
                elif directive == "simulate":
                    example.simulate = True
                elif m_add := re.fullmatch(r"add (.+) to study ([\w-]+(?: [\w-]+)*)", directive):
                    example.add[tuple(m_add[2].split())] = shlex.split(m_add[1])
                elif directive.startswith("skip ") and ":" in directive:
                    program, reason = directive.removeprefix("skip ").split(":", 1)
                    example.skip[program.strip()] = reason.strip()
                else:
                    raise AssertionError(f"{example.name}: unknown example directive {directive!r}")
            found.append(example)
    return found


EXAMPLES = examples()


def commands(body: str) -> list[list[str]]:
    """The block's commands as argv lists: lines joined at a trailing backslash, comments dropped, ``&&`` and
    ``;`` separating commands."""
    out = []
    lines = body.replace("\\\n", " ").splitlines()
    if any(line.startswith("$ ") for line in lines):  # a console session: its commands follow a prompt
        lines = [line[2:] for line in lines if line.startswith("$ ")]
    for line in lines:
        words: list[str] = []
        for word in shlex.split(line, comments=True):
            if word in ("&&", ";"):
                out.append(words)
                words = []
            else:
                words.append(word)
        out.append(words)
    return [w for w in out if w]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A user's folder: ``grids/`` (this checkout's) and ``study.db`` holding the micro study, simulated."""
    register_commands()
    home = tmp_path_factory.mktemp("user")
    (home / "grids").symlink_to(ROOT / "grids")
    launched = CliRunner().invoke(cli, ["launch", str(ROOT / "grids" / "micro.yaml"), "--executor", "simulate",
                                        "--db", str(home / "study.db"), "--run-root", str(home / "runs"),
                                        "--no-progress"], catch_exceptions=False)
    assert launched.exit_code == 0, launched.output
    return home


def test_every_block_is_one_this_test_reads():
    for example in EXAMPLES:
        assert example.not_run or example.lang in (*SHELL, "yaml", "sql", "json"), (
            f"{example.name}: a ```{example.lang} block: run it here or mark it <!-- example: not run: WHY -->")


@pytest.mark.parametrize("example", [e for e in EXAMPLES if e.lang in SHELL], ids=lambda e: e.name)
def test_shell_example(example, folder, monkeypatch, capsys):
    for argv in commands(example.body):
        while argv and re.match(r"^[A-Z_][A-Z0-9_]*=", argv[0]):  # VAR=value study ...
            name, _, value = argv.pop(0).partition("=")
            monkeypatch.setenv(name, value)
        program = argv[0]
        if example.not_run:
            if program == "study":
                _exists(example, argv)
            continue
        if program in example.skip:
            continue
        assert program == "study", (f"{example.name}: `{shlex.join(argv)}` is not a study command: make it run, "
                                    f"or mark the block <!-- example: skip {program}: WHY -->")
        monkeypatch.chdir(folder)
        monkeypatch.setenv("AUGSTUDY_DB", str(folder / "study.db"))
        args = argv[1:]
        if example.simulate and args and args[0] in LAUNCHING:
            args = [*args, "--executor", "simulate"]
        for command, extra in example.add.items():
            if tuple(args[:len(command)]) == command:
                args = [*args, *extra]
        code, out = study_main(monkeypatch, capsys, *args)
        assert code == 0 and "Traceback" not in out, f"{example.name}: `{shlex.join(argv)}` exited {code}:\n{out}"


def _exists(example: Example, argv: list[str]) -> None:
    """``study COMMAND`` exists, and so does each ``--option`` the line names (``[--a|--b]`` synopses too)."""
    register_commands()
    group, words = cli, argv[1:]
    while words and hasattr(group, "commands") and words[0] in group.commands:
        group, words = group.commands[words[0]], words[1:]
    assert group is not cli, f"{example.name}: `{shlex.join(argv)}`: no such study command"
    options = {o for p in group.params for o in getattr(p, "opts", [])}
    for word in words:
        for option in re.findall(r"--[\w-]+", word):
            assert option in options, f"{example.name}: {option} is not an option of `study {argv[1]}`"


@pytest.mark.parametrize("example", [e for e in EXAMPLES if e.lang == "yaml" and not e.not_run],
                         ids=lambda e: e.name)
def test_grid_example_parses(example):
    grid = parse_grid(example.body, str(ROOT / "grids" / "example.yaml"))
    assert grid.runs
    named = ROOT / "grids" / f"{grid.name}.yaml"
    if grid.name == "micro":  # the README shows the micro grid: it is grids/micro.yaml's, run for run
        assert grid.runs == parse_grid(named.read_text(), str(named)).runs


@pytest.mark.parametrize("example", [e for e in EXAMPLES if e.lang == "sql" and not e.not_run],
                         ids=lambda e: e.name)
def test_sql_example_answers(example, folder):
    with sqlite3.connect(folder / "study.db") as conn:
        assert conn.execute(example.body).fetchall()


@pytest.mark.parametrize("example", [e for e in EXAMPLES if e.lang == "json" and not e.not_run],
                         ids=lambda e: e.name)
def test_journal_record_example_is_one(example):
    for line in example.body.splitlines():
        records.check(example.name, json.loads(line))


def test_every_command_named_in_the_text_exists_with_its_options():
    """The ``study ...`` code spans of the prose and tables (``study db upgrade [--db URL]``) are not run, but each
    names a command that exists and options it has (``study COMMAND --help``, the generic form, aside)."""
    seen = 0
    for doc in DOCS:
        prose = FENCE.sub("", doc.read_text())
        for span in re.findall(r"`(study [^`]+)`", prose):
            argv = shlex.split(span)
            if argv[1] in ("--help", "COMMAND"):
                continue
            _exists(Example(doc, 0, "", span), argv)
            seen += 1
    assert seen > 50  # the reading above found the docs' commands
