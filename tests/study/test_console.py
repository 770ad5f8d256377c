"""Everything from data is escaped before the console renders it: a cell label, a path or an error holding
rich markup (``[/x]``, ``[bold]``, ``[errno 2]``) is shown as written, by ``study status`` and by the launcher
on any console it is given, never a MarkupError and never a bracketed word lost as a style tag."""

from __future__ import annotations

import io

from click.testing import CliRunner
from rich.console import Console

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from study.cli import cli, register_commands
from study.grid import parse_grid
from study.grid.launcher_settings import LauncherSettings
from study.launch.launcher import launch
from study.store import Store
from tests.study.tiny_grids import tiny_grid

LABEL, ERROR = "pad [/x] crop", "[e28] [/x]"  # a closing tag alone crashes rich; a bracketed word is a tag
GRID = tiny_grid("marks")


def test_status_shows_markup_in_a_label_and_an_error_as_written(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    store.register_rows({"name": "marks", "grid_path": "marks.yaml", "grid_text": "", "grid_hash": ""},
                        [{"key": "c1", "label": LABEL, "params": {}}],
                        [{"run_id": "0123456789abcdef", "cell_key": "c1", "task": "cartpole_balance", "seed": 1,
                          "config": {}, "train_frames": 1000}])
    store.mark(["0123456789abcdef"], "failed", error=ERROR)
    register_commands()
    out = CliRunner().invoke(cli, ["status", "--db", store.url, "--run-root", str(tmp_path / "runs")],
                             catch_exceptions=False, terminal_width=300)
    assert out.exit_code == 0, out.output
    flat = " ".join(out.output.split())  # a table may fold a long cell over lines
    assert LABEL in flat and ERROR in flat, out.output


def test_the_launcher_says_paths_holding_markup_as_written_on_any_console(tmp_path):
    folder = tmp_path / "d[/x]b [bold]"
    url = f"sqlite:///{folder / 'db.sqlite'}"
    said = io.StringIO()
    console = Console(file=said, width=400)  # a caller's console: markup on
    report = launch(parse_grid(GRID, "marks.yaml"), url, LauncherSettings(executor="simulate"),
                    run_root=tmp_path / "runs", console=console, progress=False)
    assert report.ok and report.done == 1
    assert f"db {url})" in said.getvalue(), said.getvalue()
