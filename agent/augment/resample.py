"""The three kernels every geometric op is built from: an integer gather, a bilinear grid, a pad-resize.

Pixel coordinates put source pixel centres at the integers ``0..H-1`` (the ``align_corners=False``
convention of ``F.grid_sample`` / ``F.interpolate``), so a shift by whole pixels reads pixels exactly.
On CPU the gather and the pad-resize run in the compiled loops of :mod:`agent.augment.native` where
they can (see :func:`agent.augment.native.usable`), and torch's ops otherwise: the same values up to float
rounding.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import torch
import torch.nn.functional as F

from agent.augment.dtypes import as_float, round_for, work_dtype
from agent.augment.native import BILINEAR_DTYPES, bilinear, gather, usable
from agent.augment.outputs import computed_into_new_batch, new_batch

# On CPU a big batch is processed in blocks of this many samples: a (256, 9, 84, 84) float
# temporary is 65 MB, above glibc's mmap threshold (32 MB), so every temporary would be fresh
# pages faulted in on first touch; blocks keep temporaries small, reused and in cache.
CPU_BLOCK = 16

# Blocks run on a pool of single-threaded workers, one per intra-op thread, rather than one after
# another each with intra-op threads: small ops pay an OpenMP barrier each, and when the cores are
# shared (environment workers, other jobs) every barrier can wait a scheduler slice: measured on
# 2 cores at load 4, a block loop took 900 ms with 2 intra-op threads and 94 ms with this pool.
_POOL: tuple[int, int, ThreadPoolExecutor] | None = None
_WORKER_PREFIX = "augment-block"


def _block_pool() -> ThreadPoolExecutor:
    global _POOL
    workers = torch.get_num_threads()
    if _POOL is None or _POOL[0] != os.getpid() or _POOL[1] != workers:  # a forked child needs its own threads
        _POOL = (os.getpid(), workers, ThreadPoolExecutor(workers, thread_name_prefix=_WORKER_PREFIX,
                                                         initializer=torch.set_num_threads, initargs=(1,)))
    return _POOL[2]


def _on_one_call(x: torch.Tensor) -> bool:
    """Whether ``x`` is computed in one call rather than in blocks on the pool: accelerators, small
    batches, calls made from a block already (a block may not wait on its own pool), and inputs that
    autograd records: blocks write into one shared batch in place from several threads, and those
    writes race in autograd's bookkeeping ("a leaf Variable that requires grad is being used in an
    in-place operation", seen once in CI on a mixing of color jitter)."""
    nested = threading.current_thread().name.startswith(_WORKER_PREFIX)
    recorded = x.requires_grad and torch.is_grad_enabled()
    return x.device.type != "cpu" or x.shape[0] <= CPU_BLOCK or nested or recorded


def in_blocks(x: torch.Tensor, run: Callable[[int, int], None]) -> None:
    """``run(start, stop)`` over the batch ``x``: for each block of ``CPU_BLOCK`` samples on the block
    pool, or once for all on accelerators and small batches."""
    n = x.shape[0]
    if _on_one_call(x):
        run(0, n)
        return
    for future in [_block_pool().submit(run, start, min(start + CPU_BLOCK, n)) for start in range(0, n, CPU_BLOCK)]:
        future.result()


def write_block(out: torch.Tensor, start: int, stop: int, y: torch.Tensor) -> None:
    """``out[start:stop] = y``, with ``y`` in ``out``'s dtype or already rounded for it (:func:`round_for`)."""
    # float -> uint8 converts about 3x slower on CPU than float -> int32 -> uint8 (measured), and
    # the values are already whole and in range, so the hop is exact
    hop = not out.is_floating_point() and y.is_floating_point()
    out[start:stop] = y.to(torch.int32) if hop else y


def blockwise(x: torch.Tensor, fn: Callable[[int, int], torch.Tensor]) -> torch.Tensor:
    """``fn(start, stop)`` on batch blocks written into one output shaped and typed like ``x``.

    ``fn`` returns a tensor shaped like ``x[start:stop]``, in ``x``'s dtype or already rounded for it
    (:func:`round_for`: the copy into the output converts it), and draws no random numbers
    (parameters are sampled before). On accelerators, or for small batches, it is one call.
    """
    if _on_one_call(x):
        return fn(0, x.shape[0]).to(x.dtype)
    out = new_batch(x.shape, x)
    in_blocks(x, lambda start, stop: write_block(out, start, stop, fn(start, stop)))
    return out


def natively(x: torch.Tensor, size: tuple[int, int],
             kernel: Callable[[torch.Tensor, torch.Tensor, int, int], None]) -> torch.Tensor:
    """A new ``(N, C, *size)`` batch of ``x``'s dtype filled by ``kernel(x[a:b], out[a:b], a, b)``
    (a :mod:`native` kernel) over batch blocks on the pool."""
    x = x.contiguous()
    out = new_batch((*x.shape[:2], *size), x)
    in_blocks(x, lambda a, b: kernel(x[a:b], out[a:b], a, b))
    return out


def gather_shifted(x: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor,
                   row_valid: torch.Tensor | None = None, col_valid: torch.Tensor | None = None) -> torch.Tensor:
    """``out[n, c, i, j] = x[n, c, rows[n, i], cols[n, j]]``, zero where a row or column is not valid.

    ``rows (N, Ho)`` and ``cols (N, Wo)`` are int64 source indices inside the image (clamp them
    first). Copies with no arithmetic in any dtype, so integer shifts and crops stay exact: the
    compiled gather, or one flat torch gather over ``H*W``.
    """
    n, c, h, w = x.shape
    ho, wo = rows.shape[1], cols.shape[1]
    if usable(x):
        rows = rows if row_valid is None else torch.where(row_valid, rows, -1)
        cols = cols if col_valid is None else torch.where(col_valid, cols, -1)
        rows, cols = rows.to(torch.int32).contiguous(), cols.to(torch.int32).contiguous()
        return natively(x, (ho, wo), lambda xs, out, a, b: gather(xs, out, rows[a:b], cols[a:b]))
    flat = (rows[:, :, None] * w + cols[:, None, :]).reshape(n, 1, ho * wo).expand(n, c, ho * wo)
    source = x.reshape(n, c, h * w)
    out = computed_into_new_batch(torch.gather, source, 2, flat, like=x, shape=(n, c, ho * wo)).view(n, c, ho, wo)
    if row_valid is not None or col_valid is not None:
        rv = row_valid if row_valid is not None else torch.ones_like(rows, dtype=torch.bool)
        cv = col_valid if col_valid is not None else torch.ones_like(cols, dtype=torch.bool)
        out.mul_((rv[:, :, None] & cv[:, None, :]).to(x.dtype)[:, None])
    return out


def sample_grid(x: torch.Tensor, coords: Callable[[int, int], tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """Bilinear sampling at pixel coordinates; outside the image reads zero.

    ``coords(start, stop)`` gives ``src_x, src_y (stop - start, Ho, Wo)`` for a batch block, so the
    grid is built block by block, while it is in cache.
    """
    h, w = x.shape[-2:]

    def block(a: int, b: int) -> torch.Tensor:
        src_x, src_y = coords(a, b)
        grid = torch.stack([(2 * src_x + 1) / w - 1, (2 * src_y + 1) / h - 1], dim=-1).to(work_dtype(x))
        out = F.grid_sample(as_float(x[a:b]), grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        return round_for(out, x, clamp=False)  # bilinear blends stay in range

    return blockwise(x, block)


def resize_source(pad_lo: torch.Tensor, pad_hi: torch.Tensor, size: int) -> torch.Tensor:
    """Source coordinates ``(N, size)`` of resizing an image padded by ``pad_lo + pad_hi`` back to ``size``.

    Bilinear resize from ``P = size + pad_lo + pad_hi`` to ``size`` (align_corners=False) reads
    padded coordinate ``(i + 0.5) * P / size - 0.5``; subtracting ``pad_lo`` gives the source pixel.
    """
    i = torch.arange(size, device=pad_lo.device, dtype=torch.float64)
    total = (size + pad_lo + pad_hi).to(torch.float64)
    return (i[None] + 0.5) * (total[:, None] / size) - 0.5 - pad_lo[:, None].to(torch.float64)


def bilinear_taps(coord: torch.Tensor, size: int) -> tuple[torch.Tensor, ...]:
    """The two taps of bilinear sampling at source coordinates ``coord (N, S)`` along an axis of ``size`` pixels,
    as :func:`agent.augment.native.bilinear` takes them: int32 ``first, second`` and float32 ``first_weight,
    second_weight``, each ``(N, S)``. A tap outside the image reads zero: it is -1 left of it and
    ``size`` right of it, so that the taps of neighbouring output pixels stay neighbours."""
    first = coord.floor()
    frac = coord - first
    taps = [k.clamp(-1, size).to(torch.int32) for k in (first.long(), first.long() + 1)]
    return (*taps, (1 - frac).float(), frac.float())


def pad_resize(x: torch.Tensor, pads: torch.Tensor) -> torch.Tensor:
    """Zero-pad each sample by ``pads (N, 4) = (top, bottom, left, right)`` and resize back to ``H x W``.

    One bilinear resampling (no antialiasing, as ``T.Resize`` on tensors in the authors' code era),
    and no source pixel is cropped. The compiled separable bilinear takes any per-sample pads. With
    torch's ops: when the batch shares its total vertical and horizontal pads (Rand PR's default),
    each sample goes onto a shared zero canvas by an exact copy and all are resized at once with
    ``F.interpolate``; otherwise one ``grid_sample`` with per-sample scales.
    """
    h, w = x.shape[-2:]
    if not bool(pads.any()):
        return x  # strength 0 is the identity, exactly
    top, bottom, left, right = pads.unbind(1)
    if usable(x, BILINEAR_DTYPES):
        row_taps = bilinear_taps(resize_source(top, bottom, h), h)
        col_taps = bilinear_taps(resize_source(left, right, w), w)
        return natively(x, (h, w), lambda xs, out, a, b: bilinear(
            xs, out, [t[a:b] for t in row_taps], [t[a:b] for t in col_taps]))
    if _shared(top + bottom) and _shared(left + right):
        return _canvas_resize(x, top, left, int(top[0] + bottom[0]), int(left[0] + right[0]))
    src_y, src_x = resize_source(top, bottom, h), resize_source(left, right, w)

    def coords(a: int, b: int):
        return src_x[a:b, None, :].expand(b - a, h, w), src_y[a:b, :, None].expand(b - a, h, w)

    return sample_grid(x, coords)


def _shared(v: torch.Tensor) -> bool:
    return bool((v == v[0]).all())


def place_on_canvas(x: torch.Tensor, top: torch.Tensor, left: torch.Tensor, height: int, width: int,
                    dtype: torch.dtype | None = None) -> torch.Tensor:
    """Zero canvases ``(N, C, height, width)`` of ``dtype`` (default ``x``'s) with sample n copied at row ``top[n]``, column ``left[n]``."""
    canvas = x.new_zeros(x.shape[0], x.shape[1], height, width, dtype=dtype or x.dtype)
    # on CPU a sliced copy per sample converts as it copies: 2x cheaper here than converting x first
    place = _place_by_sample if x.device.type == "cpu" else _place_at_once
    place(canvas, x, top, left)
    return canvas


def _place_by_sample(canvas: torch.Tensor, x: torch.Tensor, top: torch.Tensor, left: torch.Tensor) -> None:
    h, w = x.shape[-2:]
    for i, (row, col) in enumerate(zip(top.tolist(), left.tolist(), strict=True)):
        canvas[i, :, row:row + h, col:col + w] = x[i]


def _place_at_once(canvas: torch.Tensor, x: torch.Tensor, top: torch.Tensor, left: torch.Tensor) -> None:
    """One vectorised copy (no per-sample kernel launches): a strided view of the canvas storage holds,
    for each sample, every possible top-left offset ``top * width + left`` as an index, so indexing
    it by (sample, offset) selects that sample's window."""
    n, c, h, w = x.shape
    height, width = canvas.shape[-2:]
    offset = top * width + left
    windows = canvas.as_strided((n, int(offset.max()) + 1, c, h, w), (c * height * width, 1, height * width, width, 1))
    windows[torch.arange(n, device=x.device), offset] = x.to(canvas.dtype)


def _canvas_resize(x: torch.Tensor, top: torch.Tensor, left: torch.Tensor, pad_v: int, pad_h: int) -> torch.Tensor:
    h, w = x.shape[-2:]

    def block(a: int, b: int) -> torch.Tensor:
        # integer images go onto a float canvas: converting the source is cheaper than the canvas
        canvas = place_on_canvas(x[a:b], top[a:b], left[a:b], h + pad_v, w + pad_h, dtype=work_dtype(x))
        return round_for(resize_bilinear(canvas, h, w), x, clamp=False)  # bilinear blends stay in range

    return blockwise(x, block)


def resize_bilinear(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """``F.interpolate(x, (h, w), mode="bilinear", align_corners=False)``, faster when one axis keeps its size.

    A third of Rand PR's batches pad one axis only. Resizing only the rows, with each row's pixels
    laid out as channels (a channels-last view, no copy), lets the kernel vectorise over them: 4x
    faster on CPU than the 2-D kernel; resizing only the columns is a 1-D linear kernel, 1.7x
    faster. Along the kept axis the 2-D kernel's weights are exactly 1 and 0, so the three agree up to
    float rounding (1.5e-5 on 0..255 pixels).
    """
    n, c, hi, wi = x.shape
    if wi == w and hi != h:
        rows_as_channels = x.reshape(n * c, hi, 1, wi).permute(0, 3, 1, 2)
        out = F.interpolate(rows_as_channels, size=(h, 1), mode="bilinear", align_corners=False)
        return out.permute(0, 2, 3, 1).reshape(n, c, h, w)
    if hi == h and wi != w:
        return F.interpolate(x.reshape(n * c, hi, wi), size=w, mode="linear", align_corners=False).view(n, c, h, w)
    return F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)
