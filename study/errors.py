"""``study``'s errors: all extend :class:`agent.errors.AugstudyError` (one hierarchy)."""

from __future__ import annotations

from agent.errors import AugstudyError, ConfigError, UnknownKeyError

__all__ = ["AugstudyError", "ConfigError", "UnknownKeyError", "GridError", "DatabaseError", "NoDatabaseError",
           "SchemaVersionError", "LaunchError", "LauncherSettingError", "RunClaimedError", "ClaimLostError",
           "PackFailedError", "RecordError", "ValueRefusedError", "JournalError", "JournalConflictError"]


class GridError(ConfigError):
    """A grid file is invalid: names the file, the line, the key and what is allowed."""

    def __init__(self, path: str, line: int | None, key: str, message: str):
        self.path, self.line, self.key = path, line, key
        where = f"{path}:{line}" if line else path
        super().__init__(f"{where}: {key}: {message}")


class DatabaseError(AugstudyError):
    """The results database cannot be used as asked (unreachable, locked for too long, ...)."""


class NoDatabaseError(DatabaseError):
    """The SQLite file a command would read does not exist (and the command does not create one): says what
    creates it."""


class RecordError(DatabaseError):
    """A journal record cannot land by its own fault, not the database's (a bad line, another run's record, a
    result past the run's budget, a disagreement with the database, a value it cannot hold): ``study sync`` sets
    its journal aside and lands the others. Says where the record came from (a :class:`ValueRefusedError` says
    the database instead: the caller names the record)."""


class ValueRefusedError(RecordError):
    """The database refused a value a record carried (out of its column's range or width): the record's fault,
    set aside like any bad record, not the database's trouble."""


class SchemaVersionError(DatabaseError):
    """The database's schema version differs from this code's: says what to run."""


class LaunchError(AugstudyError):
    """Runs cannot be submitted (executor settings, scheduler refusal)."""


class LauncherSettingError(LaunchError):
    """A launcher setting breaks its rule: ``field`` names it (the grid reports it as ``launcher.<field>``)."""

    def __init__(self, field: str, message: str):
        self.field, self.message = field, message
        super().__init__(message if message.startswith(("unknown", field)) else f"{field} {message}")


class RunClaimedError(LaunchError):
    """A job's run is claimed by another launcher (its lease holds): the job does not run it a second time."""


class ClaimLostError(RunClaimedError):
    """A running job's claim was taken by another launcher (its lease lapsed, e.g. the job was frozen): the job
    stops and writes nothing more; the launcher that holds the run now runs it."""


class PackFailedError(LaunchError):
    """Runs of a packed job failed (study.launch.packing); ``claimed``: those of them another launcher held (a
    :class:`RunClaimedError`: not run here, not failed); ``failures``: how many failed in all."""

    def __init__(self, message: str, claimed: tuple[str, ...] = (), failures: int = 0):
        super().__init__(message)
        self.claimed, self.failures = tuple(claimed), failures

    def __reduce__(self):  # pickles whole, like any error a job's process hands back
        return type(self), (str(self), self.claimed, self.failures)


class JournalError(RecordError):
    """A run journal cannot be read: names the file and the byte offset of the bad line."""


class JournalConflictError(RecordError):
    """A journal record disagrees with the row already in the database for the same key: names both."""
