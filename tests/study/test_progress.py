"""Progress lines of a run's log (study.progress): what each says, from the records a run makes."""

from __future__ import annotations

import io

from study.progress import PREFIX, ProgressRecorder, eta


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


def test_a_line_per_episode_and_evaluation_with_speed_and_eta():
    times = iter([100.0, 110.0, 120.0])
    out, inner = io.StringIO(), Kept()
    rec = ProgressRecorder(inner, "abc", total_frames=10_000, out=out, clock=lambda: next(times))
    rec.evaluation(0, [10.0, 20.0], [500, 500])
    rec.metrics(1000, {"episode_return": 412.34, "fps": 99.0})
    rec.metrics(1000, {"q_variance": 0.5})  # a stability record: no episode, no line
    rec.schedule(7, "pad_crop")  # forwarded as it is
    rec.metrics(2000, {"episode_return": 300.0})
    lines = out.getvalue().splitlines()
    assert lines == [
        f"{PREFIX} abc frame 0/10,000 (0.0%) evaluation return 15.0 ± 5.0 (2 episodes)",
        f"{PREFIX} abc frame 1,000/10,000 (10.0%) episode return 412.3 · 100 frames/s · ETA 0:01:30",
        f"{PREFIX} abc frame 2,000/10,000 (20.0%) episode return 300.0 · 100 frames/s · ETA 0:01:20",
    ]
    assert [r[0] for r in inner.records] == ["eval", "metrics", "metrics", "schedule", "metrics"]


def test_eta_reads_as_a_clock():
    assert eta(59.6) == "0:01:00" and eta(3 * 86_400 + 3661) == "3d 1:01:01"
    assert eta(float("inf")) == "?" and eta(float("nan")) == "?" and eta(-1) == "?"
