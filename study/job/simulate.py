"""The simulate executor: plausible, seeded results for every run of a real grid, in seconds, through the
real recorder, journal and ingest path (``study launch GRID --executor simulate``, ``study probe GRID
--executor simulate``, and ``study bench report``'s paper-scale database).

Nothing is trained: a run's results follow the model below, whose effects are planted so that a reader
of a simulated report can check that every figure shows what its grid varies. Simulated runs say so
where results are kept: ``runs.device`` is ``simulated``, ``runs.code_version`` starts with
``simulated``, and ``runs.runtime`` has ``simulated: true`` and the model's name; every report drawn
from them says so on its index page and in a corner of every figure.

The planted effects (:data:`MODEL`):

- A run's level is its task's base return (200-800, fixed per task) times the quality of its
  augmentation, at most 1000; its evaluation returns rise towards that level as ``1 - exp(-4 f / B)``
  over its budget ``B`` frames.
- Quality of an op: a base (:data:`BASE`; w/o DA 0.40), times ``exp(-k * strength)`` (hardness: it
  falls with strength, ``k`` per op in :data:`HARDNESS` per unit of the op's strength), times
  ``exp(-k * (hi - lo) / 4)`` for a strength range (strength diversity lowers it, since it raises the
  highest hardness), times ``1 - 0.4 / D**0.8`` for a spatial diversity D (it rises with D; unlimited: 1).
- A fusion scheme: :data:`SCHEMES` times the mean quality of its members; CycAug is best, so the planted
  best method of Table 1 on every task is CycAug, then Rand PR, DrQ-V2 (PadCrop) and w/o DA.
- Q variance and Q-target variance (stability grids): :data:`VARIANCE` per scheme, growing over training.
- A probe (hardness): the return under an augmentation is the clean return divided by
  ``1 + k * strength``, so hardness is linear in strength with slope ``k``.
- Noise: a run's level varies by 2% (seeded by its run id), each episode by 2% of the level.

Plant profiles (:data:`PROFILES`, chosen by ``$AUGSTUDY_SIMULATE_PROFILE`` or ``study.launch.rehearsal.simulate_grids(plant=)``) plant
the paper's claims on purpose, to calibrate the claim verdicts (:mod:`study.read.claims`): ``as_paper``
makes every claim true as the paper states it, ``reversed`` makes each directional claim false the other way,
``null`` gives every compared pair of cells the same expected score. Under a profile a run's level varies from
seed to seed as the published DrQ-v2 runs of its task do (``paper_data/drqv2_spread.csv``: std / mean over
seeds at their last frame, from the reference curves; the median for tasks not there), not by 2%.
The default, ``planted``, is the model above.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import math
import os
import socket
from pathlib import Path
from typing import Any

import numpy as np

from study.job.probe import ProbeJob
from study.job.runner import RunJob

MODEL = "planted-effects-1"
DEVICE = "simulated"
BASE = {"none": 0.40, "pad_crop": 1.0, "rand_pr": 1.0, "pad_resize_hd": 1.0, "crop_shift_hd": 0.95,
        "translate_hd": 0.92, "rotate": 0.75, "cutout": 0.72, "color_jitter": 0.65}
"""Quality of an op at strength 0 (before hardness); ops not listed: 0.7."""
HARDNESS = {"pad_crop": 1 / 20, "rand_pr": 1 / 100, "pad_resize_hd": 1 / 80, "crop_shift_hd": 1 / 50,
            "translate_hd": 1 / 35, "rotate": 1 / 40, "cutout": 1 / 60, "color_jitter": 1 / 0.8}
"""Hardness per unit of an op's strength (per pixel, degree or fraction, the op's ``strength_unit``)."""
SCHEMES = {"composing": 0.85, "sampling": 0.9, "mixing": 0.8, "cycling": 1.1}
VARIANCE = {"cycling": 0.5, "sampling": 2.5, "composing": 1.8, "mixing": 1.5}
RUN_NOISE, EPISODE_NOISE = 0.02, 0.02
PROFILE_ENV = "AUGSTUDY_SIMULATE_PROFILE"
SPREAD = Path(__file__).resolve().parents[1] / "reports" / "paper_data" / "drqv2_spread.csv"


@dataclasses.dataclass(frozen=True)
class Profile:
    """Signs of the planted effects: +1 as the paper states it, -1 reversed, 0 none (equal expected scores)."""

    name: str
    sign: int

    @property
    def planted(self) -> bool:
        return self.name == "planted"


PROFILES = {"planted": Profile("planted", 1), "as_paper": Profile("as_paper", 1),
            "reversed": Profile("reversed", -1), "null": Profile("null", 0)}
MODERATE_BONUS, FUSION_LOSS, CYCLING_GAIN, QUANTITY_GAIN = 0.8, 0.2, 0.12, 0.3
"""The profiles' effect sizes: a moderate strength range's bump at its peak (Finding 2), a fused pair's loss
against the better of its ops in the paper's order (Finding 4), CycAug's gain over the mean of its ops (Table 1,
CARLA), and its gain per op beyond two (scalability's more quantities)."""
PROBE_PR_HARDNESS = {1: 1 / 100, -1: 1 / 50, 0: 1 / 80}
"""Rand PR's probe hardness per unit of strength by sign: below PadCrop's at pad 4 vs 16 (as the paper), above
it, or equal (1 + 16 k = 1 + 4 / 20)."""
CYCLING_VARIANCE = {1: VARIANCE["cycling"], -1: 4.0, 0: 1.8}
"""CycAug's Q variance by sign; the other schemes keep :data:`VARIANCE` (1.8 under ``null``)."""


def profile(name: str | None = None) -> Profile:
    """The plant profile ``name`` (default: ``$AUGSTUDY_SIMULATE_PROFILE``, else ``planted``)."""
    name = name or os.environ.get(PROFILE_ENV) or "planted"
    if name not in PROFILES:
        raise ValueError(f"{PROFILE_ENV}: unknown plant profile {name!r}; valid: {', '.join(PROFILES)}")
    return PROFILES[name]


@functools.cache
def _spread() -> dict[str, float]:
    with open(SPREAD, newline="", encoding="utf-8") as f:
        return {row["task"]: float(row["cv"]) for row in csv.DictReader(f)}


def run_noise(task: str, plant: Profile) -> float:
    """Relative seed-to-seed spread of a run's level: 2% (planted), else the published DrQ-v2 runs' on ``task``."""
    if plant.planted:
        return RUN_NOISE
    spread = _spread()
    return spread.get(task, float(np.median(list(spread.values()))))


EPISODE_FRAMES = 1000
"""Frames of one DMC episode (the suite's time limit): updates wait for the first finished episode."""


def quality(spec: dict[str, Any], plant: Profile | None = None) -> float:
    """The planted quality of a resolved augmentation spec (see the module doc) under ``plant``."""
    from agent.augment.vocabulary import cell_attributes

    plant = plant or PROFILES["planted"]
    if not plant.planted:
        return _profile_quality(spec, plant)
    a = cell_attributes(spec)
    if a["scheme"]:
        return SCHEMES.get(a["scheme"], 0.8) * float(np.mean([quality(_spec(m)) for m in spec.get("ops", [])]))
    k = HARDNESS.get(a["op"], 1 / 40)
    q = BASE.get(a["op"], 0.7)
    if not math.isnan(a["strength"]):
        q *= math.exp(-k * a["strength"]) * math.exp(-k * a["strength_range"] / 4)
    if not math.isnan(a["diversity"]) and math.isfinite(a["diversity"]):
        q *= 1 - 0.4 / a["diversity"] ** 0.8
    return q


def _profile_quality(spec: dict[str, Any], plant: Profile) -> float:
    """Quality under a profile: the planted model with each effect's sign set by the profile; under ``null``
    every op has the same base and no effect moves a score."""
    from agent.augment.vocabulary import FUSION_OPS, cell_attributes  # Finding 4's "better" op: first there

    a, s = cell_attributes(spec), plant.sign
    members = [_spec(m) for m in spec.get("ops", [])] if a["scheme"] else []
    if a["scheme"] == "cycling":
        gain = (1 + CYCLING_GAIN * s) * (1 + QUANTITY_GAIN * s * (len(members) - 2))
        return gain * float(np.mean([_profile_quality(m, plant) for m in members]))
    if a["scheme"]:
        first = min(members, key=lambda m: FUSION_OPS.index(m["name"]) if m["name"] in FUSION_OPS else 99)
        return (1 - FUSION_LOSS * s) * _profile_quality(first, plant)
    if a["op"] == "none":
        return BASE["none"]
    q = BASE.get(a["op"], 0.7) if s else 1.0
    k = HARDNESS.get(a["op"], 1 / 40) * s
    if not math.isnan(a["strength"]):
        u = min(1.0, a["strength_range"] / (2 * a["strength"])) if a["strength"] > 0 else 0.0
        q *= math.exp(-k * a["strength"]) * math.exp(-k * a["strength_range"] / 4) * (1 + MODERATE_BONUS * s * u * (1 - u))
    if not math.isnan(a["diversity"]) and math.isfinite(a["diversity"]):
        q *= (1 - 0.4 / a["diversity"] ** 0.8) ** s
    return q


def task_base(task: str) -> float:
    """A task's planted base return, 200 to 800, the same in every study."""
    return 200.0 + int(hashlib.sha256(task.encode()).hexdigest()[:6], 16) % 601


def level(config, plant: Profile | None = None) -> float:
    return min(1000.0, task_base(config.task) * quality(config.augmentation, plant))


def _spec(member: Any) -> dict[str, Any]:
    from agent import augment

    return augment.build(member).spec()


def _rng(*parts: Any) -> np.random.Generator:
    return np.random.default_rng(int(hashlib.sha256(repr(parts).encode()).hexdigest()[:16], 16))


def schedule(config) -> list[tuple[int, str]]:
    """``[(agent step, op)]``: when the active op changes at an update step, as the training loop records it."""
    from agent import augment

    aug = augment.build(config.augmentation)
    every = config.agent.update_every_steps
    # The first update: past the seed frames, once an episode has finished (the replay samples finished ones).
    start = max(config.agent.seed_frames // config.env.action_repeat, EPISODE_FRAMES // config.env.action_repeat)
    first = -(-start // every) * every
    interval = getattr(aug, "interval_steps", None)
    candidates = [first] + ([-(-t // every) * every for t in range(interval, config.train_steps, interval)]
                            if interval else [])
    out, active = [], None
    for step in sorted(set(c for c in candidates if first <= c < config.train_steps)):
        aug.set_step(step)
        if aug.active != active:
            active = aug.active
            out.append((step, active))
    return out


def variance(scheme: str | None, plant: Profile) -> float:
    """The planted Q variance scale of a fusion scheme under ``plant``."""
    if plant.planted:
        return VARIANCE.get(scheme, 1.0)
    if scheme == "cycling":
        return CYCLING_VARIANCE[plant.sign]
    return VARIANCE.get(scheme, 1.0) if plant.sign else CYCLING_VARIANCE[0]


def probe_hardness(name: str, plant: Profile) -> float:
    """Probe hardness per unit of strength of op ``name`` under ``plant``."""
    if name in ("rand_pr",) and not plant.planted:
        return PROBE_PR_HARDNESS[plant.sign]
    return HARDNESS.get(name, 1 / 40)


@dataclasses.dataclass
class SimulatedRunJob(RunJob):
    """A :class:`RunJob` whose training is the model above: same journal records, no environment or network."""

    def _setup(self) -> str:
        return DEVICE

    def _recorder(self):
        from study.job.recorder import JournaledRecorder

        # Journal only, fsync'd once: the launcher lands every simulated journal in one sync.
        return JournaledRecorder(self.run_id, self.run_dir, self.db_url, direct=False, durable=False,
                                 database=self.database)

    def _start(self, recorder, device: str, config: dict, runtime: dict):
        recorder.start(host=socket.gethostname(), pid=0, device=device, job_id=None,
                       code_version=f"simulated ({MODEL}) {self.code_version}", log_path=None, config=config,
                       runtime=runtime)
        return None

    def _runtime(self, device: str, speed) -> dict:
        return {"simulated": True, "model": MODEL, "profile": profile().name, "speed": dataclasses.asdict(speed)}

    def _train(self, config, recorder, device: str, checkpoint, speed):
        from study.job import tensorboard_events

        with tensorboard_events.live(recorder, self.run_dir, enabled=self.tensorboard, run_id=self.run_id,
                                     config=config.to_dict()) as teed:
            return self._simulate(config, teed)

    def _simulate(self, config, recorder):
        from agent.train import Summary

        plant = profile()
        rng = _rng(self.run_id, MODEL) if plant.planted else _rng(self.run_id, MODEL, plant.name)
        target = max(0.0, level(config, plant) * rng.normal(1.0, run_noise(config.task, plant)))
        scheme = config.augmentation.get("name")
        for step, op in schedule(config):
            recorder.schedule(step, op)
        final = math.nan
        for frame in config.eval_frames():
            mean = target * (1 - math.exp(-4.0 * frame / config.final_frame))
            returns = np.clip(mean + rng.normal(0, EPISODE_NOISE * max(target, 1.0), config.eval_episodes), 0, 1000)
            if frame:
                values = {"episode_return": float(returns[0]), "critic_loss": float(1.0 / (1 + frame / 1e5))}
                if config.stability_every_updates:
                    growth = 0.2 + frame / config.final_frame
                    base = variance(scheme, plant) * growth * rng.lognormal(0, 0.1)
                    values.update(q_variance=base, q_target_variance=1.3 * base)
                recorder.metrics(frame, values)
            recorder.evaluation(frame, [float(r) for r in returns], [500] * config.eval_episodes)
            final = float(np.mean(returns))
        updates = max(0, (config.train_steps - config.agent.seed_frames // config.env.action_repeat)
                      // config.agent.update_every_steps)
        return Summary(frames=config.final_frame, updates=updates, final_eval_return=final, wall_seconds=0.0)


@dataclasses.dataclass
class SimulatedProbeJob(ProbeJob):
    """A :class:`ProbeJob` whose evaluations follow the model above (hardness linear in strength)."""

    def _evaluate(self, config) -> tuple[int, list[dict[str, Any]]]:
        from agent import augment

        plant = profile()
        rng = _rng(self.run_id, MODEL, "probe") if plant.planted else _rng(self.run_id, MODEL, "probe", plant.name)
        clean = max(1.0, level(config, plant) * rng.normal(1.0, run_noise(config.task, plant)))
        results = []
        for spec in [{"name": "none"}, *self.augmentations]:
            spec = augment.build(spec).spec()
            strength = augment.strength_of(spec)
            k = probe_hardness(spec["name"], plant)
            mean = clean / (1 + (0.0 if math.isnan(strength) else k * strength))
            returns = [float(r) for r in np.clip(mean + rng.normal(0, EPISODE_NOISE * clean, self.episodes), 0, 1000)]
            results.append({"augmentation": spec, "returns": returns, "lengths": [500] * self.episodes,
                            "mean_return": float(np.mean(returns))})
        return config.train_steps, results
