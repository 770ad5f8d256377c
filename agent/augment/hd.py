"""The paper's controlled operations PadResize-HD, CropShift-HD and Translate-HD (appendix
"Customized DA with Controllable Hardness and Diversity").

Hardness is set by the strength H (a fixed value or a range [lo, hi] for strength diversity),
spatial diversity by D: D distinct parameter sets are pre-sampled for every strength in the range
(the D-bank), and each sample of each batch picks one of them uniformly. ``diversity: null``
(unlimited) draws fresh parameters from the whole space every time.

The paper: "during initialization, we pre-sample D sets of operation parameters" and "We randomly select
D directions", every result over "10 random runs": the D sets are part of what a run draws. So by default
(``seed: null``) each run draws its own bank, from the run's seed and the op's place in the augmentation
(:func:`agent.augment.base.bank_seed`, a local generator: the sets never shift the training RNG), and the
seed-to-seed spread of a cell includes the draw of its D sets. An integer ``seed`` pins the bank: every run
of every seed, task and cell that gives it samples from the same D sets.
"""

from __future__ import annotations

import dataclasses

import torch

from agent.augment.base import Augmentation, Params, bank_seed, register
from agent.augment.checks import check_bool, check_int
from agent.augment.resample import gather_shifted, pad_resize
from agent.augment.strength import StrengthSpec, draw_strength, parse_strength, split_pads, uniform_upto
from agent.errors import ConfigError

# The eight directions of Translate-HD as unit (dx, dy); +x moves content right, +y moves it down.
DIRECTIONS = {
    "up": (0, -1), "down": (0, 1), "left": (-1, 0), "right": (1, 0),
    "up_left": (-1, -1), "up_right": (1, -1), "down_left": (-1, 1), "down_right": (1, 1),
}


@dataclasses.dataclass
class ControlledOperation(Augmentation):
    """Shared machinery of the -HD operations: strength range, D pre-sampled parameter sets, seed."""

    strength_param = "strength"
    strength_unit = "pixels"

    strength: StrengthSpec = 8
    """Strength H in pixels (the op's hardness), fixed or a range [lo, hi] (strength diversity)."""
    diversity: int | None = None
    """Spatial diversity D: the number of pre-sampled parameter sets per strength; null = unlimited (fresh parameters every call)."""
    seed: int | None = None
    """Seed of the D parameter sets. null (default): each run draws its own, from the run's seed and the op's place in the augmentation; an integer pins the same D sets for every run that gives it (all seeds, tasks and cells)."""
    strength_per_sample: bool = False
    """Draw the strength per sample instead of once per batch."""

    def __post_init__(self):
        self._strength = parse_strength(self.strength, "strength", integer=True)
        if self.diversity is not None:
            check_int(self.diversity, "diversity", minimum=1)
        if self.seed is not None:
            check_int(self.seed, "seed", minimum=0, maximum=2**63 - 1)
        check_bool(self.strength_per_sample, "strength_per_sample")
        self._counts = None
        self._bank = None
        self._bank_seed = self.seed
        self.draw_banks(0)  # run seed 0 until the run's own is given; pinned: the bank, drawn once

    def draw_banks(self, run_seed: int, place: tuple[int, ...] = ()) -> None:
        if self.diversity is None or (self._bank is not None and self.seed is not None):
            return  # no bank (unlimited), or pinned and drawn
        self._bank_seed = self.seed if self.seed is not None else bank_seed(run_seed, place)
        self._bank = self.presample(torch.Generator().manual_seed(self._bank_seed))
        self._banks_on: dict[str, torch.Tensor] = {}

    def banks(self, path: str = "augmentation") -> list[dict]:
        """``[{place, op, seed, pinned, diversity, strength, sets}]``: the bank's seed, whether the grid pinned it,
        and for each strength ``lo..hi`` of ``strength`` (``[lo, hi]``) its distinct parameter sets (``sets[s - lo]``,
        each a list of ints in the op's parameter-set layout); nothing at unlimited diversity."""
        if self._bank is None:
            return []
        lo, hi = int(self._strength[0]), int(self._strength[1])
        sets = [self._bank[i, : int(n)].tolist() for i, n in enumerate(self._counts.tolist())]
        return [{"place": path, "op": self.name, "seed": int(self._bank_seed), "pinned": self.seed is not None,
                 "diversity": int(self.diversity), "strength": [lo, hi], "sets": sets}]

    # --- what each op defines -------------------------------------------------------------
    def draw_sets(self, total: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Fresh parameter sets ``(n, P)`` int64 for strengths ``total (n,)``."""
        raise NotImplementedError

    def apply_sets(self, x: torch.Tensor, sets: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    # --- shared ----------------------------------------------------------------------------
    def presample(self, generator: torch.Generator) -> torch.Tensor:
        """``(strengths, D, P)``: D distinct parameter sets for each strength lo..hi, by rejection.

        A strength of a range with fewer than D distinct sets (0 has one) uses all it has: its rows
        repeat them, and :meth:`sample` picks among the distinct ones only (``self._counts``).
        """
        lo, hi = int(self._strength[0]), int(self._strength[1])
        banks = [self._distinct_sets(s, generator, exact=lo == hi) for s in range(lo, hi + 1)]
        self._counts = torch.tensor([len(b) for b in banks])
        return torch.stack([b[torch.arange(self.diversity) % len(b)] for b in banks])

    def _distinct_sets(self, strength: int, generator: torch.Generator, *, exact: bool) -> torch.Tensor:
        d, found = self.diversity, []
        seen: set[tuple[int, ...]] = set()
        for _ in range(200):  # rejection rounds; the spaces are small only when the strength is small
            for row in self.draw_sets(torch.full((4 * d,), strength), generator).tolist():
                if tuple(row) not in seen and len(found) < d:
                    seen.add(tuple(row))
                    found.append(row)
            if len(found) == d:
                break
        if len(found) < d and exact:
            raise ConfigError(f"diversity must be <= {len(found)} for {self.name} at strength {strength} "
                              f"(only {len(found)} distinct parameter sets exist); got {d}")
        return torch.tensor(found, dtype=torch.long)

    def bank(self, device) -> torch.Tensor:
        key = str(device)
        if key not in self._banks_on:
            self._banks_on[key] = self._bank.to(device)
        return self._banks_on[key]

    def sample(self, shape, *, generator, device) -> Params:
        n = shape[0]
        total = draw_strength(self._strength, n, per_sample=self.strength_per_sample, integer=True,
                              generator=generator, device=device)
        if self._bank is None:
            return {"sets": self.draw_sets(total, generator)}
        row = total - int(self._strength[0])
        counts = self._counts.to(device)[row]
        pick = uniform_upto(counts - 1, generator)  # among the distinct sets of each strength
        return {"sets": self.bank(device)[row, pick]}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        return self.apply_sets(x, params["sets"])


@register("pad_resize_hd")
@dataclasses.dataclass
class PadResizeHD(ControlledOperation):
    """PadResize-HD: zero-pad H pixels split over the four sides, resize back. A parameter set is (top, bottom, left, right)."""

    title = "PadResize-HD"
    abbreviation = "PR-HD"

    def draw_sets(self, total, generator):
        return split_pads(total, generator)

    def apply_sets(self, x, sets):
        return pad_resize(x, sets)


@register("crop_shift_hd")
@dataclasses.dataclass
class CropShiftHD(ControlledOperation):
    """CropShift-HD: remove H rows+columns from the four borders, place the kept region anywhere in the frame (zero fill).

    A parameter set is (top, bottom, left, right, dy, dx): lines removed per border, and the kept
    region's offset from the top-left corner, uniform in [0, top+bottom] x [0, left+right].
    """

    title = "CropShift-HD"
    abbreviation = "CS"
    in_paper_tables = True

    moves_pixels_only = True

    def draw_sets(self, total, generator):
        crop = split_pads(total, generator)
        dy = uniform_upto(crop[:, 0] + crop[:, 1], generator)
        dx = uniform_upto(crop[:, 2] + crop[:, 3], generator)
        return torch.cat([crop, dy[:, None], dx[:, None]], dim=1)

    def apply_sets(self, x, sets):
        if not bool(sets[:, :4].any()):
            return x
        h, w = x.shape[-2:]
        top, bottom, left, right, dy, dx = sets.unbind(1)
        i = torch.arange(h, device=x.device)[None] - dy[:, None]  # row inside the kept region
        j = torch.arange(w, device=x.device)[None] - dx[:, None]
        rows_kept = (h - top - bottom)[:, None]
        cols_kept = (w - left - right)[:, None]
        rows = (i + top[:, None]).clamp(0, h - 1)
        cols = (j + left[:, None]).clamp(0, w - 1)
        return gather_shifted(x, rows, cols, (i >= 0) & (i < rows_kept), (j >= 0) & (j < cols_kept))


@register("translate_hd")
@dataclasses.dataclass
class TranslateHD(ControlledOperation):
    """Translate-HD: move the frame H pixels in total (zero fill) in one of its D allowed directions among the 8.

    A diagonal move splits H as ceil(H/2) horizontally and floor(H/2) vertically. D pre-sampled
    directions are the same for every strength; unlimited D allows all eight.
    A parameter set is (dx, dy) in pixels.
    """

    title = "Translate-HD"
    abbreviation = "Tr"
    in_paper_tables = True

    moves_pixels_only = True

    def __post_init__(self):
        if self.diversity is not None:
            check_int(self.diversity, "diversity", minimum=1, maximum=len(DIRECTIONS))
        super().__post_init__()

    @staticmethod
    def displacement(direction: torch.Tensor, total: torch.Tensor) -> torch.Tensor:
        """``(n, 2)`` (dx, dy) for unit directions ``(n, 2)`` at strengths ``total (n,)``."""
        diagonal = (direction != 0).all(dim=1)
        along_x = torch.where(diagonal, (total + 1) // 2, total)
        along_y = torch.where(diagonal, total // 2, total)
        return direction * torch.stack([along_x, along_y], dim=1)

    def allowed(self, device) -> torch.Tensor:
        return torch.tensor(list(DIRECTIONS.values()), device=device)

    def draw_sets(self, total, generator):
        pick = torch.randint(0, len(DIRECTIONS), total.shape, generator=generator, device=total.device)
        return self.displacement(self.allowed(total.device)[pick], total)

    def presample(self, generator):
        directions = self.allowed("cpu")[torch.randperm(len(DIRECTIONS), generator=generator)[: self.diversity]]
        lo, hi = int(self._strength[0]), int(self._strength[1])
        self._counts = torch.full((hi - lo + 1,), self.diversity)
        return torch.stack([self.displacement(directions, torch.full((self.diversity,), s))
                            for s in range(lo, hi + 1)])

    def apply_sets(self, x, sets):
        if not bool(sets.any()):
            return x
        h, w = x.shape[-2:]
        dx, dy = sets[:, 0:1], sets[:, 1:2]
        rows = torch.arange(h, device=x.device)[None] - dy  # output row i shows source row i - dy
        cols = torch.arange(w, device=x.device)[None] - dx
        return gather_shifted(x, rows.clamp(0, h - 1), cols.clamp(0, w - 1),
                              (rows >= 0) & (rows < h), (cols >= 0) & (cols < w))
