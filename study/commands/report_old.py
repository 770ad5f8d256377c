"""The spellings of ``study report`` from before its subcommands, kept for one release.

``study report --study S --aggregate`` runs ``study report aggregate S`` (the same files, the same output) and
says so in one line on stderr. The old flags chose the mode in this order: ``--list``, ``--claims``,
``--compare``, ``--aggregate``, ``--all``, an artifact option (``--finding``, ``--figure``, ``--table``), else
the per-study report; ``--finding`` printed its claims' verdicts first whatever it drew, so with ``--compare``,
``--aggregate`` or ``--all`` it runs ``claims --finding N`` first. An option the mode did not read is dropped,
as it was ignored before.
"""

from __future__ import annotations

import shlex

import click
from click.core import ParameterSource

OLD = "old-spelling"
"""The hidden subcommand that reads the old spellings."""
_GIVEN = (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)

_OLD_ONLY = [
    click.Option(["--all", "everything"], is_flag=True, help="Now `study report paper`."),
    click.Option(["--list", "list_only"], is_flag=True, help="Now `study report list`."),
    click.Option(["--claims", "claims_only"], is_flag=True, help="Now `study report claims`."),
    click.Option(["--compare"], nargs=2, default=None, metavar="CELL_A CELL_B",
                 help="Now `study report compare STUDY CELL_A CELL_B`."),
    click.Option(["--aggregate"], is_flag=True, help="Now `study report aggregate STUDY`."),
]


class ReportGroup(click.Group):
    """``study report``: arguments that do not begin with a subcommand (or ``--help``) are an old spelling."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if not args or (args[0] not in self.commands and args[0] not in ctx.help_option_names):
            ctx.meta[OLD] = list(args)
            args = [OLD, *args]
        return super().parse_args(ctx, args)


class _OldSpelling(click.Command):
    """The hidden command: a bad option is told against ``study report`` itself, which the user typed."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)
        except click.UsageError as e:
            e.ctx = ctx.parent
            raise


def add_old_spellings(group: click.Group) -> None:
    """Add to ``group`` (``study report``, its subcommands defined) the hidden command reading every option of
    the old spelling: the subcommands' options, and the flags that chose a mode."""
    options: dict[str, click.Parameter] = {}
    for command in group.commands.values():
        for param in command.params:
            if isinstance(param, click.Option):
                options.setdefault(param.name, param)
    group.add_command(_OldSpelling(OLD, params=[*options.values(), *_OLD_ONLY], hidden=True,
                                   callback=click.pass_context(_run_old_spelling),
                                   help="The spellings of `study report` from before its subcommands, for this "
                                        "release: each runs its new spelling and says which on stderr."))


def _run_old_spelling(ctx: click.Context, **given) -> None:
    group = ctx.parent.command
    runs = [(name, _argv(arguments, _options_given(ctx, group.commands[name], skip)))
            for name, arguments, skip in _new_spellings(given, ctx.parent)]
    old = shlex.join(["study", "report", *ctx.meta.get(OLD, [])])
    new = " then ".join(f"`{shlex.join(['study', 'report', name, *argv])}`" for name, argv in runs)
    click.echo(f"note: `{old}` is now {new}; the old spelling goes in the next release", err=True)
    for name, argv in runs:
        command = group.commands[name]
        with command.make_context(name, argv, parent=ctx.parent) as sub:
            command.invoke(sub)


def _new_spellings(given: dict, group: click.Context) -> list[tuple[str, list[str], set[str]]]:
    """(subcommand, its arguments, options not passed on) for each command the old flags ``given`` ran."""
    if given["list_only"]:
        return [("list", [], set())]
    if given["claims_only"]:
        return [("claims", [], set())]
    if given["compare"]:
        mode = ("compare", [_study(given, "--compare", group), *given["compare"]], set())
    elif given["aggregate"]:
        mode = ("aggregate", [_study(given, "--aggregate", group)], set())
    elif given["everything"]:  # every artifact, whatever else was named
        mode = ("paper", [], {"finding", "figures", "tables"})
    elif given["finding"] or given["figures"] or given["tables"]:
        return [("paper", [], set())]
    else:
        return [("study", [given["study_name"]] if given["study_name"] else [], set())]
    return [("claims", [], set()), mode] if given["finding"] else [mode]


def _study(given: dict, flag: str, group: click.Context) -> str:
    if not given["study_name"]:
        raise click.UsageError(f"{flag} needs --study NAME", ctx=group)
    return given["study_name"]


def _options_given(ctx: click.Context, command: click.Command, skip: set[str]) -> list[str]:
    """The options given on the old spelling's command line that ``command`` takes, as its arguments."""
    words = []
    for param in command.params:
        if isinstance(param, click.Option) and param.name not in skip \
                and ctx.get_parameter_source(param.name) in _GIVEN:
            value = ctx.params[param.name]
            values = value if param.multiple else [value]
            words += [word for v in values for word in (param.opts[0], str(v))]
    return words


def _argv(arguments: list[str], options: list[str]) -> list[str]:
    """Positional ``arguments`` then ``options``; the options first, and the arguments after ``--``, where an
    argument could be read as an option."""
    if any(a.startswith("-") for a in arguments):
        return [*options, "--", *arguments]
    return [*arguments, *options]
