"""Where a drawn matplotlib figure puts text on text: the window extents of its titles, axis and tick labels,
texts and legends, after drawing, and which of them overlap or leave the figure. The reports check their own
figures with it where asked (``Context.check_text``: the dress rehearsal does, on every artifact it draws)."""

from __future__ import annotations

TOLERANCE_PT = 0.5
"""Boxes may touch: they overlap when they share more than this (points) both ways."""


def _visible_text(t) -> bool:
    return t.get_visible() and bool(t.get_text().strip())


def _tick_labels(axis) -> list:
    ticks = axis._update_ticks()  # the ticks drawn: those inside the view interval
    return [label for t in ticks for label in (t.label1, t.label2) if _visible_text(label)]


def text_boxes(fig) -> list[tuple[str, object]]:
    """(name, window extent in display pixels) of every visible text and legend of ``fig`` (drawn first)."""
    renderer = fig.canvas.get_renderer()
    boxes = [(f"figure text {t.get_text()!r}", t) for t in fig.texts if _visible_text(t)]
    boxes += [(f"figure legend {i}", leg) for i, leg in enumerate(fig.legends) if leg.get_visible()]
    for i, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        where = f"panel {i} ({ax.get_title()!r})"
        parts = [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label,
                 ax.xaxis.offsetText, ax.yaxis.offsetText, *ax.texts]
        boxes += [(f"{where}: {t.get_text()!r}", t) for t in parts if _visible_text(t)]
        boxes += [(f"{where} x tick {t.get_text()!r}", t) for t in _tick_labels(ax.xaxis)]
        boxes += [(f"{where} y tick {t.get_text()!r}", t) for t in _tick_labels(ax.yaxis)]
        if ax.get_legend() is not None and ax.get_legend().get_visible():
            boxes.append((f"{where} legend", ax.get_legend()))
    return [(name, artist.get_window_extent(renderer)) for name, artist in boxes]


def text_problems(fig, dpi: float | None = None) -> list[str]:
    """Every pair of text boxes of ``fig`` that overlap, and every box that leaves the figure, drawn at ``dpi``
    (default: its own; below about 70, pixel-rounded glyphs grow text relative to the figure)."""
    if dpi:
        fig.set_dpi(dpi)
    fig.canvas.draw()
    tol = TOLERANCE_PT * fig.dpi / 72
    boxes = text_boxes(fig)
    frame = fig.bbox
    problems = [f"{name} leaves the figure" for name, b in boxes
                if b.x0 < frame.x0 - tol or b.y0 < frame.y0 - tol or b.x1 > frame.x1 + tol or b.y1 > frame.y1 + tol]
    for i, (a, ba) in enumerate(boxes):
        for b, bb in boxes[i + 1:]:
            if min(ba.x1, bb.x1) - max(ba.x0, bb.x0) > tol and min(ba.y1, bb.y1) - max(ba.y0, bb.y0) > tol:
                problems.append(f"{a} overlaps {b}")
    return problems
