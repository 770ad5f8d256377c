"""The one exception hierarchy of augstudy (``study`` extends it, never replaces it)."""

from __future__ import annotations

from collections.abc import Iterable


class AugstudyError(Exception):
    """Base of every error augstudy raises on purpose."""


class ConfigError(AugstudyError, ValueError):
    """A setting has a wrong name, type or value. The message names it and what is allowed."""


class UnknownKeyError(ConfigError, KeyError):
    """A registry lookup missed: names the key and lists the valid ones."""

    def __init__(self, kind: str, key: object, valid: Iterable[str]):
        self.kind, self.key, self.valid = kind, key, sorted(valid)
        super().__init__(f"unknown {kind} {key!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return self.args[0]


class PluginError(ConfigError):
    """A plugin cannot be found, imported or trusted; the message says which and what to do."""


class EnvironmentSetupError(AugstudyError, RuntimeError):
    """The machine cannot do what was asked (rendering backend, device, ...): says what to do."""


class CheckpointError(AugstudyError):
    """A checkpoint file cannot be read (truncated, corrupted, or holding what ``weights_only`` refuses)."""
