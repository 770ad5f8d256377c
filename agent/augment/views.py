"""An augmentation for an environment whose frames hold several camera views side by side (CARLA: three
84x84 views in 84x252, the paper's appendix "Setup of CARLA Simulator": "we partition the original
observations ... into three square images ... These individual images are then subjected to DA operations").

The environment says how many views it has (``env.views``); the training loop wraps the run's augmentation
here, so a grid names the same operations for CARLA as for DMC (``pad_crop``, ``rand_pr``, ``cycling``)
and the reports read them alike. The split, per-view draw and join are ``multi_view``'s (fusion.MultiView).
"""

from __future__ import annotations

from agent.augment.base import Augmentation
from agent.augment.fusion import MultiView
from agent.augment.ops import NoAugmentation
from agent.errors import ConfigError


def per_view(op: Augmentation, views: int) -> Augmentation:
    """``op`` applied to each of ``views`` square views on its own (its parameters drawn per view), or ``op``
    itself for a single view or for the identity."""
    if views == 1 or isinstance(op, NoAugmentation):
        return op
    if isinstance(op, MultiView):
        raise ConfigError(f"augmentation: {op.name} on an environment of {views} views would split each view "
                          f"again; give the operation itself ({op.op.name}): it is applied to each view")
    return MultiView(op=op, views=views)
