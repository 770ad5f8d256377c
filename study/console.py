"""Where augstudy speaks to a person through rich, and the rule it speaks by: text from data (study, cell and
run names, paths, error messages, anything read from a grid, a database or a file) is never read as rich
markup. A ``[/x]`` in a cell label or a ``[errno 2]`` in an error is shown as written: it can neither crash
the console (rich's MarkupError) nor vanish as a style tag.

Two means, one rule: the consoles that render tables of data are made by :func:`data_console` (markup off,
so every string is literal), and a line that mixes our emphasis with data is built by :func:`say` as a rich
``Text`` (literal on any console, a caller's too); our emphasis is a style, never markup in the string.
"""

from __future__ import annotations

from rich.console import Console
from rich.text import Text

Part = str | tuple[str, str]
"""A piece of a line: literal text, or ``(literal text, rich style)``."""


def data_console(**kwargs) -> Console:
    """A console whose strings are all literal (markup off): for tables and views of data."""
    return Console(markup=False, **kwargs)


def line(*parts: Part) -> Text:
    """One line of literal ``parts`` (each a string, or ``(string, style)``): never parsed as markup."""
    return Text.assemble(*((str(p), "") if isinstance(p, str) else (str(p[0]), p[1]) for p in parts))


def say(console: Console, *parts: Part) -> None:
    """Print :func:`line` of ``parts`` on ``console``."""
    console.print(line(*parts))
