"""``DepthModel``: the network behind a stable inference API for any image size, batch and device.

The network needs sizes that are multiples of 128; ``predict`` pads symmetrically by edge
replication (as the authors' evaluation does: KITTI's 375x1242 becomes 384x1280) and crops back.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from sdgdepth_cli.model.config import ModelConfig
from sdgdepth_cli.model.folding import fold_batch_norm, weights_signature
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.precision import check_precision, precision_scope

OUTPUT_KEYS = ("depth", "refined_disparity", "disparity", "disparity_s3", "disparity_s4", "hint", "confidence")
PRIOR_KEYS = ("prior", "stereo_weight")
"""Also returned by presets with a dense prior (``config.prior``)."""


def symmetric_padding(height: int, width: int, multiple: int) -> tuple[int, int, int, int]:
    """``(left, right, top, bottom)`` padding up to the next multiple, the odd pixel at the end."""
    pad_h = -height % multiple
    pad_w = -width % multiple
    return pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2


class DepthModel:
    """Inference wrapper: ``predict(left, right, hint_disparity, focal_baseline) -> dict``.

    ``network`` stays the trainable network (batch norms, ``state_dict()``); ``predict`` runs a copy
    with the batch norms folded into the convolutions, made here and redone whenever a weight of
    ``network`` changes.
    """

    def __init__(self, network: SDGDepthNet, preset: str, device: torch.device) -> None:
        self.network = network.to(device).eval()
        self.preset = preset
        self.device = device
        self._folded = fold_batch_norm(self.network)
        self._signature = weights_signature(self.network)

    @property
    def inference_network(self) -> SDGDepthNet:
        """The batch-norm-folded eval copy of ``network``, refolded if its weights changed."""
        signature = weights_signature(self.network)
        if signature != self._signature:
            self._folded, self._signature = fold_batch_norm(self.network), signature
        return self._folded

    @property
    def config(self) -> ModelConfig:
        return self.network.config

    def _check(self, left: torch.Tensor, right: torch.Tensor, hint: torch.Tensor, fb: torch.Tensor) -> None:
        if left.ndim != 4 or left.shape[1] != 3:
            raise ValueError(f"left must be (B, 3, H, W), got {tuple(left.shape)}")
        if right.shape != left.shape:
            raise ValueError(f"right {tuple(right.shape)} must match left {tuple(left.shape)}")
        b, _, h, w = left.shape
        if hint.shape != (b, 1, h, w):
            raise ValueError(f"hint_disparity must be {(b, 1, h, w)}, got {tuple(hint.shape)}")
        if fb.shape != (b,) or not bool(torch.all(fb > 0)):
            raise ValueError(f"focal_baseline must be ({b},) and positive, got {tuple(fb.shape)}")

    @torch.no_grad()
    def predict(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor | float, precision: str = "fp32") -> dict[str, torch.Tensor]:
        """Dense depth for a batch of rectified stereo pairs with sparse disparity hints.

        Args: ``left``, ``right`` ``(B, 3, H, W)`` RGB 0..255; ``hint_disparity`` ``(B, 1, H, W)`` px,
        0 = none; ``focal_baseline`` ``(B,)`` focal [px] x baseline [m] (a float for all).
        Returns ``(B, H, W)`` float32 tensors on the model's device: ``depth`` [m],
        ``refined_disparity`` (after DDC: depth = focal_baseline / it), ``disparity`` (finest stereo stage, px), ``disparity_s3``, ``disparity_s4``, ``hint`` (propagated) and
        ``confidence``; with a dense prior also ``prior`` [px] and ``stereo_weight`` (0..1).
        ``precision``: one of :data:`~sdgdepth_cli.precision.PRECISIONS` (``fp32`` is IEEE fp32, on GPUs too).
        """
        fb = torch.as_tensor(focal_baseline, dtype=torch.float32)
        if fb.ndim == 0:
            fb = fb.expand(left.shape[0])
        self._check(left, right, hint_disparity, fb)
        check_precision(precision)
        h, w = left.shape[-2:]
        pad = symmetric_padding(h, w, self.config.size_multiple)
        inputs = [F.pad(x.to(self.device, torch.float32), pad, mode="replicate") for x in (left, right, hint_disparity)]
        with precision_scope(self.device.type, precision):
            out = self.inference_network(*inputs, fb.to(self.device))
        top, left_pad = pad[2], pad[0]
        return {k: out[k][:, 0, top : top + h, left_pad : left_pad + w].float() for k in (*OUTPUT_KEYS, *PRIOR_KEYS)
                if k in out}
