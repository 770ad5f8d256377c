"""Checks of an operation's parameters: each returns the value, or raises a ConfigError naming the
parameter."""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Real

from agent.errors import ConfigError


def check_int(value, name: str, *, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an int in [minimum, maximum], or a ConfigError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer; got {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        upper = "" if maximum is None else f" and <= {maximum}"
        raise ConfigError(f"{name} must be >= {minimum}{upper}; got {value!r}")
    return value


def check_bool(value, name: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false; got {value!r}")
    return value


def check_number(value, name: str, *, minimum: float | None = None, maximum: float | None = None,
                 above: float | None = None) -> float:
    """``value`` as a real number within the bounds (``above``: strictly greater), or a ConfigError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigError(f"{name} must be a number; got {value!r}")
    if ((minimum is not None and value < minimum) or (maximum is not None and value > maximum)
            or (above is not None and value <= above)):
        bounds = [f">= {minimum}" if minimum is not None else "", f"> {above}" if above is not None else "",
                  f"<= {maximum}" if maximum is not None else ""]
        raise ConfigError(f"{name} must be a number {' and '.join(b for b in bounds if b)}; got {value!r}")
    return value


def check_choice(value, name: str, valid: Sequence[str]) -> str:
    if value not in valid:
        raise ConfigError(f"{name} must be one of {', '.join(valid)}; got {value!r}")
    return value
