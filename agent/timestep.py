"""What an environment returns at each agent step, DMC's and CARLA's alike (:mod:`agent.envs`,
:mod:`agent.carla`)."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class TimeStep:
    """One agent step: the newest frame ``(3, H, W)`` uint8 and the stacked observation ``(3k, H, W)``."""

    frame: np.ndarray
    observation: np.ndarray
    reward: float
    discount: float
    first: bool
    last: bool
