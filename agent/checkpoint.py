"""Exact checkpoint and resume of a training run (used by :func:`agent.train.train`).

When: right after an evaluation that falls on an episode boundary (DMC episodes are 1000 frames and
the paper's ``eval_every_frames`` is a multiple of that), so the environment needs no mid-episode
physics state: resuming replays the episode's reset from the task RNG state it was reset from.
What: the agent's state_dict (networks, optimisers, generators), the replay's metadata and RNG, the
step counters, the task RNG of the training env and of every eval env, torch's and numpy's global RNGs.
The replay's contents are written incrementally: each checkpoint adds one chunk file with the time
steps added since the previous one, so a checkpoint costs what was collected since the last, not the
whole buffer; chunks that fell out of the buffer are deleted.
Files are written atomically (temporary file + ``os.replace``) and read with ``torch.load(weights_only=True)``,
so numpy arrays and RandomState tuples are stored as tensors and plain Python values.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agent.errors import CheckpointError

CHECKPOINT = "checkpoint.pt"
POLICY = "final_policy.pt"
REPLAY_DIR = "replay"


@dataclasses.dataclass
class Counters:
    """The training loop's own state at a checkpoint (agent steps unless said otherwise)."""

    step: int
    updates: int
    active_op: str | None
    last_eval_frame: int
    final: float
    wall_seconds: float


def _save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _plain(value: Any) -> Any:
    """numpy arrays -> tensors, tuples/lists/dicts recursively, so ``weights_only`` loading accepts them."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


def _load(path: Path, map_location: Any = "cpu") -> Any:
    """``torch.load(weights_only=True)`` of one checkpoint file; any failure is a one-line CheckpointError
    that says what was wrong (a truncated file, a pickle that ``weights_only`` refuses, ...)."""
    try:
        return torch.load(path, weights_only=True, map_location=map_location)
    except Exception as e:  # noqa: BLE001 - torch raises RuntimeError, UnpicklingError, EOFError, OSError, ...
        reason = (str(e).strip().splitlines() or [""])[0][:300]
        raise CheckpointError(f"{path}: cannot be read ({type(e).__name__}: {reason})") from None


def _random_state(state: tuple) -> tuple:
    """A RandomState tuple back from its stored form (the key array as a tensor)."""
    name, keys, pos, has_gauss, cached = state
    return name, keys.numpy().astype(np.uint32), int(pos), int(has_gauss), float(cached)


class Checkpoint:
    """A run's checkpoint folder. ``tag`` (e.g. the attempt) is stored with every checkpoint."""

    def __init__(self, folder: str | Path, tag: dict[str, Any] | None = None):
        self.folder = Path(folder)
        self.tag = dict(tag or {})
        self._saved_total = 0  # replay time steps already in chunk files

    @property
    def path(self) -> Path:
        return self.folder / CHECKPOINT

    def info(self) -> dict[str, Any] | None:
        """``{"frame", "step", **tag}`` of the latest checkpoint, or None."""
        if not self.path.exists():
            return None
        state = _load(self.path)
        try:
            return {"frame": int(state["frame"]), "step": int(state["counters"]["step"]), **state["tag"]}
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{self.path}: not an augstudy checkpoint ({type(e).__name__}: {e})") from None

    @property
    def policy_path(self) -> Path:
        return self.folder / POLICY

    def files(self, kind: str) -> list[Path]:
        """The files of ``kind`` in this folder now: ``resume`` (the checkpoint and the replay chunks it reads) or
        ``policy`` (the final policy), with any temporary file a killed write left."""
        if kind == "resume":
            names = [self.path, *sorted((self.folder / REPLAY_DIR).glob("*.pt")),
                     *sorted((self.folder / REPLAY_DIR).glob("*.pt.tmp"))]
            names.append(self.path.with_name(self.path.name + ".tmp"))
        elif kind == "policy":
            names = [self.policy_path, self.policy_path.with_name(POLICY + ".tmp")]
        else:
            raise ValueError(f"unknown checkpoint kind {kind!r}; kinds: resume, policy")
        return [p for p in names if p.is_file() and not p.is_symlink()]

    def delete(self, kind: str) -> int:
        """Delete the files of ``kind`` (:meth:`files`); return the bytes they held."""
        freed = 0
        for path in self.files(kind):
            with contextlib.suppress(FileNotFoundError):  # deleted meanwhile (a gc beside a relaunch)
                freed += path.stat().st_size
                path.unlink()
        with contextlib.suppress(OSError):  # not empty (a file we do not know) or already gone
            if kind == "resume":
                (self.folder / REPLAY_DIR).rmdir()
        if kind == "resume":
            self._saved_total = 0
        return freed

    def clear(self) -> None:
        """Forget every checkpoint (a run starting from scratch)."""
        for chunk in (self.folder / REPLAY_DIR).glob("*.pt"):
            chunk.unlink()
        self.path.unlink(missing_ok=True)
        self._saved_total = 0

    # -- saving ---------------------------------------------------------------------------------------
    def save(self, agent, replay, env, eval_envs, counters: Counters, frame: int) -> None:
        replay_state = replay.state_dict()
        slots, meta = self._slot_arrays(replay, replay_state)
        total, capacity = replay.total, replay.capacity
        chunks = self.folder / REPLAY_DIR
        chunks.mkdir(parents=True, exist_ok=True)
        start = max(self._saved_total, total - capacity)
        if total > start:
            idx = np.arange(start, total) % capacity
            _save({k: _rows(v, idx) for k, v in slots.items()}, chunks / f"{start:012d}-{total:012d}.pt")
        state = {
            "frame": frame, "tag": self.tag, "counters": dataclasses.asdict(counters),
            "agent": agent.state_dict(), "replay": _plain(meta),
            "env": _plain(env.episode_random_state), "eval_envs": [_plain(e.random_state()) for e in eval_envs],
            "torch_rng": torch.get_rng_state(), "numpy_rng": _plain(np.random.get_state()),
        }
        _save(state, self.path)  # the checkpoint is valid from here on
        self._saved_total = total
        for chunk in chunks.glob("*.pt"):
            if _chunk_range(chunk)[1] <= total - capacity:  # entirely evicted from the buffer
                chunk.unlink()

    @staticmethod
    def _slot_arrays(replay, state: dict) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Split a replay state_dict into per-slot storage (arrays of ``capacity`` rows) and the rest."""
        slots = {k: v for k, v in state.items()
                 if isinstance(v, (np.ndarray, torch.Tensor)) and tuple(v.shape[:1]) == (replay.capacity,)}
        return slots, {k: v for k, v in state.items() if k not in slots}

    def save_policy(self, agent, step: int) -> int:
        """The trained policy at the end of the run, what a hardness probe evaluates: the encoder and the actor
        (pixels are scaled by a fixed rule, so there is no observation statistic to keep); not the critics, their
        target or the optimisers, which only training needs (a 12 MB file at the paper's sizes, not 104 MB).
        Returns its size in bytes."""
        self.folder.mkdir(parents=True, exist_ok=True)
        policy = {"encoder": agent.encoder.state_dict(), "actor": agent.actor.state_dict()}
        _save({"step": step, "tag": self.tag, "policy": policy}, self.policy_path)
        return self.policy_path.stat().st_size

    def load_policy(self, agent) -> int:
        """Load the final policy into ``agent`` (a policy file, or the whole agent as runs before it saved);
        return its agent step."""
        state = _load(self.policy_path, agent.device)
        try:
            if "policy" in state:
                agent.encoder.load_state_dict(state["policy"]["encoder"])
                agent.actor.load_state_dict(state["policy"]["actor"])
            else:
                agent.load_state_dict(state["agent"])
            return int(state["step"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            reason = (str(e).strip().splitlines() or [""])[0][:300]
            raise CheckpointError(f"{self.policy_path}: not an augstudy policy ({type(e).__name__}: {reason})") from None

    def resume_bytes(self) -> int:
        """Bytes the resume state holds on disk now: the checkpoint and the replay chunks."""
        return sum(p.stat().st_size for p in self.files("resume"))

    # -- loading --------------------------------------------------------------------------------------
    def restore(self, agent, replay, env, eval_envs) -> Counters | None:
        """Load the latest checkpoint into the given objects; None if there is none.

        The training env's RNG is set to the state its current episode was reset from: the caller
        resets it once more to get that episode's first time step.
        """
        if not self.path.exists():
            return None
        state = _load(self.path)
        agent.load_state_dict(state["agent"])
        replay_state = replay.state_dict()
        slots, _ = self._slot_arrays(replay, replay_state)
        meta = state["replay"]
        total, capacity = int(meta["total"]), replay.capacity
        need = max(0, total - capacity)
        covered = need
        for chunk in sorted((self.folder / REPLAY_DIR).glob("*.pt")):
            lo, hi = _chunk_range(chunk)
            if hi > total:  # written after the checkpoint we resume from (the run died in between)
                chunk.unlink()
                continue
            if hi <= need:
                continue
            if lo > covered:
                raise CheckpointError(f"{self.folder}: replay chunks miss time steps {covered}..{lo}")
            data = _load(chunk)
            keep = np.arange(max(lo, need), hi)
            for k, array in slots.items():
                rows = data[k][torch.from_numpy(keep - lo)]
                if isinstance(array, torch.Tensor):
                    array[torch.from_numpy(keep % capacity)] = rows.to(array.dtype)
                else:
                    array[keep % capacity] = rows.numpy()
            covered = max(covered, hi)
        if covered != total:
            raise RuntimeError(f"{self.folder}: replay chunks end at time step {covered}, checkpoint at {total}")
        replay_state.update({k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in meta.items()})
        replay.load_state_dict(replay_state)
        env.set_random_state(_random_state(state["env"]))
        for e, s in zip(eval_envs, state["eval_envs"], strict=True):
            e.set_random_state(_random_state(s))
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(_random_state(state["numpy_rng"]))
        self.tag = {**state["tag"], **self.tag}
        self._saved_total = total
        return Counters(**state["counters"])


def _rows(storage: np.ndarray | torch.Tensor, idx: np.ndarray) -> torch.Tensor:
    """Rows ``idx`` of a replay's per-slot storage, as a contiguous CPU tensor (what a chunk holds)."""
    if isinstance(storage, torch.Tensor):
        return storage[torch.from_numpy(idx).to(storage.device)].cpu().contiguous()
    return torch.from_numpy(np.ascontiguousarray(storage[idx]))


def _chunk_range(path: Path) -> tuple[int, int]:
    lo, hi = path.stem.split("-")
    return int(lo), int(hi)
