"""``study logs``: the log of a run, or of a cell's runs, read where the run executed.

Each attempt of a run records the file its job's stdout went to (``runs.log_path``: submitit's
``<job>_<task>_log.out``; its stderr is the ``_log.err`` beside it) and the host it ran on. That path
comes from the database, which anyone who can write to it can fill, so it is untrusted: it is read only
as a regular file (never a directory, fifo, device or a symlink in its last component), through one
descriptor checked after opening, and only its tail is read (backwards from the end, bounded), however
large the file is.

``--err`` shows the stderr file *instead of* stdout: neither file has timestamps, so printing both would
interleave them in an order that never happened; a failed run's traceback is in its stderr.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import stat
import sys
import time
from typing import BinaryIO

import click
import pandas as pd

from study.commands.journals import sync_first
from study.commands.options import db_option, resolve_db, run_root_option
from study.store import Store

POLL_SECONDS = 0.5
"""How often ``--follow`` looks for new lines."""
RESELECT_SECONDS = 10.0
"""How often ``--follow`` re-reads the database: a requeued or retried run logs to a new job's file."""
BLOCK = 64 * 1024
MAX_TAIL_BYTES = 16 * 1024 * 1024
"""At most this much of a file's end is read for its last lines (a log of one endless line stays bounded)."""
MAX_PARTIAL = 1024 * 1024
"""A line still unfinished past this many bytes is printed as it is (a progress bar without newlines)."""
SHORT = 8
"""Characters of a run id in line prefixes and messages (ids are 16 hex digits)."""
LISTED = 10
"""Candidates named in an error at most."""


class Unreadable(Exception):
    """Why a run's log cannot be shown from here, as the one line to print."""


@dataclasses.dataclass
class Source:
    """One log file being read: its path, the runs writing it (packed runs share one) and where we are."""

    path: str
    label: str
    file: BinaryIO | None = None
    pos: int = 0
    partial: bytes = b""

    def open(self) -> None:
        self.file = open_regular(self.path, self.label)

    def tail(self, n: int, keep_partial: bool) -> list[str]:
        """The last ``n`` lines; with ``keep_partial`` an unfinished last line is held back for :meth:`new_lines`."""
        size = os.fstat(self.file.fileno()).st_size
        pieces = tail_pieces(self.file, size, n)
        self.pos = size
        if keep_partial and pieces and not pieces[-1].endswith(b"\n"):
            self.partial = pieces.pop()
        return [_text(p) for p in pieces[-n:]] if n else []

    def new_lines(self) -> list[str]:
        """The lines completed since the last call (a file that shrank was truncated: read it again)."""
        size = os.fstat(self.file.fileno()).st_size
        if size < self.pos:
            click.echo(f"{self.label}: {self.path} was truncated; reading it from its start", err=True)
            self.pos, self.partial = 0, b""
        if size == self.pos:
            return []
        self.file.seek(self.pos)
        data = self.partial + self.file.read(min(size - self.pos, MAX_TAIL_BYTES))
        self.pos += len(data) - len(self.partial)
        *done, self.partial = data.split(b"\n")
        if len(self.partial) > MAX_PARTIAL:
            done, self.partial = [*done, self.partial], b""
        return [_text(d) for d in done]


def _text(line: bytes) -> str:
    return line.rstrip(b"\n").rstrip(b"\r").decode("utf-8", "replace")


def open_regular(path: str, who: str):
    """``path`` opened for reading if it is a regular file, else :class:`Unreadable` saying what it is.

    Checked before opening (opening a fifo blocks; opening a device can act on it) and again on the open
    descriptor (the path may have been swapped in between); O_NOFOLLOW refuses a symlink."""
    try:
        kind = _kind(os.lstat(path).st_mode)
        if kind != "regular file":
            raise Unreadable(f"{who}: its log path {path} is a {kind}, not a regular file; refusing to read it")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise
    except OSError as e:  # permission denied, a symlink swapped in after the check (ELOOP)
        raise Unreadable(f"{who}: cannot read its log {path}: {e.strerror or e}") from None
    kind = _kind(os.fstat(fd).st_mode)
    if kind != "regular file":
        os.close(fd)
        raise Unreadable(f"{who}: its log path {path} is a {kind}, not a regular file; refusing to read it")
    return os.fdopen(fd, "rb", buffering=0)


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISREG, "regular file"), (stat.S_ISDIR, "directory"), (stat.S_ISFIFO, "fifo"),
                       (stat.S_ISLNK, "symlink"), (stat.S_ISCHR, "character device"),
                       (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"


def tail_pieces(f, size: int, n: int) -> list[bytes]:
    """The last ``n`` lines of ``f`` (``size`` bytes long) and an unfinished last one, each with its
    newline: read backwards a block at a time, never more than :data:`MAX_TAIL_BYTES`."""
    if n == 0 or size == 0:
        return []
    start, chunks, newlines = size, [], 0
    while start > 0 and newlines <= n and size - start < MAX_TAIL_BYTES:
        step = min(BLOCK, start)
        start -= step
        f.seek(start)
        chunks.insert(0, f.read(step))
        newlines += chunks[0].count(b"\n")
    pieces = b"".join(chunks).splitlines(keepends=True)
    if start > 0 and len(pieces) > 1:  # the first piece is the end of a line that began before what was read
        pieces = pieces[1:]
    unfinished = pieces[-1:] if pieces and not pieces[-1].endswith(b"\n") else []
    whole = pieces[:len(pieces) - len(unfinished)]
    return whole[-n:] + unfinished


# -- which runs, which files --------------------------------------------------------------------------------
def _listing(items, total: int | None = None) -> str:
    items = list(items)
    more = (total if total is not None else len(items)) - min(len(items), LISTED)
    return ", ".join(items[:LISTED]) + (f" and {more} more" if more > 0 else "")


def runs_by_id(store: Store, run_id: str) -> pd.DataFrame:
    """The one run whose id is or starts with ``run_id``; an unknown or ambiguous one is a one-line error."""
    from study.store import reading

    prefix = run_id.strip().lower()
    if not prefix or any(c not in "0123456789abcdef" for c in prefix):
        raise click.ClickException(f"RUN_ID must be a run id or its prefix, hex digits as `study status` shows "
                                   f"them; got {run_id!r}")
    rows = reading.run_logs(store, run_prefix=prefix).drop_duplicates("run_id")
    if len(rows) == 1:
        return rows
    if len(rows) > 1:
        raise click.ClickException(f"run id prefix {prefix!r} is ambiguous: {len(rows)} runs start with it: "
                                   f"{_listing(rows.run_id)}")
    every = reading.run_logs(store).drop_duplicates("run_id")
    raise click.ClickException(f"no run id starts with {prefix!r} in {store.url}"
                               + (f"; its runs: {_listing(every.run_id)}" if len(every) else "; it has no runs"))


def runs_of_cell(store: Store, study: str, cell: str) -> pd.DataFrame:
    """The runs of ``study``'s cell labelled ``cell`` (as `study status` shows it, or the cell's key)."""
    from study.store import reading

    studies = store.studies()
    if study not in studies:
        raise click.ClickException(f"no study {study!r} in {store.url}; studies: {_listing(studies) or 'none'}")
    rows = reading.run_logs(store, study=study)
    chosen = rows[(rows.cell == cell) | (rows.cell_key == cell)]
    if chosen.empty:
        labels = sorted(set(rows.cell))  # as `study status` lists them
        raise click.ClickException(f"study {study!r} has no cell {cell!r}; its cells: "
                                   + (", ".join(repr(c) for c in labels) or "none"))
    return chosen


def log_file(run, err: bool, here: str) -> str:
    """The path of ``run``'s log (its stderr with ``err``) if it can be read here, else :class:`Unreadable`."""
    who = f"run {run.run_id[:SHORT]}"
    if not run.log_path:
        raise Unreadable(_no_log(run, who))
    path = run.log_path
    if err:
        if not path.endswith(".out"):
            raise Unreadable(f"{who}: the stderr file is not known: its log {path} is not a submitit .out file")
        path = path[:-len(".out")] + ".err"
    if not os.path.lexists(path):
        raise Unreadable(_not_here(who, path, run.host, here))
    return path


def _no_log(run, who: str) -> str:
    if run.attempt == 0 or run.host is None:
        return f"{who}: not started yet ({run.status}): it has no log"
    if run.device == "simulated":
        return f"{who}: simulated (the simulate executor trains nothing and writes no log)"
    return (f"{who}: no log file: it ran in-process (debug executor) on host {run.host}, so its output went to "
            "the terminal that launched it")


def _not_here(who: str, path: str, host: str | None, here: str) -> str:
    if host and host != here:
        return (f"{who}: its log is {path} on host {host}, not reachable from this machine (this is host "
                f"{here}); on {host}: tail -f {path}")
    return f"{who}: its log {path} does not exist on this host ({here}): moved or deleted"


def sources_of(runs: pd.DataFrame, err: bool, prefixed: bool, notes: set[str],
               known: frozenset[str] = frozenset()) -> dict[str, Source]:
    """An open :class:`Source` per readable log file of ``runs`` but those in ``known`` (runs packed in one
    job share their job's file); why each other run has none goes to stderr, once per message (``notes``
    remembers them)."""
    here, by_path = socket.gethostname(), {}
    for run in runs.itertuples():
        try:
            path = os.path.normpath(log_file(run, err, here))
        except Unreadable as e:
            _note(str(e), notes)
            continue
        if path not in known:
            by_path.setdefault(path, []).append(run.run_id[:SHORT])
    out = {}
    for path, ids in by_path.items():
        source = Source(path, "+".join(ids) if prefixed else f"run {ids[0]}")
        try:
            source.open()
        except Unreadable as e:
            _note(str(e), notes)
            continue
        except FileNotFoundError:  # removed since it was looked at
            _note(f"run {ids[0]}: its log {path} vanished while it was opened", notes)
            continue
        out[path] = source
    return out


def _note(message: str, notes: set[str]) -> None:
    if message not in notes:
        notes.add(message)
        click.echo(message, err=True)


# -- printing -----------------------------------------------------------------------------------------------
def _emit(source: Source, line: str, prefixed: bool) -> None:
    click.echo(f"{source.label} | {line}" if prefixed else line)


def show_tails(sources: dict[str, Source], runs: pd.DataFrame, n: int, prefixed: bool, follow: bool) -> None:
    for source in sources.values():
        click.echo(f"==> {_header(source, runs)} <==", err=True)
        for line in source.tail(n, keep_partial=follow):
            _emit(source, line, prefixed)


def _header(source: Source, runs: pd.DataFrame) -> str:
    ids = source.label.removeprefix("run ").split("+")
    run = next(r for r in runs.itertuples() if r.run_id[:SHORT] == ids[0])
    hint = "; its traceback is in its stderr: --err" if run.status == "failed" and source.path.endswith(".out") else ""
    return (f"{source.label} ({run.study}, {run.cell}, {run.status}, attempt {run.attempt}, host {run.host}): "
            f"{source.path}{hint}")


ENDED = ("done", "failed")
"""Run states after which a followed log gets no more lines (a retry starts a new job, and a new follow)."""


def follow(sources: dict[str, Source], reselect, prefixed: bool, ended=None) -> None:
    """Print every source's new lines as they come until Ctrl-C, or until ``ended()`` says every followed run
    has ended (checked at once, then every :data:`RESELECT_SECONDS`; the lines written until then are
    printed first). Every :data:`RESELECT_SECONDS`, ``reselect(paths followed)`` returns the selection's
    sources not followed yet, which join in."""
    checked = time.monotonic()
    over = ended is not None and ended()
    try:
        while True:
            for source in list(sources.values()):
                for line in source.new_lines():
                    _emit(source, line, prefixed)
            if over:
                click.echo("==> every followed run has ended (done or failed): stopped following <==", err=True)
                return
            if time.monotonic() - checked >= RESELECT_SECONDS:
                checked = time.monotonic()
                over = ended is not None and ended()
                for path, source in ({} if reselect is None else reselect(set(sources))).items():
                    click.echo(f"==> {source.label}: now logging to {path} <==", err=True)
                    sources[path] = source
                if over:
                    continue  # one more read of every file, then stop
            time.sleep(POLL_SECONDS)
    except KeyboardInterrupt:  # the way to stop following: no traceback, and exit 0 like tail -f
        return


def _quiet_reselect(store: Store, run_root: str, select, err: bool, prefixed: bool, notes: set[str]):
    def reselect(known: set[str]) -> dict[str, Source]:
        try:  # results written journal-only (Slurm nodes) reach the database through a sync
            store.sync(run_root)
            runs = select()
        except Exception:  # noqa: BLE001 - a failed re-read must not stop following the files already open
            return {}
        return sources_of(runs, err, prefixed, notes, frozenset(known))
    return reselect


@click.command()
@click.argument("run_id", required=False, metavar="[RUN_ID]")
@click.option("--study", "study_name", default=None, metavar="NAME", help="With --cell: the study of the cell.")
@click.option("--cell", default=None, metavar="LABEL",
              help="Every run of this cell of --study (its label as `study status` shows it); each line is "
                   "prefixed with its run's short id.")
@click.option("-n", "--lines", type=click.IntRange(min=0), default=50, show_default=True,
              help="Print the last N lines of each log.")
@click.option("-f", "--follow", "follow_", is_flag=True,
              help="Then keep printing new lines as they are written, until Ctrl-C or until every followed run "
                   "has ended (done or failed); several runs interleave.")
@click.option("--err", is_flag=True,
              help="Show the job's stderr file (warnings, tracebacks) instead of its stdout.")
@db_option
@run_root_option
def logs(run_id, study_name, cell, lines, follow_, err, db_url, run_root):
    """Print the log of run RUN_ID (a full id or a unique prefix), or of every run of a cell
    (--study S --cell CELL), from the file its job wrote (runs.log_path), on this machine.

    A log on another host that this machine cannot see is named with the command to read it there;
    runs of the debug executor have no log file (their output went to the launching terminal).
    """
    if (run_id is None) == (cell is None):
        raise click.ClickException("give RUN_ID or --study NAME --cell LABEL" + (", not both" if cell else ""))
    if cell and not study_name:
        raise click.ClickException("--cell needs --study NAME (cell labels repeat across studies)")
    store = Store(resolve_db(db_url))
    try:
        sync_first(store, run_root)
        select = (lambda: runs_of_cell(store, study_name, cell)) if cell else (lambda: runs_by_id(store, run_id))
        _show(store, run_root, select, lines, follow_, err, prefixed=bool(cell))
    except BrokenPipeError:  # `study logs RUN | head`: the reader has gone, which is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    finally:
        store.close()


def _show(store: Store, run_root: str, select, lines: int, follow_: bool, err: bool, prefixed: bool) -> None:
    runs, notes = select(), set()
    sources = sources_of(runs, err, prefixed, notes)
    unstarted = bool((runs.attempt == 0).any())
    if not sources and not (follow_ and prefixed and unstarted):  # nothing to show, nor to wait for
        sys.exit(1)
    show_tails(sources, runs, lines, prefixed, follow_)
    if follow_:
        follow(sources, _quiet_reselect(store, run_root, select, err, prefixed, notes), prefixed,
               ended=lambda: _all_ended(store, run_root, select))


def _all_ended(store: Store, run_root: str, select) -> bool:
    """Whether every run of the selection is done or failed (its journal landed first); False when unknown."""
    try:
        store.sync(run_root)
        runs = select()
    except Exception:  # noqa: BLE001 - unknown: keep following
        return False
    return not runs.empty and bool(runs.status.isin(ENDED).all())


COMMANDS = [logs]
