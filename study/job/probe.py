"""The hardness probe (the paper's Hardness = R(pi, M) / R(pi, M_aug)): a second kind of job that
evaluates a finished run's final policy on clean observations and under each augmentation of the
grid's ``probe:`` section, ``episodes`` episodes each, with the same eval-env seeds for every
augmentation (so the ratio compares like with like).

Results go to the database's ``probe_results`` table through the run's journal (so an unreachable
database loses nothing: ``study sync`` lands them), and to ``probe.json`` in the run directory. A journal-only
probe (``direct_db`` false: Slurm on a SQLite database, as for training runs) never opens the database: the
run's config travels with the job and its launcher lands the journal.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, ClassVar

PROBE_FILE = "probe.json"


class AugmentedPolicy:
    """The agent's mean policy acting on augmented observations (what ``evaluate`` calls)."""

    def __init__(self, agent, aug, generator):
        self.agent, self.aug, self.generator = agent, aug, generator

    def act_batch(self, obs, step: int):
        obs = obs.to(self.agent.device)
        return self.agent.act_batch(self.aug(obs, self.generator), step)


@dataclasses.dataclass
class ProbeJob:
    run_id: str
    db_url: str
    run_dir: str
    augmentations: list[dict[str, Any]]
    episodes: int
    device: str = "cpu"
    threads: int = 1
    plugins: list = dataclasses.field(default_factory=list)
    """The grid's plugin modules (``agent.plugins.Plugin.to_dict``): those the run's config records and those
    whose ops the probe evaluates under are imported, each only with the hash it had (agent.plugins.load_checked)."""
    direct_db: bool = True
    """Write the results to the database as they come; False: journal only, never opening the database (the
    launcher's ``direct_db``, as for :class:`study.job.runner.RunJob`), its launcher or ``study sync`` lands them."""
    config: dict | None = None
    """The probed run's resolved RunConfig (to_dict), checked here as any input; None: read it from the database."""
    database: str | None = None
    """The id of the run's database (``Store.database_id``): a journal-only probe appends only to a journal of
    its own database's run (``JournaledRecorder``)."""
    of_done_run: ClassVar[bool] = True
    """Its run is done (what it probes): a pack of jobs (study.launch.packing) runs it, never skips it as done."""

    def __call__(self) -> dict[str, Any]:
        import numpy as np

        from agent.config import RunConfig

        recorder = self._recorder()
        try:
            config = RunConfig.from_dict(self.config if self.config is not None else recorder.run_config())
            self._import_plugins(config)
            step, results = self._evaluate(config)
            clean = results[0]["mean_return"]
            for r in results:
                r["hardness"] = clean / r["mean_return"] if r["mean_return"] else float("inf")
            self._record(recorder, step * config.env.action_repeat, results)
        finally:
            recorder.close()
        out = {"run_id": self.run_id, "step": step, "episodes": self.episodes, "results": results}
        path = Path(self.run_dir) / PROBE_FILE
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(out, indent=1, default=lambda v: float(v) if isinstance(v, np.floating) else v))
        os.replace(tmp, path)
        return out

    def _import_plugins(self, config) -> None:
        from agent.plugins import Plugin, load_checked, ops_of

        given = [Plugin.from_dict(p) for p in self.plugins]
        probed = [{"module": p.module, "sha256": p.sha256} for p in given if set(p.ops) & ops_of(self.augmentations)]
        if config.plugins or probed:
            load_checked(self.run_id, [*config.plugins, *probed], given)

    def _evaluate(self, config) -> tuple[int, list[dict[str, Any]]]:
        """The policy's agent step and, for clean observations then each augmentation: its resolved spec,
        returns, lengths and mean return. (The simulate executor replaces this step.)"""
        import numpy as np
        import torch

        from agent import augment, envs
        from agent.checkpoint import Checkpoint
        from agent.drqv2 import DrQV2Agent
        from agent.train import evaluate

        torch.set_num_threads(self.threads)
        seeds = np.random.SeedSequence([config.seed, 2]).generate_state(self.episodes)  # not the training evals'
        probe_envs = lambda: [envs.make(config.task, int(s), config.env) for s in seeds]  # noqa: E731
        with envs.closing_all([envs.make(config.task, int(seeds[0]), config.env)]) as (shape,):
            agent = DrQV2Agent(shape.observation_shape, shape.action_shape, augment.build("none"),
                               config.agent, device=self.device, seed=config.seed)
        step = Checkpoint(Path(self.run_dir) / "checkpoint").load_policy(agent)
        agent.train(False)
        results = []
        for spec in [{"name": "none"}, *self.augmentations]:
            op = augment.build(spec, seed=config.seed)  # the probed run's D-banks
            policy = AugmentedPolicy(agent, op, torch.Generator(agent.device).manual_seed(config.seed))
            with envs.closing_all(probe_envs()) as episodes:
                returns, lengths = evaluate(policy, episodes, step)
            results.append({"augmentation": augment.build(spec).spec(), "returns": returns, "lengths": lengths,
                            "mean_return": float(np.mean(returns))})
        return step, results

    def _recorder(self):
        from study.job.recorder import JournaledRecorder

        return JournaledRecorder(self.run_id, self.run_dir, self.db_url, direct=self.direct_db,
                                 database=self.database)

    @staticmethod
    def _record(recorder, frame: int, results: list[dict[str, Any]]) -> None:
        recorder.attempt = recorder.last_attempt()  # the probed policy's attempt
        for r in results:
            recorder.probe(frame, r["augmentation"], strength_of(r["augmentation"]), r["returns"])


def strength_of(spec: dict[str, Any]) -> float:
    """The strength a probe is filed under: the op's own strength parameter (``Augmentation.strength_param``;
    a range's midpoint), 0 for an op without one (none)."""
    from agent.augment import strength_of as op_strength

    value = op_strength(spec)
    return 0.0 if math.isnan(value) else value
