"""Claims: a run executes once however many launchers ask for it. A launcher claims a run for a lease that its
job renews (the heartbeat); a lease that lapses lets another launcher claim the run."""

from __future__ import annotations

import datetime as dt
import os
import sys
from collections.abc import Sequence

from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session

from study.clock import utcnow
from study.store.engine import Database, chunks
from study.store.models import RunRow


def _lease_seconds(default: float = 300.0) -> float:
    """``AUGSTUDY_LEASE_SECONDS`` if set (10 to 86,400 s; every launcher, job and ``status`` of a database must
    agree), else ``default``: a value outside that is said on stderr, once, and the default holds."""
    text = os.environ.get("AUGSTUDY_LEASE_SECONDS")
    if text is None:
        return default
    try:
        value = float(text)
        if not 10 <= value <= 86_400:
            raise ValueError
    except ValueError:
        print(f"augstudy: AUGSTUDY_LEASE_SECONDS={text!r} ignored: allowed are 10 to 86400 seconds; using {default:g}",
              file=sys.stderr)
        return default
    return value


LEASE_SECONDS = _lease_seconds()
"""How long a launcher's claim on a run holds without a heartbeat, in seconds (jobs renew it every
HEARTBEAT_SECONDS); ``AUGSTUDY_LEASE_SECONDS`` changes it (tests; clusters whose database is slow to reach)."""
HEARTBEAT_SECONDS = LEASE_SECONDS / 5
"""How often a running job renews its claim (its heartbeat), in seconds."""
STALLED_SECONDS = HEARTBEAT_SECONDS * 2.5
"""A running run whose last heartbeat is older than this, in seconds, is shown as stalled (``study status``);
once its lease lapses it is recovered as preempted."""


class Leases(Database):
    """The part of :class:`study.store.Store` that holds launchers' claims on runs."""

    def claim(self, run_ids: Sequence[str], owner: str, seconds: float = LEASE_SECONDS) -> list[str]:
        """Claim the unfinished runs of ``run_ids`` that no other launcher's lease holds, for ``seconds``;
        return those claimed. Each claim is one conditional UPDATE: of launchers racing for a run, one wins."""

        def work(s: Session) -> list[str]:
            now, got = utcnow(), []
            for rid in run_ids:
                result = s.execute(update(RunRow).where(
                    RunRow.id == rid, RunRow.status != "done",
                    or_(RunRow.lease_owner.is_(None), RunRow.lease_owner == owner, RunRow.lease_until.is_(None),
                        RunRow.lease_until <= now))
                    .values(lease_owner=owner, lease_until=now + dt.timedelta(seconds=seconds)))
                if result.rowcount:
                    got.append(rid)
            return got

        return self.write(work)

    def renew_leases(self, owner: str, seconds: float = LEASE_SECONDS, run_id: str | None = None) -> bool:
        """The heartbeat: extend every unfinished claim of ``owner`` by ``seconds`` from now. Returns whether
        ``owner`` still holds ``run_id`` (the job's own run; True when None): False once another launcher
        took it (this one's lease lapsed), and the job must stop."""

        def work(s: Session) -> bool:
            s.execute(update(RunRow).where(RunRow.lease_owner == owner, RunRow.status != "done")
                      .values(lease_until=utcnow() + dt.timedelta(seconds=seconds)))
            return run_id is None or s.scalar(select(RunRow.lease_owner).where(RunRow.id == run_id)) == owner

        return self.write(work)

    def release(self, owner: str, run_ids: Sequence[str] | None = None) -> None:
        """Drop ``owner``'s claims (on ``run_ids``, or all)."""

        def work(s: Session) -> None:
            q = update(RunRow).where(RunRow.lease_owner == owner)
            for chunk in chunks(list(run_ids), 500) if run_ids is not None else [None]:
                s.execute((q if chunk is None else q.where(RunRow.id.in_(chunk)))
                          .values(lease_owner=None, lease_until=None))

        self.write(work)
