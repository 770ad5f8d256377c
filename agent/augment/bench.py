"""Timing of every op and scheme against a naive version of it and DrQ-v2's random shift (the yardstick).

All figures come from one run on one device, so ratios are comparable; nothing here asserts a time.
The naive version of an op is the same op looped over samples (batch of one), except ``rand_pr``,
whose naive version is the authors' released formulation: pad, random-shift crop via
``grid_sample``, then resize.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F

from agent import memory
from agent.augment import native
from agent.augment.base import Augmentation, build

# What is timed: each op at its paper-default strength, and each scheme over PC + PR.
BENCH_SPECS: dict[str, dict] = {
    "none": {"name": "none"},
    "pad_crop": {"name": "pad_crop", "pad": 4},
    "rand_pr": {"name": "rand_pr", "strength": [0, 16]},
    "rand_pr (per-sample)": {"name": "rand_pr", "strength": [0, 16], "strength_per_sample": True},
    "pad_resize_hd": {"name": "pad_resize_hd", "strength": 8, "diversity": 4},
    "crop_shift_hd": {"name": "crop_shift_hd", "strength": 8, "diversity": 4},
    "translate_hd": {"name": "translate_hd", "strength": 8, "diversity": 4},
    "rotate": {"name": "rotate", "degrees": 5.0},
    "cutout": {"name": "cutout", "size": 16},
    "color_jitter": {"name": "color_jitter", "strength": 0.2},
    "composing": {"name": "composing", "ops": ["pad_crop", "rand_pr"]},
    "sampling": {"name": "sampling", "ops": ["pad_crop", "rand_pr"]},
    "mixing": {"name": "mixing", "ops": ["pad_crop", "rand_pr"]},
    "cycling": {"name": "cycling", "ops": ["pad_crop", "rand_pr"], "interval_steps": 100_000},
}


def drqv2_random_shift(x: torch.Tensor, pad: int, generator: torch.Generator | None = None,
                       shift: torch.Tensor | None = None) -> torch.Tensor:
    """DrQ-v2's ``RandomShiftsAug`` as published: replicate pad, integer shift of a linspace base grid, grid_sample.

    ``shift (N, 2)`` = (dx, dy) in [0, 2*pad] replays given shifts; otherwise they are drawn from ``generator``.
    """
    n, _, h, w = x.shape
    assert h == w
    x = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    eps = 1.0 / (h + 2 * pad)
    arange = torch.linspace(-1.0 + eps, 1.0 - eps, h + 2 * pad, device=x.device, dtype=x.dtype)[:h]
    arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
    base_grid = torch.cat([arange, arange.transpose(1, 0)], dim=2).unsqueeze(0).repeat(n, 1, 1, 1)
    if shift is None:
        shift = torch.randint(0, 2 * pad + 1, size=(n, 2), generator=generator, device=x.device)
    shift = shift.reshape(n, 1, 1, 2).to(x.dtype) * (2.0 / (h + 2 * pad))
    return F.grid_sample(x, base_grid + shift, padding_mode="zeros", align_corners=False)


def authors_pad_resize(x: torch.Tensor, highest: int, generator: torch.Generator) -> torch.Tensor:
    """The authors' released Rand PR: per-batch strength and axis split, symmetric zero pad, crop by grid_sample, resize."""
    n, _, h, w = x.shape
    strength = int(torch.randint(0, highest + 1, (1,), generator=generator, device=x.device))
    pad_x = int(torch.randint(0, strength + 1, (1,), generator=generator, device=x.device))
    pad_y = strength - pad_x
    padded = F.pad(x, (pad_x, pad_x, pad_y, pad_y))
    hp, wp = padded.shape[-2:]
    xs = torch.linspace(-1.0 + 1.0 / wp, 1.0 - 1.0 / wp, wp, device=x.device)[: wp - pad_x]
    ys = torch.linspace(-1.0 + 1.0 / hp, 1.0 - 1.0 / hp, hp, device=x.device)[: hp - pad_y]
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    shift_x = torch.randint(0, pad_x + 1, (n, 1, 1, 1), generator=generator, device=x.device) * (2.0 / wp)
    shift_y = torch.randint(0, pad_y + 1, (n, 1, 1, 1), generator=generator, device=x.device) * (2.0 / hp)
    grid = torch.stack([gx, gy], dim=-1)[None] + torch.cat([shift_x, shift_y], dim=-1)
    cropped = F.grid_sample(padded, grid.to(x.dtype), align_corners=False)
    return F.interpolate(cropped, size=(h, w), mode="bilinear", align_corners=False)


def per_sample_loop(op: Augmentation) -> Callable[[torch.Tensor, torch.Generator], torch.Tensor]:
    """The naive form of ``op``: the same op called once per sample."""
    return lambda x, g: torch.cat([op(x[i:i + 1], g) for i in range(x.shape[0])])


def interleaved_ms(fns: Sequence[Callable[[], object]], repeats: int, sync: Callable[[], None]) -> list[float]:
    """Median milliseconds of each function, timed in alternation so that all see the same machine load."""
    for fn in fns:  # warm-up: allocator, kernels, lazy banks
        fn()
    sync()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, record in zip(fns, times, strict=True):
            start = time.perf_counter()
            fn()
            sync()
            record.append(time.perf_counter() - start)
    return [1000 * statistics.median(t) for t in times]


def run_bench(batches: Sequence[int] = (256, 512), *, device: str = "cpu", repeats: int = 5,
              dtypes: Sequence[str] = ("uint8", "float32"), specs: dict[str, dict] | None = None,
              naive: bool = True, frame: tuple[int, int, int] = (9, 84, 84), seed: int = 0,
              kernels: str = "native", reuse_memory: bool = False,
              progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Median milliseconds per call, one row per (batch, dtype, op): ``ms``, ``naive_ms``, ``yardstick_ms``
    and the ratios ``naive_ms / ms`` (speed-up) and ``ms / yardstick_ms``.

    The yardstick is DrQ-v2's random shift on the float32 batch (DrQ-v2 augments ``obs.float()``).
    For each row it is timed in alternation with the op (and its naive version), so a ratio compares
    calls made under the same load. Each row also records the intra-op threads and the 1-minute load
    average, because CPU figures are only comparable on an otherwise idle machine. ``progress``
    is called with each row as soon as it is measured.

    ``kernels``: "native" (the compiled CPU kernels where they apply, see :mod:`native`; each row
    says which ran) or "torch" (torch's kernels only). ``reuse_memory``: time with freed memory kept
    for reuse, as CPU training runs allocate (``SpeedConfig.reuse_cpu_memory``); by default glibc's
    behaviour, under which every big output is new memory (the conditions of DrQ-v2's own runs).
    """
    if kernels not in ("native", "torch"):
        raise ValueError(f"kernels must be native or torch; got {kernels!r}")
    was_enabled = native.is_enabled()
    native.set_enabled(kernels == "native")
    if reuse_memory:
        memory.reuse_freed_cpu_memory(True)
    try:
        return _run_bench(batches, device, repeats, dtypes, BENCH_SPECS if specs is None else specs, naive, frame,
                          seed, reuse_memory, progress)
    finally:
        native.set_enabled(was_enabled)
        if reuse_memory:
            memory.reuse_freed_cpu_memory(False)


def _run_bench(batches, device, repeats, dtypes, specs, naive, frame, seed, reuse_memory, progress) -> list[dict]:
    in_use = native.status()["kernels"] if torch.device(device).type == "cpu" else "torch"
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    g = torch.Generator(device=device).manual_seed(seed)
    rows = []
    for batch in batches:
        pixels = torch.randint(0, 256, (batch, *frame), generator=g, device=device, dtype=torch.uint8)
        as_float = pixels.float()

        def yardstick(x=as_float):
            return drqv2_random_shift(x, 4, g)

        for dtype in dtypes:
            x = pixels if dtype == "uint8" else pixels.to(getattr(torch, dtype))
            for label, spec in specs.items():
                op = build(spec, where=f"bench.{label}")
                op.set_step(0)
                fns = [yardstick, lambda op=op, x=x: op(x, g)]
                if naive and label != "none":
                    slow = ((lambda x, g: authors_pad_resize(x.float(), 16, g)) if spec["name"] == "rand_pr"
                            and "strength_per_sample" not in spec else per_sample_loop(op))
                    fns.append(lambda slow=slow, x=x: slow(x, g))
                yard_ms, ms, *rest = interleaved_ms(fns, repeats, sync)
                naive_ms = rest[0] if rest else None
                rows.append({
                    "batch": batch, "dtype": dtype, "device": device, "op": label, "ms": ms,
                    "naive_ms": naive_ms, "speedup": None if naive_ms is None else naive_ms / ms,
                    "yardstick_ms": yard_ms, "vs_yardstick": ms / yard_ms,
                    "threads": torch.get_num_threads(), "loadavg_1min": os.getloadavg()[0],
                    "kernels": in_use, "memory": "reused" if reuse_memory else "glibc",
                })
                if progress is not None:
                    progress(rows[-1])
    return rows
