"""The one clock of the records and the database: naive UTC.

Journals, exports and database rows hold times without an offset, all in UTC (SQLite keeps no time zone, and
a naive time compares with a naive one only), so every "now" they store comes from :func:`utcnow` and every
time read with an offset is brought to the same form by :func:`naive_utc`.
"""

from __future__ import annotations

import datetime as dt


def naive_utc(when: dt.datetime) -> dt.datetime:
    """``when`` in naive UTC: a time with an offset converted; one without is taken to be UTC already."""
    return when if when.tzinfo is None else when.astimezone(dt.timezone.utc).replace(tzinfo=None)


def utcnow() -> dt.datetime:
    """The time now in naive UTC, the form records and database rows hold."""
    return naive_utc(dt.datetime.now(dt.timezone.utc))
