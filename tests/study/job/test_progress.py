"""Progress lines of a run's log (study.job.progress, by the rule of study.read.progress): what each says, from the records a run makes."""

from __future__ import annotations

import io

import numpy as np

from study.job.progress import PREFIX, ProgressRecorder
from study.journal.records import CLOCK_METRIC, SPEED_METRIC
from study.read.progress import eta, remaining_seconds, speed, stamp


class Kept:
    """The records that reach the inner recorder."""

    def __init__(self):
        self.records = []

    def metrics(self, frame, values):
        self.records.append(("metrics", frame, dict(values)))

    def evaluation(self, frame, returns, lengths):
        self.records.append(("eval", frame, list(returns)))

    def schedule(self, step, op):
        self.records.append(("schedule", step, op))


def test_a_timestamped_line_per_episode_and_evaluation_with_the_update_phase_speed_and_eta():
    times = iter([100.0, 110.0, 120.0, 130.0])
    out, inner = io.StringIO(), Kept()
    rec = ProgressRecorder(inner, "abc", total_frames=10_000, out=out, clock=lambda: next(times), seed_frames=1000)
    rec.evaluation(0, [10.0, 20.0], [500, 500])
    rec.metrics(1000, {"episode_return": 412.34, "fps": 99.0})  # the last seed-frame record: the anchor
    rec.metrics(1000, {"q_variance": 0.5})  # a stability record: no episode, no line, no clock
    rec.schedule(7, "pad_crop")  # forwarded as it is
    rec.metrics(3000, {"episode_return": 300.0})  # 2,000 update-phase frames in 10 s
    rec.evaluation(4000, [1.0], [100])
    lines = out.getvalue().splitlines()
    assert [line[len(stamp(0)) + 1:] for line in lines] == [
        f"{PREFIX} abc frame 0/10,000 (0.0%) evaluation return 15.0 ± 5.0 (2 episodes)",
        f"{PREFIX} abc frame 1,000/10,000 (10.0%) episode return 412.3",
        f"{PREFIX} abc frame 3,000/10,000 (30.0%) episode return 300.0 · 200 frames/s · ETA 0:00:35",
        f"{PREFIX} abc frame 4,000/10,000 (40.0%) evaluation return 1.0 (1 episode) · 150 frames/s · ETA 0:00:40",
    ]
    assert lines[2].startswith(stamp(120.0) + " ")
    assert [r[0] for r in inner.records] == ["eval", "metrics", "metrics", "schedule", "metrics", "eval"]
    assert inner.records[1][2] == {"episode_return": 412.34, "fps": 99.0, CLOCK_METRIC: 110.0}
    assert inner.records[4][2] == {"episode_return": 300.0, CLOCK_METRIC: 120.0, SPEED_METRIC: 200.0}


def test_the_eta_counts_down_in_wall_time_between_records():
    assert remaining_seconds(10_000, 3000, 200.0, recorded_at=120.0, now=120.0) == 35.0
    assert remaining_seconds(10_000, 3000, 200.0, recorded_at=120.0, now=150.0) == 5.0
    assert remaining_seconds(10_000, 3000, 200.0, recorded_at=120.0, now=200.0) == 0.0
    assert np.isnan(remaining_seconds(10_000, 3000, float("nan"), 120.0, 130.0))
    assert np.isnan(speed(None, 1.0, 10)) and speed((0.0, 0), 2.0, 10) == 5.0


def test_eta_reads_as_a_clock():
    assert eta(59.6) == "0:01:00" and eta(3 * 86_400 + 3661) == "3d 1:01:01"
    assert eta(float("inf")) == "?" and eta(float("nan")) == "?" and eta(-1) == "?"
