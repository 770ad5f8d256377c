"""The cells the paper's figures draw where a claim rests on them, declared once, below the reports: the figure
(:mod:`study.reports.artifacts.findings`, :mod:`study.reports.artifacts.evaluation`, ...) draws them and the claim resting on it
(:mod:`study.read.claims`) is judged on them, so both select the same runs."""

from __future__ import annotations

from agent.augment.vocabulary import FUSION_OPS, HD_OPS
from study.read.cells import Cells
from study.read.study_data import FUSION_SCHEMES

FIXED_STRENGTH = 0.0
"""strength_range of a cell whose strength is one value (no strength diversity)."""
WITHOUT_DA = Cells("w/o DA (the gray line)", {"op": "none"})


def fixed_hd(tasks: tuple[str, ...] = ()) -> Cells:
    """Finding 1's six operations: the -HD ops at two fixed diversities, at 2+ strengths."""
    return Cells("the three -HD ops, each at two fixed diversities (six operations), at 2+ strengths",
                 {"op": HD_OPS, "strength_range": FIXED_STRENGTH}, tasks=tasks, per=("op", "diversity"),
                 groups=6, levels=2)


def strength_ranges(tasks: tuple[str, ...] = ()) -> Cells:
    """Finding 2's cells: the six operations at 2+ strength ranges."""
    return Cells("the three -HD ops, each at two fixed spatial diversities (six operations), at 2+ strength ranges",
                 {"op": HD_OPS}, tasks=tasks, per=("op", "diversity"), groups=6, levels=2)


def spatial(tasks: tuple[str, ...] = ()) -> Cells:
    """Finding 3's cells: the -HD ops at 2+ spatial diversities, at each strength."""
    return Cells("the three -HD ops at 2+ spatial diversities D, at each strength", {"op": HD_OPS}, tasks=tasks,
                 per=("op", "strength"), groups=3, levels=2)


def methods(tasks: tuple[str, ...] = (), *, without_da: bool = True) -> tuple[Cells, ...]:
    """Our methods of Table 1 (CycAug: PadCrop + Rand PR cycled), w/o DA first unless ``without_da`` is false."""
    return ((Cells("w/o DA", {"op": "none"}, tasks=tasks),) if without_da else ()) + (
        Cells("DrQ-V2 (PadCrop)", {"op": "pad_crop"}, tasks=tasks), Cells("Rand PR", {"op": "rand_pr"}, tasks=tasks),
        Cells("CycAug (PC+PR)", {"scheme": "cycling", "ops": "PC+PR"}, tasks=tasks))


SINGLES = Cells("the six operations alone", {"scheme": None, "op": FUSION_OPS}, groups=6)
PAIRS = Cells("pairs of the six under composing, sampling and mixing",
              {"scheme": ("composing", "sampling", "mixing"), "ops": lambda v: isinstance(v, str) and v.count("+") == 1},
              per=("scheme",), groups=3, levels=2)
MORE_TYPES = Cells("CycAug of PadCrop and one other op", {"scheme": "cycling",
                   "ops": lambda v: isinstance(v, str) and v.startswith("PC+") and v.count("+") == 1}, groups=2)
MORE_QUANTITIES = Cells("CycAug of PC+PR and a third op", {"scheme": "cycling",
                        "ops": lambda v: isinstance(v, str) and v.startswith("PC+PR+")}, groups=1)
PROBED_POLICIES = Cells("w/o DA policies (probed)", {"op": "none"})
"""The policies the hardness probes run."""

HARDNESS = (WITHOUT_DA, fixed_hd())
"""Hardness (Finding 1)."""
STRENGTH_DIVERSITY = (WITHOUT_DA, strength_ranges())
"""Strength Diversity (Finding 2)."""
SPATIAL_DIVERSITY = (spatial(),)
"""Spatial Diversity (Finding 3)."""
TYPE_DIVERSITY = (SINGLES, PAIRS)
"""Results of Type Diversity (Finding 4)."""
METHODS = methods()
"""Our four methods: DM Control Results (Table 1) and CARLA Results."""
VARIANCE = (Cells("PC+PR under CycAug, composing, sampling and mixing", {"scheme": FUSION_SCHEMES, "ops": "PC+PR"},
                  groups=4),)
"""Variance (the training stability)."""
SCALABILITY = (MORE_TYPES, MORE_QUANTITIES)
"""scalability."""
PADRESIZE = (PROBED_POLICIES,)
"""PadResize's policies; its probe augmentations: :data:`PADRESIZE_PROBES`."""
PADRESIZE_PROBES = (Cells("PadCrop, pad 4", {"op": "pad_crop", "strength": 4.0}),
                    Cells("PadResize, strength 16", {"op": ("rand_pr", "pad_resize_hd"), "strength": 16.0}))
