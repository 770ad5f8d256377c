"""One look for every figure of a report: a fixed colour and marker per method and op, the paper's order in
legends, frames written as 100k / 1.5M, legends outside the data, one y-range per figure where its panels
show one quantity.

A method is what a figure compares (an op, a fusion scheme, DrQ-v2's published curves); the palette is keyed
by the op's (or scheme's) registry name so that the same method has the same colour in every figure, and
the legend lists methods in the paper's order: w/o DA, DrQ-v2's PadCrop, Rand PR, CycAug, then the other ops
of its fusion table, the -HD ops and the fusion schemes. Levels of one quantity (strengths, ranges, D) are
ordered, so they take a sequential colour map instead.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import matplotlib as mpl
from matplotlib.ticker import FuncFormatter

from agent.augment import AUGMENTATIONS

WITHOUT_DA_GREY = "#7f7f7f"
PUBLISHED = "published"
"""The method key of DrQ-v2's published curves (``study import drqv2-curves``)."""
_PAPER_ORDER = ("none", "pad_crop", "rand_pr", "cycling",  # the four of Table 1 and DMC Training
                "crop_shift_hd", "translate_hd", "rotate", "cutout",  # the fusion table's other ops
                "pad_resize_hd", "composing", "sampling", "mixing", "color_jitter", "multi_view")
_FIXED = {"none": WITHOUT_DA_GREY, "pad_crop": "#1f77b4", "rand_pr": "#ff7f0e", "cycling": "#d62728",
          PUBLISHED: "#222222"}
_OTHERS = ("#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#393b79", "#637939", "#8c6d31",
           "#843c39", "#7b4173", "#3182bd", "#e6550d", "#31a354", "#756bb1")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p")


def order() -> tuple[str, ...]:
    """Every method key in the paper's order (then any op the registry holds that the paper does not)."""
    return (*_PAPER_ORDER, *[n for n in AUGMENTATIONS if n not in _PAPER_ORDER], PUBLISHED)


def color(method: str) -> str:
    """The method's colour, the same in every figure (w/o DA always grey)."""
    if method in _FIXED:
        return _FIXED[method]
    rest = [n for n in order() if n not in _FIXED]
    return _OTHERS[rest.index(method) % len(_OTHERS)] if method in rest else "#555555"


def marker(method: str) -> str:
    keys = order()
    return _MARKERS[keys.index(method) % len(_MARKERS)] if method in keys else "o"


def _gid(handle) -> str:
    """The method key a legend handle was drawn with (``gid``); containers (error bars) carry none."""
    return (handle.get_gid() if hasattr(handle, "get_gid") else None) or ""


def rank(method: str) -> int:
    """Sort key of a method in legends (the paper's order; unknown methods last)."""
    keys = order()
    return keys.index(method) if method in keys else len(keys)


def sorted_methods(methods: Iterable[str]) -> list[str]:
    return sorted(set(methods), key=lambda m: (rank(m), m))


def level_colors(levels: Sequence[float]) -> dict[float, tuple]:
    """Ordered levels (strengths, ranges, D) -> colours of a sequential map, the lowest light, the highest dark."""
    cmap = mpl.colormaps["viridis"]
    finite = sorted({v for v in levels if not (isinstance(v, float) and math.isnan(v))},
                    key=lambda v: (math.isinf(v), v))
    n = max(len(finite) - 1, 1)
    return {v: cmap(0.85 - 0.75 * i / n) for i, v in enumerate(finite)}


def frames(value: float, _pos=None) -> str:
    """Environment frames as the paper writes them: 0, 250k, 1M, 1.5M."""
    if value == 0:
        return "0"
    if abs(value) >= 1e6:
        return f"{value / 1e6:g}M"
    if abs(value) >= 1e3:
        return f"{value / 1e3:g}k"
    return f"{value:g}"


FRAMES_FORMATTER = FuncFormatter(frames)


def legend(ax, **kw) -> None:
    """A legend for ``ax`` when it has two or more entries (one would repeat the title), outside the data
    (right of the panel), in the paper's order when the entries carry a ``gid`` method key."""
    handles, labels = ax.get_legend_handles_labels()
    if len(handles) < 2:
        return
    pairs = sorted(zip(handles, labels, strict=True), key=lambda p: rank(_gid(p[0])))
    handles, labels = [p[0] for p in pairs], [p[1] for p in pairs]
    kw.pop("ncol", None)
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=7, **kw)


def share_y(axes: Iterable) -> None:
    """One y-range over the given panels (those with data), so that panels of one quantity compare."""
    live = [ax for ax in axes if ax.get_visible() and (ax.lines or ax.collections or ax.patches)]
    if len(live) < 2:
        return
    low = min(ax.get_ylim()[0] for ax in live)
    high = max(ax.get_ylim()[1] for ax in live)
    for ax in live:
        ax.set_ylim(low, high)


def key(op: str | None, scheme: str | None = None, published: str | None = None) -> str:
    """The method key of a run: its scheme (fusion), else its op; published curves are one method."""
    return PUBLISHED if isinstance(published, str) else (scheme or op or "none")


def figure_legend(axes, ncol: int = 4) -> None:
    """One legend for the whole figure, below its panels, entries gathered from every panel once (by label)
    in the paper's order: for figures whose panels compare the same methods."""
    seen: dict[str, object] = {}
    axes = list(axes)
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    if not seen or not axes:
        return
    pairs = sorted(seen.items(), key=lambda p: (rank(_gid(p[1])), p[0]))
    fig = axes[0].figure
    fig.legend([h for _, h in pairs], [label for label, _ in pairs], loc="lower center", frameon=False,
               ncol=min(ncol, len(pairs)), bbox_to_anchor=(0.5, 0.0))
    rows = (len(pairs) - 1) // ncol + 1
    needed = 0.15 + 0.18 * rows  # inches: a legend row is about 0.18 in; the figure grows to hold them
    height = fig.get_figheight() + needed
    fig.set_figheight(height)
    fig.augstudy_bottom = needed / height


def short_label(cell: str) -> str:
    """A cell's label without the axis prefix every cell of a grid shares: ``crop_shift_hd, diversity=4``."""
    return cell.replace("augmentation.name=", "").replace("augmentation.", "").replace("augmentation=", "")


def cell_looks(cells: Sequence[str]) -> dict[str, dict]:
    """A colour and line style per cell of one study, none repeated: tab20's 20 colours, then again dashed
    (for a study's own cells, which are not one method each)."""
    palette = mpl.colormaps["tab20"].colors
    dashes = ("-", "--", ":", "-.")
    return {cell: {"color": palette[i % len(palette)], "ls": dashes[(i // len(palette)) % len(dashes)]}
            for i, cell in enumerate(cells)}
