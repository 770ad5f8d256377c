"""A user's plugin module as test data: the source of a one-op file (``Dim``, a random darkening, with the paper's
vocabulary on its class) and of a -HD op (``StripeHD``) to add to it, each with ``{op}`` for the op's registry
name (a name is taken once per process: each test draws its own). Importing the module touches ``IMPORTED``
beside it, the proof a test reads that a command imported it."""

DIM_OP = '''
import dataclasses
import pathlib

import torch

from agent.augment import Augmentation, register
from agent.augment.checks import check_number

pathlib.Path(__file__).with_name("IMPORTED").touch()  # the tests' proof that this module was imported


@register("{op}")
@dataclasses.dataclass
class Dim(Augmentation):
    """Darken each frame by a random fraction up to ``amount``."""

    title = "Random Dim"
    abbreviation = "Dm"
    strength_param = "amount"
    strength_unit = "fraction"

    amount: float = 0.3
    """The largest fraction of brightness taken away (the strength)."""

    def __post_init__(self):
        check_number(self.amount, "amount", minimum=0.0, maximum=1.0)

    def sample(self, shape, *, generator, device):
        return {{"keep": 1 - self.amount * torch.rand(shape[0], 1, 1, 1, generator=generator, device=device)}}

    def apply(self, x, params):
        return (x.float() * params["keep"]).round().to(x.dtype)
'''

HD_OP = '''

from agent.augment.hd import ControlledOperation
from agent.augment.strength import MAX_PIXELS, uniform_upto


@register("{op}_hd")
@dataclasses.dataclass
class StripeHD(ControlledOperation):
    title = "Stripe-HD"

    def draw_sets(self, total, generator):
        return torch.stack([uniform_upto(MAX_PIXELS - total, generator), total], dim=1)

    def apply_sets(self, x, sets):
        top = sets[:, :1].clamp(max=x.shape[-2] - sets[:, 1:])
        i = torch.arange(x.shape[-2], device=x.device) - top
        return x.masked_fill(((i >= 0) & (i < sets[:, 1:]))[:, None, :, None], 0)
'''
