"""Pure analysis functions over arrays and DataFrames (rliable style: shapes documented)."""

DEFAULT_REPS = 2000
"""Bootstrap repetitions by default (rliable's own default, 50,000, is slower and changes little).
Here, not in ``stats``, so that the command line can show it without importing rliable."""
PROTOCOLS = ("episodes", "runs")
"""How final scores are counted (``study report paper --protocol``, ``results.final_scores(protocol=)``), the default
first, for reports and the notebook API alike: episodes (the paper's: a row per final evaluation episode of every
counted run), runs (a row per run: the mean of its final episodes)."""
