"""Where the results database lives relative to the jobs that write it, and what that means for their writes.

SQLite locks its file through the host's own locks and, in WAL mode, a shared-memory index that only
processes of one host share: jobs on other hosts (Slurm) must not write it, whatever filesystem holds it,
and a network filesystem (NFS, Lustre, GPFS, CIFS, ...) makes even reads from elsewhere unsafe. So a Slurm
launch on a SQLite database writes journals only (``direct_db`` false) and ``study sync`` (run first by
``launch``, ``status`` and ``report``) lands them, unless the grid sets ``launcher.direct_db`` itself.
PostgreSQL serves any host: its jobs write directly. :func:`writes_line` says which, in one line, for the
launcher and ``study doctor``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from study.grid.launcher_settings import LauncherSettings
from study.launch.executors import executor_for

MOUNTS = "/proc/mounts"
NETWORK_FILESYSTEMS = frozenset({
    "nfs", "nfs4", "lustre", "gpfs", "cifs", "smb3", "smbfs", "beegfs", "ceph", "glusterfs", "afs", "9p",
    "pvfs2", "orangefs", "panfs", "gfs2", "ocfs2", "wekafs", "fuse.sshfs", "fuse.glusterfs", "fuse.cephfs",
    "fuse.beegfs", "fuse.juicefs", "fuse.s3fs", "fuse.gcsfuse"})
"""Filesystem types (as /proc/mounts names them) whose files other hosts share."""


def filesystem(path: str | Path, mounts: str | Path = MOUNTS) -> str | None:
    """The type of the filesystem holding ``path`` (or, for a path not made yet, its nearest existing folder):
    the mount of ``mounts`` whose mount point is its longest prefix; None where the table cannot be read."""
    target = Path(path).resolve()
    while not target.exists() and target != target.parent:
        target = target.parent
    try:
        lines = Path(mounts).read_text().splitlines()
    except OSError:
        return None
    best, kind = -1, None
    for line in lines:
        fields = line.split()
        if len(fields) < 3:
            continue
        point = Path(_unescape(fields[1]))
        if (point == target or point in target.parents) and len(point.parts) >= best:
            best, kind = len(point.parts), fields[2]  # the last of equal mount points is the one on top
    return kind


def _unescape(field: str) -> str:
    """A /proc/mounts field with its octal escapes (``\\040`` for a space) read back."""
    return re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), field)


def network_filesystem(path: str | Path, mounts: str | Path = MOUNTS) -> str | None:
    """The network filesystem's type holding ``path`` (nfs4, lustre, ...), else None."""
    kind = filesystem(path, mounts)
    return kind if kind in NETWORK_FILESYSTEMS else None


def sqlite_path(db_url: str) -> Path | None:
    """The file of a SQLite URL; None for another database (or SQLite in memory)."""
    from sqlalchemy.engine import make_url

    parsed = make_url(db_url)
    if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
        return None
    return Path(parsed.database)


def direct_writes(settings: LauncherSettings, db_url: str) -> bool:
    """Whether the jobs of ``settings`` write their results to the database as they come (else their journals
    only): the grid's ``direct_db`` where it sets one; else all but a Slurm launch on a SQLite database.
    Simulated runs always write journals only (one sync lands them)."""
    executor = executor_for(settings)
    if executor.simulated:
        return False
    if settings.direct_db is not None:
        return settings.direct_db
    return not (executor.on_other_hosts and sqlite_path(db_url) is not None)


def carried_configs(settings: LauncherSettings, store, run_ids: Sequence[str]) -> tuple[bool, dict[str, dict]]:
    """Whether the jobs of ``settings`` write the database directly (:func:`direct_writes`), and each run's config
    for jobs that do not: a journal-only job never opens the database, so its config travels with it (``{}``
    for direct jobs, which read it there). ``store``: the :class:`study.store.Store` the runs are in."""
    direct = direct_writes(settings, store.url)
    return direct, {} if direct else store.run_configs(list(run_ids))


def _on_network(db_url: str, run_root: str | Path, mounts: str | Path = MOUNTS) -> list[str]:
    """``the SQLite file /x is on nfs4``-style notes for the database file and the run root on a network
    filesystem (as the mount table ``mounts`` says)."""
    notes = []
    db_file = sqlite_path(db_url)
    if db_file is not None and (kind := network_filesystem(db_file, mounts)):
        notes.append(f"the SQLite file {db_file} is on {kind}")
    if kind := network_filesystem(run_root, mounts):
        notes.append(f"the run root {Path(run_root).resolve()} is on {kind}")
    return notes


def writes_line(settings: LauncherSettings | None, db_url: str, run_root: str | Path,
                mounts: str | Path = MOUNTS) -> tuple[bool, str]:
    """``(warn, line)``: how jobs write results for ``settings`` (None: every executor, as ``study doctor``
    says it), naming the filesystem of the SQLite file or the run root where it is a network one (``mounts``:
    the mount table). ``warn``: a SQLite file on a network filesystem that a job writes directly (SQLite's
    locks do not hold there)."""
    db_file = sqlite_path(db_url)
    notes = _on_network(db_url, run_root, mounts)
    where = f" ({'; '.join(notes)})" if notes else ""
    on_network = any(n.startswith("the SQLite file") for n in notes)
    if settings is None:
        if db_file is None:
            return False, f"jobs of every executor write results straight into the database (not SQLite){where}"
        return on_network, (f"SQLite at {db_file}: debug and local jobs write it directly; Slurm jobs write "
                            "their journals only (SQLite's locks hold on one host), landed by `study sync`, "
                            f"`study status` or `study report`{where}")
    target, executor = f"the SQLite file {db_file}" if db_file else "the database", executor_for(settings)
    if direct_writes(settings, db_url):
        explicit = " (launcher.direct_db: true)" if db_file and executor.on_other_hosts else ""
        return on_network, f"jobs write results straight into {target}{explicit}{where}"
    why = ("simulated runs" if executor.simulated else "launcher.direct_db: false"
           if settings.direct_db is False else "Slurm jobs run on other hosts, where SQLite's locks do not hold")
    return False, (f"jobs write their journals only ({why}); `study status`, `study report` or `study sync` "
                   f"land them in {target}{where}")


def is_quiet(settings: LauncherSettings, db_url: str, run_root: str | Path) -> bool:
    """Whether the launcher need not say how its jobs write: simulated runs (one sync lands them at once), or
    debug and local jobs writing a SQLite file on a local disk directly (the usual case on one machine)."""
    executor = executor_for(settings)
    if executor.simulated:
        return True
    return direct_writes(settings, db_url) and not executor.on_other_hosts and not _on_network(db_url, run_root)


__all__ = ["NETWORK_FILESYSTEMS", "direct_writes", "filesystem", "network_filesystem", "sqlite_path",
           "writes_line", "is_quiet"]
