"""Augmentations and fusion schemes; build one from a grid spec with :func:`build`.

The paper's abbreviations (PC, PR, CS, Tr, Ro, Co, as in its fusion table) are accepted as names
too; :data:`PAPER_ABBREVIATIONS` says which op each one means.
"""

from agent.augment import fusion, geometric, hd, ops, photometric  # noqa: F401  (register the operations)
from agent.augment.base import (
                                AUGMENTATIONS,
                                Augmentation,
                                Params,
                                bank_seed,
                                build,
                                d_banks,
                                describe,
                                paper_abbreviations,
                                register,
                                strength_of,
)

PAPER_ABBREVIATIONS: dict[str, str] = paper_abbreviations()
"""The paper's six abbreviations -> op names, as the ops declare them."""

__all__ = ["AUGMENTATIONS", "PAPER_ABBREVIATIONS", "Augmentation", "Params", "bank_seed", "build", "d_banks", "describe",
           "paper_abbreviations", "register", "strength_of"]
