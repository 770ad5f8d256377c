"""``study bench agent --tiny`` runs end to end on CPU and prints every figure (never asserts a timing)."""

from __future__ import annotations

import io
import json
import math
import re
import subprocess
import sys

from rich.console import Console

from study.commands.bench_agent import figures_table

FIGURES = ["update_s_ours", "update_s_plain", "update_speedup", "updates_per_s_ours", "updates_per_s_plain",
           "env_steps_per_s", "train_frames_per_s_ours", "train_frames_per_s_plain",
           "end_to_end_frames_per_s_ours", "end_to_end_frames_per_s_plain", "replay_bytes_per_transition_ours",
           "replay_bytes_per_transition_plain", "replay_sample_fraction_of_update", "peak_rss_bytes",
           "max_relative_loss_gap", "replay_rss_delta_bytes"]


def test_tiny_bench_prints_every_figure():
    out = subprocess.run([sys.executable, "-m", "study", "bench", "agent", "--tiny", "--json", "--threads", "1"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in FIGURES:
        assert isinstance(result[key], (int, float)) and math.isfinite(result[key]) and result[key] > 0, key
    assert result["replay_bytes_per_transition_ours"] <= 21_500
    assert result["replay_bytes_per_transition_plain"] / result["replay_bytes_per_transition_ours"] > 2.99
    assert result["max_relative_loss_gap"] < 1e-2  # the same maths, measured at the paper's 84x84
    # The table a person reads gives sizes in MB/GB, never a count of bytes.
    console = Console(file=io.StringIO(), width=120)
    console.print(figures_table(result, tiny=True))
    rows = {line.split("│")[1].strip(): line.split("│")[2].strip() for line in console.file.getvalue().splitlines()
            if line.count("│") >= 4}
    assert re.fullmatch(r"[\d,.]+ (MB|GB)", rows["peak RSS"]), rows
    assert str(result["peak_rss_bytes"]) not in console.file.getvalue()

