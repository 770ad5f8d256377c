"""``study augment`` and ``study bench augment`` (issue 3)."""

COMMANDS: list = []
BENCH_COMMANDS: list = []
