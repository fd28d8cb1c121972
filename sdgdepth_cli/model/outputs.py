"""What ``SDGDepthNet.forward`` returns: every map as a named field, the training heads by name.

Disparities are named by the resolution of the stage that estimated them (``eighth``: the
full-range 1/8 volume, ``quarter`` and ``half``: the two refinement stages, ``full``: after DDC)
and all come upsampled to the input's ``(B, 1, H, W)``, in full-resolution pixels.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields, replace

import torch


class Head(enum.Enum):
    """A supervised disparity head: a stage's two auxiliary heads and its output, then DDC's."""

    EIGHTH_AUX1 = "eighth_aux1"
    EIGHTH_AUX2 = "eighth_aux2"
    EIGHTH = "eighth"
    QUARTER_AUX1 = "quarter_aux1"
    QUARTER_AUX2 = "quarter_aux2"
    QUARTER = "quarter"
    HALF_AUX1 = "half_aux1"
    HALF_AUX2 = "half_aux2"
    HALF = "half"
    REFINED = "refined"


STAGE_HEADS: dict[int, tuple[Head, Head, Head]] = {
    8: (Head.EIGHTH_AUX1, Head.EIGHTH_AUX2, Head.EIGHTH),
    4: (Head.QUARTER_AUX1, Head.QUARTER_AUX2, Head.QUARTER),
    2: (Head.HALF_AUX1, Head.HALF_AUX2, Head.HALF),
}
"""The heads of the stage at 1/factor resolution, by factor: first and second auxiliary, output."""


@dataclass(frozen=True)
class SupervisedHead:
    """One disparity estimate the training loss supervises: ``(B, 1, H, W)`` [px]."""

    head: Head
    disparity: torch.Tensor


@dataclass(frozen=True)
class NetworkOutput:
    """The network's maps, all ``(B, 1, H, W)``.

    ``prior`` and ``stereo_weight`` only with a dense prior (``config.prior``); ``heads`` only in
    training mode (empty in eval, so inference keeps no auxiliary map alive).
    """

    depth: torch.Tensor
    """[m], from ``disparity_full``."""
    disparity_full: torch.Tensor
    """The disparity DDC converts to depth, after its residual (without DDC: the one it would convert)."""
    disparity_half: torch.Tensor
    """The finest stereo stage (1/2 resolution)."""
    disparity_quarter: torch.Tensor
    disparity_eighth: torch.Tensor
    hint: torch.Tensor
    """Propagated hints [px], the raw hints written over them (without DP: the raw hints)."""
    confidence: torch.Tensor
    """0..1: the weighted share of DP taps that carried a hint (without DP: 1 at raw hints)."""
    prior: torch.Tensor | None = None
    """The dense joint bilateral prior [px]."""
    stereo_weight: torch.Tensor | None = None
    """0..1: the fusion's weight of stereo over the prior."""
    heads: tuple[SupervisedHead, ...] = ()

    def float(self) -> NetworkOutput:
        """The same outputs in float32 (what the loss expects after a reduced-precision forward)."""
        maps = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "heads"}
        return replace(self, **{k: v.float() for k, v in maps.items() if v is not None},
                       heads=tuple(SupervisedHead(h.head, h.disparity.float()) for h in self.heads))
