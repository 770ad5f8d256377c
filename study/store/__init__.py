"""The results database. ORM rows never leave this package: callers get plain values and DataFrames."""

from study.store.engine import database_url, default_url
from study.store.models import RUN_STATUSES
from study.store.store import Store

__all__ = ["RUN_STATUSES", "Store", "database_url", "default_url"]
