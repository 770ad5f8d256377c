"""The augmentation interface: sample parameters, then apply them (kornia style).

Every augmentation maps a batch ``x: (N, C, H, W)`` (uint8 or float, any device) to a batch of the
same shape, dtype and device. Randomness comes only from the ``torch.Generator`` passed in, so a
batch can be replayed exactly: ``op.apply(x, op.sample(x.shape, generator=g, device=x.device))``.

Schedules (CycAug) see the training clock through :meth:`Augmentation.set_step`, in agent steps.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from agent.docs import field_docs
from agent.errors import ConfigError
from agent.registry import Registry

Params = dict[str, Any]

AUGMENTATIONS: Registry[type[Augmentation]] = Registry("augmentation")

def paper_abbreviations() -> dict[str, str]:
    """The paper's abbreviations (fusion table, CycAug scalability figure) -> spec names, read off the ops'
    ``abbreviation`` (PC, PR, CS, Tr, Ro, Co; see each op for why). Lower-case spellings build too."""
    return {AUGMENTATIONS[n].abbreviation: n for n in AUGMENTATIONS if AUGMENTATIONS[n].in_paper_tables}


BANK_STREAM = 0xD5E7
"""Spawn-key tag of the D-bank seeds (:func:`bank_seed`): no other stream of a run derives from it."""


def bank_seed(run_seed: int, place: tuple[int, ...] = ()) -> int:
    """The seed of the D-bank of the op at ``place`` in run ``run_seed``: 32 bits of
    ``numpy.random.SeedSequence(run_seed, spawn_key=(BANK_STREAM, *place))``.

    ``place`` is the op's position in the run's augmentation: ``()`` for the augmentation itself, ``(i,)``
    for member ``i`` of a fusion scheme (composing, sampling, mixing, cycling), ``(i, j)`` for member ``j``
    of that member, and so on; ``multi_view`` passes its op's place through (one op, the same bank for every
    view). The op pre-samples its D parameter sets with ``torch.Generator().manual_seed(bank_seed(...))``.
    """
    return int(np.random.SeedSequence(run_seed, spawn_key=(BANK_STREAM, *place)).generate_state(1)[0])


def register(name: str):
    """Class decorator: make a dataclass augmentation buildable by ``name`` from a grid."""

    def add(cls):
        cls.name = name
        return AUGMENTATIONS.register(name)(cls)

    return add


@dataclasses.dataclass
class Augmentation:
    """Base class. Subclasses are dataclasses whose fields are their parameters."""

    name: ClassVar[str] = "base"
    # -- the paper's vocabulary, declared once per op (reports, probes and the grid docs ask the op) ----
    title: ClassVar[str] = ""
    """The op's name as the paper prints it (figure legends, table headers), e.g. "Rand PR"."""
    abbreviation: ClassVar[str] = ""
    """The paper's abbreviation (fusion table, scalability figure), e.g. "PR"; "" where the paper has none."""
    in_paper_tables: ClassVar[bool] = False
    """The abbreviation is one of the six the paper's fusion table uses (and so builds from a grid)."""
    strength_param: ClassVar[str | None] = None
    """The parameter that is the op's strength (the knob that sets its hardness); None: it has none."""
    strength_unit: ClassVar[str] = ""
    """Unit of the strength parameter in words: pixels, degrees or fraction."""
    is_fusion: ClassVar[bool] = False
    """A multi-type fusion scheme (its ``ops`` are the members), not an individual operation."""
    moves_pixels_only: ClassVar[bool] = False
    """``apply`` only copies pixels or sets them to zero (no arithmetic on them), so on a uint8 batch it
    gives exactly the values it gives on that batch converted to float, for 4x fewer bytes moved."""

    def sample(self, shape: torch.Size | tuple[int, ...], *, generator: torch.Generator,
               device: torch.device | str) -> Params:
        """Draw the parameters for a batch of ``shape = (N, C, H, W)``."""
        return {}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        """Apply parameters drawn by :meth:`sample` to ``x``; deterministic."""
        raise NotImplementedError

    def __call__(self, x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        return self.apply(x, self.sample(x.shape, generator=generator, device=x.device))

    def set_step(self, step: int) -> None:
        """Tell the augmentation the current agent step (only schedules care)."""

    def members(self) -> list[tuple[str, Augmentation]]:
        """The ops this one is made of, each with its field path (``ops[0]``); none for a single op."""
        return []

    def draw_banks(self, run_seed: int, place: tuple[int, ...] = ()) -> None:
        """Draw the D-bank of every op of this augmentation that does not pin its own ``seed``, from the run's
        seed and the op's place (:func:`bank_seed`); ``place`` is this augmentation's own."""
        for i, (_, op) in enumerate(self.members()):
            op.draw_banks(run_seed, (*place, i))

    def banks(self, path: str = "augmentation") -> list[dict[str, Any]]:
        """The D-banks this augmentation samples from, one JSON-ready mapping per op that has one (see
        :meth:`agent.augment.hd.ControlledOperation.banks`); ``path`` names this augmentation."""
        return [b for name, op in self.members() for b in op.banks(f"{path}.{name}")]

    @property
    def active(self) -> str:
        """Name of the operation in use now (a schedule's current member)."""
        return self.name

    @property
    def exact_on_integers(self) -> bool:
        """Whether the op in use now only moves or zeroes pixels (see ``moves_pixels_only``)."""
        return self.moves_pixels_only

    def spec(self) -> dict[str, Any]:
        """The fully resolved spec: ``build(op.spec())`` rebuilds an equal op."""
        out: dict[str, Any] = {"name": self.name}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Augmentation):
                value = value.spec()
            elif isinstance(value, (list, tuple)) and value and isinstance(value[0], Augmentation):
                value = [v.spec() for v in value]
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out


def build(spec: str | Mapping[str, Any], where: str = "augmentation", *, seed: int = 0) -> Augmentation:
    """Build an augmentation from ``"name"`` or ``{"name": ..., **params}``.

    ``where`` says where the spec came from (a file and key), for the error messages. ``seed`` is the run's
    seed: the D-banks its ops do not pin are drawn from it (:meth:`Augmentation.draw_banks`).
    """
    if isinstance(spec, str):
        spec = {"name": spec}
    if not isinstance(spec, Mapping) or "name" not in spec:
        raise ConfigError(f"{where}: expected an augmentation name or a mapping with 'name'; got {spec!r}; "
                          f"valid names: {', '.join(AUGMENTATIONS.names())}")
    name = spec["name"]
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name: expected an augmentation name; got {name!r}; "
                          f"valid: {', '.join(AUGMENTATIONS.names())}")
    lookup = {**{k.lower(): v for k, v in paper_abbreviations().items()}, **paper_abbreviations()}
    if name not in AUGMENTATIONS and name in lookup:
        name = lookup[name]
    if name not in AUGMENTATIONS:
        raise ConfigError(f"{where}.name: unknown augmentation {name!r}; valid: {', '.join(AUGMENTATIONS.names())} "
                          f"(or a paper abbreviation: {', '.join(paper_abbreviations())})")
    cls = AUGMENTATIONS[name]
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    params = {k: v for k, v in spec.items() if k != "name"}
    unknown = sorted(set(params) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown parameter {unknown[0]!r} for augmentation {name!r}; "
                          f"valid: {', '.join(sorted(fields)) or '(none)'}")
    try:
        op = cls(**params)
    except ConfigError as e:
        raise ConfigError(f"{where} ({name}): {e}") from None
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where} ({name}): {e}") from None
    op.draw_banks(seed)
    return op


def d_banks(spec: str | Mapping[str, Any], seed: int) -> list[dict[str, Any]]:
    """The D-banks a run of ``seed`` with augmentation ``spec`` samples from (what its start record keeps)."""
    return build(spec, seed=seed).banks()


def describe(cls: type[Augmentation]) -> list[tuple[str, Any, str]]:
    """``(field, default, help)`` for each parameter; the help is the attribute docstring under the field."""
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        out.append((f.name, default, docs.get(f.name, "")))
    return out


def strength_of(spec: Mapping[str, Any]) -> float:
    """An op spec's strength as one number: its strength parameter's value (a range's midpoint), nan
    for an op without one (none, fusion schemes). Units: the op's ``strength_unit``."""
    cls = AUGMENTATIONS[spec["name"]]
    value = spec.get(cls.strength_param) if cls.strength_param else None
    if isinstance(value, (list, tuple)):
        return (float(value[0]) + float(value[-1])) / 2
    return float("nan") if value is None else float(value)
