"""The results database. ORM rows never leave this package: callers get plain values and DataFrames."""

from study.store.store import RUN_STATUSES, Store, database_url, default_url

__all__ = ["RUN_STATUSES", "Store", "database_url", "default_url"]
