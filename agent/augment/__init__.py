"""Augmentations and fusion schemes; build one from a grid spec with :func:`build`."""

from agent.augment import ops  # noqa: F401  (registers the operations)
from agent.augment.base import AUGMENTATIONS, Augmentation, Params, build, register

__all__ = ["AUGMENTATIONS", "Augmentation", "Params", "build", "register"]
