"""An augmentation for an environment whose frames hold several camera views side by side (CARLA: three
84x84 views in 84x252, the paper's appendix "Setup of CARLA Simulator": "we partition the original
observations ... into three square images ... These individual images are then subjected to DA operations").

The environment says how many views it has (``env.views``); the training loop wraps the run's augmentation
here, so a grid names the same operations for CARLA as for DMC (``pad_crop``, ``rand_pr``, ``cycling``)
and the reports read them alike. The split, the draw and the join are ``multi_view``'s (fusion.MultiView): one
draw per sample shared by the views, as the authors' code. A grid that wants each view drawn on its own writes
the wrapper itself, ``{name: multi_view, views: 3, independent_views: true, op: ...}``, and it is used as written.
"""

from __future__ import annotations

from agent.augment.base import Augmentation
from agent.augment.fusion import MultiView
from agent.augment.ops import NoAugmentation
from agent.errors import ConfigError


def per_view(op: Augmentation, views: int) -> Augmentation:
    """``op`` applied to each of ``views`` square views with one draw per sample for all of them, or ``op``
    itself for a single view, for the identity, or when it is a ``multi_view`` of that many views already."""
    if views == 1 or isinstance(op, NoAugmentation):
        return op
    if isinstance(op, MultiView):
        if op.views == views:
            return op  # the grid chose how the views are drawn (independent_views)
        raise ConfigError(f"augmentation: {op.name} of {op.views} views on an environment of {views} views; "
                          f"give views: {views}, or the operation itself ({op.op.name}): it is applied to each view")
    return MultiView(op=op, views=views)
