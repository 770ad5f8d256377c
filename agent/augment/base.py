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

import torch

from agent.errors import ConfigError
from agent.registry import Registry

Params = dict[str, Any]

AUGMENTATIONS: Registry[type[Augmentation]] = Registry("augmentation")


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

    @property
    def active(self) -> str:
        """Name of the operation in use now (a schedule's current member)."""
        return self.name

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


def build(spec: str | Mapping[str, Any], where: str = "augmentation") -> Augmentation:
    """Build an augmentation from ``"name"`` or ``{"name": ..., **params}``.

    ``where`` says where the spec came from (a file and key), for the error messages.
    """
    if isinstance(spec, str):
        spec = {"name": spec}
    if not isinstance(spec, Mapping) or "name" not in spec:
        raise ConfigError(f"{where}: expected an augmentation name or a mapping with 'name'; got {spec!r}; "
                          f"valid names: {', '.join(AUGMENTATIONS.names())}")
    name = spec["name"]
    if name not in AUGMENTATIONS:
        raise ConfigError(f"{where}.name: unknown augmentation {name!r}; valid: {', '.join(AUGMENTATIONS.names())}")
    cls = AUGMENTATIONS[name]
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    params = {k: v for k, v in spec.items() if k != "name"}
    unknown = sorted(set(params) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown parameter {unknown[0]!r} for augmentation {name!r}; "
                          f"valid: {', '.join(sorted(fields)) or '(none)'}")
    try:
        return cls(**params)
    except ConfigError as e:
        raise ConfigError(f"{where} ({name}): {e}") from None
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where} ({name}): {e}") from None
