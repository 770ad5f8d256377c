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
import re
from collections.abc import Iterable, Mapping, Sequence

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

TEXT_WIDTH_IN = 5.5
"""The paper's text width in inches (NeurIPS 2023: ``\\textwidth`` 5.5 in); a figure is drawn at the width the
paper prints it, so that its PDF goes in with ``\\includegraphics[width=...]`` at its fonts' own sizes."""
NARROWEST = 0.5
"""Figures the paper prints narrower than this fraction of the text width (Motivation's wrapfigure, 0.245) are
drawn at it: below it, a legend and axis labels no longer fit beside the data."""
PRINT_FONTS = {"font.size": 7, "axes.titlesize": 7.5, "axes.labelsize": 7, "xtick.labelsize": 6.5,
               "ytick.labelsize": 6.5, "legend.fontsize": 6.5, "figure.titlesize": 8.5, "lines.linewidth": 1.2,
               "lines.markersize": 3.5, "axes.linewidth": 0.6}
"""Point sizes at print size: the paper's figures set text at about 6-8 pt under 10 pt body text."""
PNG_DPI = 160
"""A figure at the full text width is then 880 px wide on the report site (sharp at its size; 220 would cost a fifth more
time per figure)."""


LOWEST_PANEL_IN = 1.6
"""A panel is at least this tall at print size (inches): below it, a title, ticks and a label leave no data."""


def print_size(paper_width: float, grid: tuple[int, int], panel: tuple[float, float]) -> tuple[float, float]:
    """Width and height in inches of a figure the paper prints at ``paper_width`` (a fraction of the text width),
    with ``grid`` (rows, cols) panels of the aspect ``panel`` (width, height), none lower than LOWEST_PANEL_IN."""
    rows, cols = grid
    width = TEXT_WIDTH_IN * max(paper_width, NARROWEST)
    return width, rows * max(width / cols * panel[1] / panel[0], LOWEST_PANEL_IN)


def fit_to_print(axes) -> None:
    """Make a drawn grid of panels (a 2-D array of axes) read at print size. A y label that every panel shares
    is written once, beside the figure; one the next panel of a row repeats, on the first panel only; an x label
    every panel of a column shares, on its lowest. Titles and labels wrap to their panel's size."""
    rows, cols = axes.shape
    live = [[ax if ax.get_visible() else None for ax in row] for row in axes]
    shown = [ax for row in live for ax in row if ax is not None]
    fig = axes[0, 0].figure
    if rows > 1 and len(shown) > 1 and len({ax.get_ylabel() for ax in shown}) == 1 and shown[0].get_ylabel():
        fig.supylabel(shown[0].get_ylabel(), x=0.0, ha="left", fontsize=mpl.rcParams["axes.labelsize"])
        fig.augstudy_left = 0.2 / fig.get_figwidth()  # inches kept for it
        for ax in shown:
            ax.set_ylabel("")
    _drop_repeated_labels(live)
    # The room a panel gets once labels, ticks and legends have theirs (tight_layout runs after this)
    _wrap_texts(shown, 0.7 * fig.get_figwidth() / cols, 0.65 * fig.get_figheight() / rows)


def _drop_repeated_labels(live: list[list]) -> None:
    """A y label the next panel of a row repeats goes from that panel; an x label every panel of a column
    shares stays on its lowest only (``live``: rows of axes, None where a panel is hidden)."""
    for panels in live:
        row = [ax for ax in panels if ax is not None]
        for left, right in reversed(list(zip(row, row[1:], strict=False))):
            if right.get_ylabel() == left.get_ylabel():
                right.set_ylabel("")
    for c in range(len(live[0]) if live else 0):
        column = [panels[c] for panels in live if panels[c] is not None]
        if len(column) > 1 and len({ax.get_xlabel() for ax in column}) == 1:
            for ax in column[:-1]:
                ax.set_xlabel("")


def _wrapped(text: str, points: float, length_in: float) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, max(12, int(length_in * 72 / (0.52 * points)))))


def _wrap_texts(shown: list, width: float, height: float) -> None:
    """Wrap each panel's title and x label to ``width`` inches, its y label to ``height``."""
    for ax in shown:
        if ax.get_title():
            ax.set_title(_wrapped(ax.get_title(), ax.title.get_fontsize(), width))
        if ax.get_ylabel():
            ax.set_ylabel(_wrapped(ax.get_ylabel(), ax.yaxis.label.get_fontsize(), height))
        if ax.get_xlabel():
            ax.set_xlabel(_wrapped(ax.get_xlabel(), ax.xaxis.label.get_fontsize(), width))


def order() -> tuple[str, ...]:
    """Every method key in the paper's order (then any op the registry holds that the paper does not)."""
    return (*_PAPER_ORDER, *[n for n in AUGMENTATIONS if n not in _PAPER_ORDER], PUBLISHED)


def color(method: str) -> str:
    """The method's colour, the same in every figure (w/o DA always grey); an op this process has not registered
    (a plugin's, read from its runs) gets one from its name alone, the same in every report and process."""
    if method in _FIXED:
        return _FIXED[method]
    rest = [n for n in _PAPER_ORDER if n not in _FIXED]  # the built-ins: registered in every process
    return _OTHERS[rest.index(method) % len(_OTHERS)] if method in rest else _named_color(method)


def _named_color(method: str) -> str:
    """A saturated colour whose hue is drawn from the name's hash (never the grey of w/o DA)."""
    import colorsys
    import hashlib

    digest = hashlib.sha256(str(method).encode()).digest()
    r, g, b = colorsys.hsv_to_rgb(digest[0] / 256, 0.65 + digest[1] / 256 * 0.3, 0.55 + digest[2] / 256 * 0.3)
    return f"#{round(r * 255):02x}{round(g * 255):02x}{round(b * 255):02x}"


def marker(method: str) -> str:
    keys = (*_PAPER_ORDER, PUBLISHED)
    if method not in keys:
        import hashlib

        return _MARKERS[hashlib.sha256(str(method).encode()).digest()[0] % len(_MARKERS)]
    return _MARKERS[keys.index(method) % len(_MARKERS)]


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
    pairs = sorted(zip(handles, labels, strict=True), key=lambda p: (rank(_gid(p[0])), _natural(p[1])))
    handles, labels = [p[0] for p in pairs], [p[1] for p in pairs]
    kw.pop("ncol", None)
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, **kw)


def log_y(ax) -> None:
    """A log y axis labelled at 1, 2 and 5 of each decade as plain numbers (matplotlib's minor labels of
    neighbouring values, 3×10⁻¹ and 4×10⁻¹, run together)."""
    from matplotlib.ticker import LogLocator, NullFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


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


def figure_legend(axes, ncol: int = 4, handles: Sequence = ()) -> None:
    """One legend for the whole figure, below its panels, entries gathered from every panel once (by label)
    in the paper's order: for figures whose panels compare the same methods. ``handles`` are entries drawn
    by no line of a panel (e.g. the colours of bars), added to them."""
    seen: dict[str, object] = {}
    axes = list(axes)
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    for handle in handles:
        seen.setdefault(handle.get_label(), handle)
    if not seen or not axes:
        return
    pairs = _by_rows(sorted(seen.items(), key=lambda p: (rank(_gid(p[1])), _natural(p[0]))), min(ncol, len(seen)))
    fig = axes[0].figure
    fig.legend([h for _, h in pairs], [label for label, _ in pairs], loc="lower center", frameon=False,
               ncol=min(ncol, len(pairs)), bbox_to_anchor=(0.5, 0.0))
    rows = (len(pairs) - 1) // ncol + 1
    needed = 0.1 + 0.14 * rows  # inches: a legend row is about 0.14 in at print size; the figure grows to hold them
    height = fig.get_figheight() + needed
    fig.set_figheight(height)
    fig.augstudy_bottom = needed / height


def _by_rows(entries: list, ncol: int) -> list:
    """``entries`` reordered so that a legend of ``ncol`` columns (matplotlib fills a column, then the next)
    reads them row by row, left to right: the paper's order across, and one quantity a row where each has
    ``ncol`` levels."""
    rows = -(-len(entries) // ncol)
    full = len(entries) - (rows - 1) * ncol  # columns that reach the last row
    return [entries[r * ncol + c] for c in range(ncol) for r in range(rows if c < full else rows - 1)]


def _natural(label: str) -> tuple:
    """Sort key that puts "strength 4" before "strength 12": numbers by value, the rest as text."""
    return tuple((0, float(part), "") if re.fullmatch(r"\d+(?:\.\d+)?", part) else (1, 0.0, part)
                 for part in re.split(r"(\d+(?:\.\d+)?)", label) if part)


def short_label(cell: str) -> str:
    """A cell's label without the axis prefix every cell of a grid shares: ``crop_shift_hd, diversity=4``."""
    return cell.replace("augmentation.name=", "").replace("augmentation.", "").replace("augmentation=", "")


def cell_looks(cells: Sequence[str], methods: Mapping[str, str] | None = None) -> dict[str, dict]:
    """A colour and line style per cell of one study, none repeated. With ``methods`` (cell -> method key,
    :func:`key`), each cell takes its method's colour (w/o DA grey), cells of one method shades of it from
    dark to light and line styles in turn, and ``key`` (the legend's order); without, tab20's 20 colours,
    then again dashed."""
    if methods is None:
        palette = mpl.colormaps["tab20"].colors
        dashes = ("-", "--", "-.", (0, (5, 1, 1, 1)))
        return {cell: {"color": palette[i % len(palette)], "ls": dashes[(i // len(palette)) % len(dashes)]}
                for i, cell in enumerate(cells)}
    by_method: dict[str, list[str]] = {}
    for cell in cells:
        by_method.setdefault(methods[cell], []).append(cell)
    looks = {}
    for method, group in by_method.items():
        for i, cell in enumerate(group):
            looks[cell] = {"color": _shade(color(method), i, len(group)), "ls": ("-", "--", "-.")[i % 3],
                           "key": method}
    return {cell: looks[cell] for cell in cells}


def _shade(base: str, i: int, n: int) -> tuple:
    """The ``i``-th of ``n`` shades of ``base``: itself for one, else from darker (mixed with black) to lighter
    (mixed with white)."""
    rgb = mpl.colors.to_rgb(base)
    if n == 1:
        return rgb
    t = -0.45 + 0.9 * i / (n - 1)
    other = (1.0, 1.0, 1.0) if t > 0 else (0.0, 0.0, 0.0)
    return tuple(v + abs(t) * (o - v) for v, o in zip(rgb, other, strict=True))
