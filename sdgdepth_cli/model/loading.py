"""Building a :class:`~sdgdepth_cli.model.predictor.DepthModel` from a checkpoint, or from the
weights bundled with the package (:func:`load_model`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.model.checkpoints import load_state, network_config, parse_checkpoint, read_checkpoint
from sdgdepth_cli.model.config import DEFAULT_PRESET, PRESETS
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.model.predictor import DepthModel
from sdgdepth_cli.runtime.devices import resolve_device
from sdgdepth_cli.runtime.heap import release_free_memory

BUNDLED_PRESET = DEFAULT_PRESET
"""The preset whose trained weights are used when no checkpoint is given."""
_WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"


def bundled_presets() -> tuple[str, ...]:
    """Presets whose trained weights ship inside the package (``sdgdepth_cli/weights/<preset>.pt``)."""
    return tuple(sorted(p.stem for p in _WEIGHTS_DIR.glob("*.pt") if p.stem in PRESETS))


def bundled_weights(preset: str) -> Path:
    """Path of the packaged weights of ``preset``; :class:`InputError` when none ship for it."""
    path = _WEIGHTS_DIR / f"{preset}.pt"
    if preset not in bundled_presets():
        raise InputError(None, f"no bundled weights for preset {preset!r} (pass --weights with a checkpoint file; "
                               f"bundled: {', '.join(bundled_presets())})")
    return path


def load_model(weights: str | Path | Mapping[str, torch.Tensor] | None, preset: str | None = None,
               device: str | torch.device = "auto", inference_only: bool = False) -> DepthModel:
    """Build the network of ``preset`` and load ``weights`` into it.

    ``weights``: a checkpoint path (the authors' ``.pth``, a bare or ``module.``-prefixed state
    dict, or our format), a state dict in memory, or None for the weights bundled with the
    package (preset ``guided`` unless another is named; trained on synthetic scenes, see the README).
    The network is built from the config the checkpoint records; for files that record none, from
    ``preset``'s (default: the recorded preset, else ``official``). Unusable weights raise
    :class:`InputError` (one line). ``inference_only`` keeps the batch-norm-folded network alone
    (:class:`DepthModel`): what ``infer`` runs, with one copy of the weights less in memory.
    """
    if weights is None:
        weights = bundled_weights(preset or BUNDLED_PRESET)
    source = "state dict" if isinstance(weights, Mapping) else str(weights)
    checkpoint = parse_checkpoint(weights, source) if isinstance(weights, Mapping) else read_checkpoint(weights)
    name, config = network_config(checkpoint, preset, source)
    network = SDGDepthNet(config)
    load_state(network, checkpoint.state, source)
    written_by = checkpoint.written_by
    del checkpoint  # its tensors were copied into the network: free them before folding makes more
    model = DepthModel(network, name, resolve_device(device), inference_only, written_by)
    if inference_only:
        del network
        release_free_memory()  # the checkpoint's and the unfolded network's tensors
    return model
