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
from sdgdepth_cli.model.shapes import check_stereo_inputs
from sdgdepth_cli.model.subpixel import fuse_nearest_upsampling
from sdgdepth_cli.runtime.precision import check_precision, precision_scope

PREDICT_FIELDS = {
    "depth": "depth",
    "refined_disparity": "disparity_full",
    "disparity": "disparity_half",
    "disparity_s3": "disparity_quarter",
    "disparity_s4": "disparity_eighth",
    "hint": "hint",
    "confidence": "confidence",
    "prior": "prior",
    "stereo_weight": "stereo_weight",
}
"""``predict``'s keys (a stable API) -> the :class:`~sdgdepth_cli.model.outputs.NetworkOutput` field each
comes from; ``prior`` and ``stereo_weight`` only for presets with a dense prior (``config.prior``)."""


def symmetric_padding(height: int, width: int, multiple: int) -> tuple[int, int, int, int]:
    """``(left, right, top, bottom)`` padding up to the next multiple, the odd pixel at the end.

    >>> symmetric_padding(375, 1242, 128)  # KITTI's 375x1242 -> 384x1280
    (19, 19, 4, 5)
    """
    pad_h = -height % multiple
    pad_w = -width % multiple
    return pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2


def inference_copy(network: SDGDepthNet) -> SDGDepthNet:
    """The eval copy ``predict`` runs: batch norms folded into their convolutions, and each nearest
    2x upsampling merged with the 3x3 convolution after it into one transposed convolution
    (:mod:`~sdgdepth_cli.model.subpixel`). ``network`` is left as it was."""
    return fuse_nearest_upsampling(fold_batch_norm(network))


class DepthModel:
    """Inference wrapper: ``predict(left, right, hint_disparity, focal_baseline) -> dict``.

    ``network`` stays the trainable network (batch norms, ``state_dict()``); ``predict`` runs its
    :func:`inference_copy`, made here and redone whenever a weight of
    ``network`` changes. With ``inference_only`` only the folded copy is kept: one copy of the
    weights less in memory (144 MB for ``official``), and no ``network`` to change or save.
    ``written_by``: the sdgdepth that wrote the weights' checkpoint, where it records one.
    """

    def __init__(self, network: SDGDepthNet, preset: str, device: torch.device, inference_only: bool = False,
                 written_by: str | None = None) -> None:
        network = network.to(device).eval()
        self.preset = preset
        self.written_by = written_by
        self.device = device
        self.config: ModelConfig = network.config
        self._folded = inference_copy(network)
        self._trainable = None if inference_only else network
        self._signature = None if inference_only else weights_signature(network)

    @property
    def network(self) -> SDGDepthNet:
        """The network with its batch norms (its weights, ``state_dict()``), if it was kept."""
        if self._trainable is None:
            raise RuntimeError("this model was loaded inference_only: it keeps the folded network alone")
        return self._trainable

    @property
    def inference_network(self) -> SDGDepthNet:
        """The :func:`inference_copy` of ``network``, made again if its weights changed."""
        if self._trainable is not None:
            signature = weights_signature(self._trainable)
            if signature != self._signature:
                self._folded, self._signature = inference_copy(self._trainable), signature
        return self._folded

    @torch.no_grad()
    def predict(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor | float, precision: str = "fp32") -> dict[str, torch.Tensor]:
        """Dense depth for a batch of rectified stereo pairs with sparse disparity hints.

        Args: ``left``, ``right`` ``(B, 3, H, W)`` RGB 0..255; ``hint_disparity`` ``(B, 1, H, W)`` px,
        0 = none; ``focal_baseline`` ``(B,)`` focal [px] x baseline [m] (a float for all); ``precision``:
        one of :data:`~sdgdepth_cli.runtime.precision.PRECISIONS` (``fp32`` is IEEE fp32, on GPUs too). A bad
        shape raises :class:`~sdgdepth_cli.model.shapes.ShapeError` (a ``ValueError``) naming it.

        Returns ``(B, H, W)`` float32 tensors on the model's device, under these keys (a stable API,
        :data:`PREDICT_FIELDS`):

        - ``depth`` [m];
        - ``refined_disparity`` [px]: after DDC, depth = focal_baseline / it;
        - ``disparity``, ``disparity_s3``, ``disparity_s4`` [px]: the stereo stages at 1/2, 1/4, 1/8 resolution;
        - ``hint`` [px]: the propagated hints, raw hints written over them; ``confidence`` (0..1);
        - with a dense prior only: ``prior`` [px] and ``stereo_weight`` (0..1, stereo's share).
        """
        fb = torch.as_tensor(focal_baseline, dtype=torch.float32)
        if fb.ndim == 0:
            fb = fb.expand(left.shape[0])
        check_stereo_inputs(left, right, hint_disparity, fb, map_name="hint_disparity")
        if not bool(torch.all(fb > 0)):
            raise ValueError(f"focal_baseline must be positive, got {fb.tolist()}")
        check_precision(precision)
        inputs = [x.to(self.device, torch.float32) for x in (left, right, hint_disparity)]
        with precision_scope(self.device.type, precision):
            maps = padded_maps(self.inference_network, *inputs, fb.to(self.device))
        return {key: m.float() for key, m in maps.items()}


def padded_maps(network: SDGDepthNet, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor) -> dict[str, torch.Tensor]:
    """The network on frames of any size: padded to its size multiple (edge pixels repeated), run,
    and each of :data:`PREDICT_FIELDS` it has cropped back to ``(B, H, W)``. What ``predict`` and
    the exported graphs (:mod:`sdgdepth_cli.convert.export`) compute."""
    h, w = left.shape[-2:]
    pad = symmetric_padding(h, w, network.config.size_multiple)
    out = network(*(F.pad(x, pad, mode="replicate") for x in (left, right, hint_disparity)), focal_baseline)
    top, left_pad = pad[2], pad[0]
    maps = {key: getattr(out, field) for key, field in PREDICT_FIELDS.items()}
    return {key: m[:, 0, top : top + h, left_pad : left_pad + w] for key, m in maps.items() if m is not None}
