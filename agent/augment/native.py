"""Compiled CPU kernels for the resamplings of :mod:`agent.augment.resample` (source: ``native.c``).

On CPU, torch's general kernels for these small frames cost several times what the maths needs
(``study bench augment`` prints both, ``--kernels torch`` times torch's alone). The C file is
compiled on first use with the machine's C compiler (``cc``, ``gcc`` or ``clang``) at
``-O3 -march=native``, once per machine: the cache file's name hashes the source, the compiler,
the flags and the CPU's features, so nodes of a cluster that share a home directory each get their
own build. The cache is ``$AUGSTUDY_CACHE_DIR`` or ``$XDG_CACHE_HOME/augstudy`` (default
``~/.cache/augstudy``). Where no compiler works the torch kernels run instead: the same values up
to float rounding (exactly the same for integer crops), and :func:`status` says why.
Nothing here runs on GPUs: CUDA batches always take torch's kernels.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import torch

SOURCE = Path(__file__).with_name("native.c")
COMPILERS = ("cc", "gcc", "clang")
FLAGS = ("-O3", "-fPIC", "-shared", "-std=c11", "-fno-math-errno", "-fno-trapping-math")
TUNED = ("-march=native",)  # dropped when the compiler refuses it
ELEMENT_SIZES = (1, 2, 4, 8)  # bytes per element the gather copies
BILINEAR_DTYPES = (torch.uint8, torch.float32)

_P, _I64, _INT = ctypes.c_void_p, ctypes.c_int64, ctypes.c_int
_lock = threading.Lock()
_state: dict = {"enabled": True, "loaded": False, "lib": None, "reason": None, "path": None, "max_width": 0}


def cache_dir() -> Path:
    if os.environ.get("AUGSTUDY_CACHE_DIR"):
        return Path(os.environ["AUGSTUDY_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "augstudy"


def _cpu_features() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):  # x86 / arm64
                return line
    except OSError:
        pass
    return platform.processor()


def build(compiler: str, directory: Path, extra_flags: tuple[str, ...] = ()) -> tuple[ctypes.CDLL | None, str]:
    """Compile ``native.c`` with ``compiler`` into ``directory`` unless a build for this machine is there; load it.

    Returns ``(library, path)`` or ``(None, why not)``. Safe when several processes build at once:
    each writes its own temporary file and renames it into place. ``extra_flags`` go after the
    others (the tests build the portable loops with ``-mno-avx512f``).
    """
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as e:
        return None, f"compiler {compiler!r} does not run: {e}"
    source = SOURCE.read_bytes()
    last_error = ""
    for flags in (FLAGS + TUNED + extra_flags, FLAGS + extra_flags):
        key = hashlib.sha256(b"\0".join([source, version.encode(), " ".join(flags).encode(),
                                         platform.machine().encode(), _cpu_features().encode()]))
        target = directory / f"augment-{key.hexdigest()[:20]}.so"
        if not target.exists():
            last_error = _compile(compiler, flags, target)
            if last_error:
                continue
        try:
            return _bind(ctypes.CDLL(str(target))), str(target)
        except OSError as e:
            last_error = f"cannot load {target}: {e}"
    return None, f"{compiler} could not build {SOURCE.name}: {last_error}"


def _compile(compiler: str, flags: tuple[str, ...], target: Path) -> str:
    """Build ``target`` (through a temporary file of this process, renamed into place); the error, or ''."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".so.tmp")
    except OSError as e:
        return f"cannot write {target.parent}: {e}"
    os.close(fd)
    try:
        done = subprocess.run([compiler, *flags, str(SOURCE), "-o", tmp, "-lm"], capture_output=True, text=True,
                              timeout=300)
        if done.returncode != 0:
            return (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
        os.replace(tmp, target)
        return ""
    except (OSError, subprocess.SubprocessError) as e:
        return str(e)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _bind(lib: ctypes.CDLL) -> ctypes.CDLL:
    lib.augment_gather.argtypes = [_P, _P, _INT] + [_I64] * 6 + [_P, _P]
    lib.augment_bilinear.argtypes = [_P, _P, _INT] + [_I64] * 6 + [_P] * 8
    lib.augment_gather.restype = lib.augment_bilinear.restype = lib.augment_max_width.restype = _INT
    return lib


def compiler() -> str | None:
    """The C compiler the kernels are built with: the first of COMPILERS on the PATH, None when there is none."""
    return next((shutil.which(c) for c in COMPILERS if shutil.which(c)), None)


def _load() -> ctypes.CDLL | None:
    with _lock:
        if not _state["loaded"]:
            _state["loaded"] = True
            cc = compiler()
            if cc is None:
                _state["reason"] = f"no C compiler found (looked for {', '.join(COMPILERS)})"
            else:
                lib, where = build(cc, cache_dir())
                if lib is None:  # an unwritable cache, say: a private temporary directory
                    lib, where = build(cc, Path(tempfile.gettempdir()) / f"augstudy-{getattr(os, 'getuid', lambda: 0)()}")
                _state["lib"], _state["path" if lib else "reason"] = lib, where
                _state["max_width"] = lib.augment_max_width() if lib else 0
        return _state["lib"]


def set_enabled(enabled: bool) -> None:
    """Use the compiled kernels where they apply (the default), or torch's kernels everywhere; process-wide."""
    _state["enabled"] = bool(enabled)


def is_enabled() -> bool:
    return _state["enabled"]


def status() -> dict:
    """Which kernels CPU batches use: ``{"kernels": "native", "library": path}`` or
    ``{"kernels": "torch", "reason": ...}``; builds the library if it is not built yet."""
    if not _state["enabled"]:
        return {"kernels": "torch", "reason": "disabled (SpeedConfig.native_augment: false)"}
    if _load() is None:
        return {"kernels": "torch", "reason": _state["reason"]}
    return {"kernels": "native", "library": _state["path"]}


def usable(x: torch.Tensor, dtypes: tuple[torch.dtype, ...] | None = None) -> bool:
    """Whether a native kernel can compute on ``x`` (and an output of its size): enabled and built, a
    4-d CPU tensor without autograd, no wider than the kernels' line buffers, of one of ``dtypes``
    (default: any whose element size the gather copies)."""
    if not _state["enabled"] or x.device.type != "cpu" or x.requires_grad or x.dim() != 4:
        return False
    if dtypes is not None and x.dtype not in dtypes:
        return False
    if dtypes is None and (x.element_size() not in ELEMENT_SIZES or x.is_complex()):
        return False
    return _load() is not None and x.shape[-1] <= _state["max_width"]


def _int32(t: torch.Tensor) -> torch.Tensor:
    return t.to(torch.int32).contiguous()


def gather(x: torch.Tensor, out: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> None:
    """``out[n, c, i, j] = x[n, c, rows[n, i], cols[n, j]]``, zero where an index is -1.

    ``x (n, C, H, W)`` and ``out (n, C, Ho, Wo)`` are contiguous, of one dtype; ``rows (n, Ho)`` and
    ``cols (n, Wo)`` hold indices in ``[-1, H)`` and ``[-1, W)`` (checked by the caller).
    """
    n, c, h, w = x.shape
    ho, wo = out.shape[-2:]
    rows, cols = _int32(rows), _int32(cols)
    code = _load().augment_gather(x.data_ptr(), out.data_ptr(), x.element_size(), n, c, h, w, ho, wo,
                                  rows.data_ptr(), cols.data_ptr())
    if code != 0:
        raise RuntimeError(f"augment_gather failed ({code}) on {x.dtype} {tuple(x.shape)}")


def bilinear(x: torch.Tensor, out: torch.Tensor, row_taps: tuple[torch.Tensor, ...],
             col_taps: tuple[torch.Tensor, ...]) -> None:
    """Separable bilinear resampling of ``x`` into ``out`` (uint8 or float32, both the same dtype).

    ``row_taps = (first, second, first_weight, second_weight)``, each ``(n, Ho)``: the two source
    rows of every output row and their weights, a row outside the image (-1 or H) reading zero;
    ``col_taps`` likewise ``(n, Wo)``, outside being -1 or W. Made by :func:`resample.bilinear_taps`.
    """
    n, c, h, w = x.shape
    ho, wo = out.shape[-2:]
    lib = _load()
    r0, r1 = (_int32(t) for t in row_taps[:2])
    c0, c1 = (_int32(t) for t in col_taps[:2])
    rw0, rw1, cw0, cw1 = (t.to(torch.float32).contiguous() for t in (*row_taps[2:], *col_taps[2:]))
    code = lib.augment_bilinear(x.data_ptr(), out.data_ptr(), int(x.dtype == torch.uint8), n, c, h, w, ho, wo,
                                *(t.data_ptr() for t in (r0, r1, rw0, rw1, c0, c1, cw0, cw1)))
    if code != 0:
        raise RuntimeError(f"augment_bilinear failed ({code}) on {x.dtype} {tuple(x.shape)}")
