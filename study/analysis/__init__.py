"""Pure analysis functions over arrays and DataFrames (rliable style: shapes documented)."""

DEFAULT_REPS = 2000
"""Bootstrap repetitions by default (rliable's own default, 50,000, is slower and changes little).
Here, not in ``stats``, so that the command line can show it without importing rliable."""
