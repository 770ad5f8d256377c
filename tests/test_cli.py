"""`study --help` and every subcommand's --help describe every option."""

import subprocess
import sys

import click
import pytest

from study.cli import cli, register_commands
from tests.conftest import study_cmd

register_commands()


def _commands(group: click.Group, prefix=()):
    for name, cmd in sorted(group.commands.items()):
        yield (*prefix, name), cmd
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, (*prefix, name))


COMMANDS = list(_commands(cli))


def test_the_expected_commands_exist():
    names = {" ".join(path) for path, _ in COMMANDS}
    assert {"launch", "status", "report", "bench"} <= names


@pytest.mark.parametrize("path, cmd", COMMANDS, ids=[" ".join(p) for p, _ in COMMANDS])
def test_every_command_and_option_is_described(path, cmd):
    assert (cmd.help or "").strip(), f"study {' '.join(path)} has no help text"
    for param in cmd.params:
        if isinstance(param, click.Option):
            assert (param.help or "").strip(), f"study {' '.join(path)} {param.opts[0]} has no help text"
    ctx = click.Context(cmd, info_name=path[-1])
    text = cmd.get_help(ctx)
    for param in cmd.params:
        if isinstance(param, click.Option):
            assert param.opts[0] in text


def test_help_through_the_real_entry_point(subprocess_env):
    out = subprocess.run(study_cmd("--help"), env=subprocess_env, capture_output=True, text=True, check=True)
    for path, _ in COMMANDS:
        if len(path) == 1:
            assert path[0] in out.stdout


def test_the_command_line_starts_without_torch(subprocess_env):
    """Every command's module loads (as `study --help` loads them) without importing torch: reading a grid or
    training does, on demand, so `study --help`, `status` and `logs` start in a moment."""
    code = "import sys; from study.cli import register_commands; register_commands(); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], env=subprocess_env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stdout + out.stderr
