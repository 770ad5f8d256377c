"""The checks of a journal record's fields, one per kind of value: each returns None for a value it accepts,
else what the value must be, in words (``"an integer in [0, 2,147,483,647]"``), for the refusal to name.
The record schemas (:mod:`study.journal.records`) are built from them."""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from typing import Any

from study.clock import naive_utc

MAX_EPISODES = 10_000
"""Most episodes one evaluation or probe record may hold (the bound of ``eval.episodes`` is 1,000)."""
INT_MAX = 2**31 - 1
"""The largest integer a record may hold: PostgreSQL's ``integer``, the narrowest column its integers land in
(frames, steps, lengths, pids; a run's budget is at most 10^9 frames, so none of its frames or steps is refused)."""
NUMBER_MAX = 2**63
"""The largest integer a record may hold where a number belongs (a float column: any larger is no result)."""


def integer(v: Any) -> str | None:
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= INT_MAX
    return None if ok else f"an integer in [0, {INT_MAX:,}]"


def size(v: Any) -> str | None:  # a file's size: the checkpoints.bytes column is a BIGINT (a resume state is GBs)
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**63
    return None if ok else "an integer in [0, 2^63)"


def number(v: Any) -> str | None:  # NaN and infinities are results too (a diverged run): kept, not refused
    if isinstance(v, float) or (isinstance(v, int) and not isinstance(v, bool) and abs(v) <= NUMBER_MAX):
        return None
    return "a number"


def text(limit: int) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        return None if isinstance(v, str) and len(v) <= limit else f"a string of at most {limit} characters"
    return check


def optional(check: Callable[[Any], str | None]) -> Callable[[Any], str | None]:
    def optional(v: Any) -> str | None:
        problem = check(v)
        return None if v is None or problem is None else f"{problem} or null"
    return optional


def utc_naive(text: str) -> dt.datetime:
    """The one form a record's time takes: naive UTC (a time with an offset converted; one without is UTC)."""
    when = dt.datetime.fromisoformat(text)
    return naive_utc(when)


def iso_time(v: Any) -> str | None:
    if isinstance(v, str) and len(v) <= 64:
        try:
            utc_naive(v)
            return None
        except (ValueError, OverflowError):
            pass
    return "an ISO 8601 time (2026-01-31T12:00:00) that UTC can hold"


TIME_FIELDS = ("started_at", "resumed_at", "created_at", "finished_at")


def mapping(v: Any) -> str | None:
    return None if isinstance(v, dict) else "a mapping"


def numbers(item: Callable[[Any], str | None]) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if not isinstance(v, list) or not 1 <= len(v) <= MAX_EPISODES or any(item(x) for x in v):
            return f"a list of 1 to {MAX_EPISODES:,} values, each {item(None)}"
        return None
    return check


def one_of(*allowed: str) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        return None if v in allowed else f"one of {', '.join(allowed)}"
    return check


def nested_ints(depth: int) -> Callable[[Any], bool]:
    """Whether a value is a list nested ``depth`` deep whose leaves are integers (a D-bank's sets)."""
    def ok(v: Any) -> bool:
        if depth == 0:
            return isinstance(v, int) and not isinstance(v, bool)
        return isinstance(v, list) and all(nested_ints(depth - 1)(x) for x in v)
    return ok


SEED_MAX = 2**63 - 1
"""The largest D-bank seed: an op's pinned ``seed`` (agent.augment.hd) or a drawn one (32 bits); it lands in the
runtime's JSON text, not an integer column, so :data:`INT_MAX` does not bound it."""


def seed(v: Any) -> str | None:
    ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= SEED_MAX
    return None if ok else f"an integer in [0, {SEED_MAX:,}]"


BANK = {"place": text(1000), "op": text(200), "seed": seed, "pinned": lambda v: None if isinstance(v, bool) else
         "true or false", "diversity": integer, "strength": lambda v: None if nested_ints(1)(v) and len(v) == 2 else
         "[lo, hi]", "sets": lambda v: None if nested_ints(3)(v) else "a list per strength of lists of integer sets"}


def runtime(v: Any) -> str | None:
    """A mapping; its ``d_banks`` (the D-banks the run sampled from, agent.augment.d_banks) a list of banks."""
    if not isinstance(v, dict):
        return "a mapping"
    banks = v.get("d_banks", [])
    if not isinstance(banks, list) or len(banks) > 1000:
        return "a mapping whose d_banks is a list of at most 1,000 banks"
    for bank in banks:
        if not isinstance(bank, dict) or set(bank) != set(BANK):
            return f"a mapping whose d_banks are mappings of exactly {', '.join(BANK)}"
        for field, field_check in BANK.items():
            problem = field_check(bank[field])
            if problem:
                return f"a mapping whose d_banks' {field} is {problem}"
    return None
