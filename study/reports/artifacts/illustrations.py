"""Illustrations drawn by the augmentation library on a real DMC frame (study.reports.illustrate).

Where that library or a renderer is unavailable the figure says so, in the figure, and the report
goes on: an illustration never stops a report.
"""

from __future__ import annotations

import numpy as np

from study.reports.artifact import artifact

FRAME_TASK = "cartpole_balance"


def _samples(spec, n: int, seed: int = 0):
    from study.reports.illustrate import augment_samples, render_frame  # noqa: I001 (first: fail fast where it is missing)

    import torch

    from agent import augment

    frame = render_frame(FRAME_TASK, seed=seed)
    op = augment.build(spec, where="illustration")
    return frame, augment_samples(frame, op, n, torch.Generator().manual_seed(seed))


def _unavailable(ax, error: Exception) -> None:
    ax.set_axis_off()
    ax.text(0.5, 0.5, f"illustration unavailable here:\n{type(error).__name__}: {str(error)[:120]}",
            ha="center", va="center", fontsize=9, color="0.35", transform=ax.transAxes, wrap=True,
            bbox={"boxstyle": "round", "facecolor": "0.95", "edgecolor": "0.6"})


def strip(ax, rows: list[tuple[str, object]], n: int = 4, with_original: bool = True) -> bool:
    """One labelled row of ``n`` samples per (label, spec), side by side, as a single image on ``ax``."""
    try:
        lines, labels = [], []
        for label, spec in rows:
            frame, samples = _samples(spec, n)
            tiles = ([frame] if with_original else []) + list(samples)
            gap = np.full((frame.shape[0], 4, 3), 255, np.uint8)
            lines.append(np.concatenate([x for t in tiles for x in (t, gap)][:-1], axis=1))
            labels.append(label)
    except Exception as e:  # noqa: BLE001 — any failure of an optional library is shown, not raised
        _unavailable(ax, e)
        return False
    hgap = np.full((8, lines[0].shape[1], 3), 255, np.uint8)
    ax.imshow(np.concatenate([x for ln in lines for x in (ln, hgap)][:-1], axis=0))
    h = lines[0].shape[0] + 8
    ax.set_yticks([i * h + h / 2 - 4 for i in range(len(labels))], labels)
    ax.set_xticks([])
    for s in ax.spines.values():
        s.set_visible(False)
    if with_original:
        ax.set_xlabel("first: original frame; then augmented samples")
    return True


def draw_op_samples(ax, spec, n: int = 4, title: str = "") -> bool:
    """The original frame and ``n`` samples of one op in a row, titled; the row needs no label of its own."""
    ax.set_title(title)
    drawn = strip(ax, [("", spec)], n=n)
    ax.set_yticks([])
    return drawn


@artifact("strength_spatial_diversity", "figure", None,
          "the augmentation library only (ops pad_resize_hd, translate_hd)", grid=(2, 1), panel=(9.0, 3.6))
def strength_spatial_diversity(ctx, axes):
    axes[0, 0].set_title("Strength diversity: strength drawn from a range with a fixed mean (PadResize-HD)")
    ok = strip(axes[0, 0], [(f"range [{8 - w}, {8 + w}]", {"name": "pad_resize_hd", "strength": [8 - w, 8 + w]})
                            for w in (0, 4, 8)])
    axes[1, 0].set_title("Spatial diversity: D allowed directions (Translate-HD, strength 8)")
    ok &= strip(axes[1, 0], [(f"D = {d}", {"name": "translate_hd", "strength": 8, "diversity": d}) for d in (1, 2, 8)])
    return ok


@artifact("fig:fusion_schemes", "figure", None, "the augmentation library only (composing, sampling, mixing)",
          grid=(3, 1), panel=(9.0, 2.2))
def fusion_schemes(ctx, axes):
    ok = True
    for ax, scheme in zip(axes.flat, ("composing", "sampling", "mixing"), strict=True):
        ax.set_title(f"{scheme.capitalize()}-based fusion of PadCrop and Rand PR")
        ok &= strip(ax, [(scheme, {"name": scheme, "ops": ["pad_crop", "rand_pr"]})], n=6)
    return ok
