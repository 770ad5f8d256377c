"""Multi-type fusion schemes (the paper's appendix "Exposition on Multi-Type DA Fusion Schemes") and CycAug.

Each scheme takes ``ops``: a list of op specs (names or mappings), each built with :func:`build`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

from agent.augment.base import Augmentation, Params, build, register
from agent.augment.checks import check_bool, check_choice, check_int, check_number
from agent.augment.dtypes import as_float, round_for, work_dtype
from agent.augment.outputs import computed_into_new_batch, new_batch
from agent.augment.resample import in_blocks, write_block
from agent.errors import ConfigError


@dataclasses.dataclass
class Fusion(Augmentation):
    """Shared part: build the member ops and pass the training clock on to them."""

    is_fusion = True

    ops: list[Any] = dataclasses.field(default_factory=lambda: ["pad_crop", "rand_pr"])
    """The operations to fuse: a list of augmentation specs (a name, or a mapping with 'name' and parameters)."""

    def __post_init__(self):
        if not isinstance(self.ops, (list, tuple)) or not self.ops:
            raise ConfigError(f"ops must be a non-empty list of augmentation specs; got {self.ops!r}")
        self.ops = [op if isinstance(op, Augmentation) else build(op, where=f"ops[{i}]")
                    for i, op in enumerate(self.ops)]
        self.draw_banks(0)  # each member its own place, until the run's seed is given

    def members(self) -> list[tuple[str, Augmentation]]:
        return [(f"ops[{i}]", op) for i, op in enumerate(self.ops)]

    def set_step(self, step: int) -> None:
        for op in self.ops:
            op.set_step(step)

    @property
    def exact_on_integers(self) -> bool:
        return all(op.exact_on_integers for op in self.ops)


@register("composing")
@dataclasses.dataclass
class Composing(Fusion):
    """Composing-based fusion: apply every op in sequence, in list order or in a random order drawn per batch."""

    title = "Composing"

    order: str = "fixed"
    """'fixed' applies the ops in list order; 'random' draws a permutation per batch."""

    def __post_init__(self):
        super().__post_init__()
        check_choice(self.order, "order", ("fixed", "random"))

    def sample(self, shape, *, generator, device) -> Params:
        k = len(self.ops)
        order = (torch.randperm(k, generator=generator, device=generator.device).tolist()
                 if self.order == "random" else list(range(k)))
        return {"order": order, "members": [op.sample(shape, generator=generator, device=device) for op in self.ops]}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        for i in params["order"]:
            x = self.ops[i].apply(x, params["members"][i])
        return x


@register("sampling")
@dataclasses.dataclass
class Sampling(Fusion):
    """Sampling-based fusion (TrivialAugment style): each sample gets one op drawn uniformly, with its own strength draw.

    The paper: "a single augmentation to each image, with the DA operation and strength (uniformly)
    sampled from the corresponding spaces", so members draw their strength per sample here.
    """

    title = "Sampling"

    strength_per_sample: bool = True
    """Run the members with strength_per_sample: true (the paper's per-image strength); false keeps each member's own setting."""

    def __post_init__(self):
        super().__post_init__()
        check_bool(self.strength_per_sample, "strength_per_sample")
        if self.strength_per_sample:
            self.ops = [dataclasses.replace(op, strength_per_sample=True)
                        if "strength_per_sample" in {f.name for f in dataclasses.fields(op)} else op
                        for op in self.ops]
        self.draw_banks(0)  # each member its own place (the replaced members drew theirs at the top)

    def sample(self, shape, *, generator, device) -> Params:
        choice = torch.randint(0, len(self.ops), (shape[0],), generator=generator, device=device)
        index = [torch.nonzero(choice == k).flatten() for k in range(len(self.ops))]
        members = [op.sample((len(i), *shape[1:]), generator=generator, device=device)
                   for op, i in zip(self.ops, index, strict=True)]
        return {"choice": choice, "index": index, "members": members}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        out = new_batch(x.shape, x)
        for op, i, p in zip(self.ops, params["index"], params["members"], strict=True):
            if len(i):
                share = computed_into_new_batch(torch.index_select, x, 0, i, like=x, shape=(len(i), *x.shape[1:]))
                out.index_copy_(0, i, op.apply(share, p))
        return out


@register("mixing")
@dataclasses.dataclass
class Mixing(Fusion):
    """Mixing-based fusion (AugMix style): a per-sample convex combination of the ops' outputs.

    The weights' law: ``w ~ Dirichlet(alpha, ..., alpha)`` over the K ops, drawn per sample
    (alpha = 1: uniform on the simplex), ``out = sum_k w_k * op_k(x)``. With ``keep_original``, as
    in AugMix, the mix is blended with the input: ``out = m * x + (1 - m) * mix``, ``m ~ Beta(alpha, alpha)``.
    AugMix's chains of several ops per branch are not used: each branch is one op.
    """

    title = "Mixing"

    alpha: float = 1.0
    """Concentration of the Dirichlet (and Beta) weights, > 0."""
    keep_original: bool = False
    """Blend the mix with the un-augmented input, AugMix's skip connection."""

    def __post_init__(self):
        super().__post_init__()
        check_number(self.alpha, "alpha", above=0)
        check_bool(self.keep_original, "keep_original")

    @property
    def exact_on_integers(self) -> bool:
        return False  # a weighted blend makes new values, whatever its members do

    def sample(self, shape, *, generator, device) -> Params:
        n, k = shape[0], len(self.ops)
        concentration = torch.full((n, k + 1), float(self.alpha), device=device)
        gamma = torch._standard_gamma(concentration, generator=generator)  # Dirichlet = normalised gammas
        weights = gamma[:, :k] / gamma[:, :k].sum(1, keepdim=True)
        # Beta(a, a) = G1 / (G1 + G2); reuse the spare gamma and draw one more
        spare = torch._standard_gamma(concentration[:, :1], generator=generator)[:, 0]
        original = gamma[:, k] / (gamma[:, k] + spare) if self.keep_original else torch.zeros(n, device=device)
        return {"weights": weights, "original": original,
                "members": [op.sample(shape, generator=generator, device=device) for op in self.ops]}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        members = [op.apply(x, p) for op, p in zip(self.ops, params["members"], strict=True)]
        m = params["original"][:, None, None, None]
        weight = ((1 - m[:, None]) * params["weights"][:, :, None, None, None]).to(work_dtype(x))  # (N, K, 1, 1, 1)
        # the blend overwrites the first member's output, a new batch no one else sees, which saves
        # mapping another one and, on float batches, every temporary; not when an op returned x itself
        first = members[0]
        if not first.is_contiguous() or first.untyped_storage().data_ptr() == x.untyped_storage().data_ptr():
            first = first.clone(memory_format=torch.contiguous_format)
        keep, floating = self.keep_original, x.is_floating_point()

        def blend(a: int, b: int) -> None:  # float batches in place; integer images in float32, rounded back
            mix = first[a:b] if floating else first[a:b].float()
            mix.mul_(weight[a:b, 0])
            for k in range(1, len(members)):
                mix.addcmul_(as_float(members[k][a:b]), weight[a:b, k])
            if keep:
                mix.addcmul_(as_float(x[a:b]), m[a:b].to(mix.dtype))
            if not floating:
                write_block(first, a, b, round_for(mix, x, clamp=False))  # a convex blend stays in range

        in_blocks(x, blend)
        return first


@register("cycling")
@dataclasses.dataclass
class Cycling(Fusion):
    """CycAug: one op per update, switching to the next op of the list every ``interval_steps`` agent steps, cyclically.

    The op at agent step t is ``ops[(t // interval_steps) % len(ops)]``, so it changes exactly at
    multiples of the interval. The paper: 1e5 agent steps (2e5 frames at action repeat 2);
    2e5 for quadruped_walk, quadruped_run and hopper_hop; 2e4 on CARLA.
    """

    title = "CycAug"

    interval_steps: int = 100_000
    """Agent steps (not frames) between switches."""

    def __post_init__(self):
        super().__post_init__()
        check_int(self.interval_steps, "interval_steps", minimum=1)
        self._step = 0

    def set_step(self, step: int) -> None:
        self._step = int(step)
        super().set_step(step)

    def index_at(self, step: int) -> int:
        return (step // self.interval_steps) % len(self.ops)

    @property
    def current(self) -> Augmentation:
        return self.ops[self.index_at(self._step)]

    @property
    def active(self) -> str:
        return self.current.active

    @property
    def exact_on_integers(self) -> bool:
        return self.current.exact_on_integers

    def sample(self, shape, *, generator, device) -> Params:
        i = self.index_at(self._step)  # fixed here so that apply replays the same op
        return {"index": i, "member": self.ops[i].sample(shape, generator=generator, device=device)}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        return self.ops[params["index"]].apply(x, params["member"])


@register("multi_view")
@dataclasses.dataclass
class MultiView(Augmentation):
    """Several square camera views side by side (CARLA: three 84x84 views in 84x252): one draw per sample for all views.

    The width is split into ``views`` square H x H views and ``op`` is applied to each. By default one
    parameter draw per sample is shared by the views, as in the authors' CARLA code, which folds the three
    views into channels before its random shift and Rand PR (so one shift, one pad split, one strength per
    sample for all three cameras; the appendix: "we first resize them to 3x84x84 before applying DA
    operations"). ``independent_views: true`` draws each view's parameters on its own instead (each view a
    batch of its own, so even per-batch draws such as Rand PR's strength differ between views).
    """

    title = "Multi-view"

    op: Any = "rand_pr"
    """The augmentation applied to each view (a spec)."""
    views: int = 3
    """Number of square views side by side; the width must equal views * height."""
    independent_views: bool = False
    """Draw each view's parameters on its own; false (default): one draw per sample shared by every view, as the authors' CARLA code."""

    def __post_init__(self):
        if not isinstance(self.op, Augmentation):
            self.op = build(self.op, where="op")
        check_int(self.views, "views", minimum=1)
        check_bool(self.independent_views, "independent_views")

    def _check(self, shape):
        if shape[-1] != self.views * shape[-2]:
            raise ConfigError(f"views={self.views} needs width = {self.views} x height; got {tuple(shape)}")

    def sample(self, shape, *, generator, device) -> Params:
        self._check(shape)
        n, c, h, _ = shape
        draws = self.views if self.independent_views else 1
        drawn = [self.op.sample((n, c, h, h), generator=generator, device=device) for _ in range(draws)]
        return {"views": drawn * (self.views // draws)}  # shared: the one draw, once per view

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        self._check(x.shape)
        h = x.shape[-2]
        return torch.cat([self.op.apply(x[..., v * h:(v + 1) * h].contiguous(), p)
                          for v, p in enumerate(params["views"])], dim=-1)

    def set_step(self, step: int) -> None:
        self.op.set_step(step)

    def draw_banks(self, run_seed: int, place: tuple[int, ...] = ()) -> None:
        self.op.draw_banks(run_seed, place)  # a wrapper, not a member: the op keeps its place (one bank, every view)

    def banks(self, path: str = "augmentation") -> list[dict]:
        return self.op.banks(path)

    @property
    def active(self) -> str:
        return self.op.active

    @property
    def exact_on_integers(self) -> bool:
        return self.op.exact_on_integers
