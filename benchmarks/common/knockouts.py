"""The knock-outs: a trained network with one learned part switched off at inference (the same
weights), and the network's prior alone; what every ablation table compares the full network with."""

from __future__ import annotations

from dataclasses import fields, replace

import torch

from sdgdepth_cli.model import DepthModel, SDGDepthNet
from sdgdepth_cli.model.ablation import Ablation
from sdgdepth_cli.model.checkpoints import Checkpoint, load_state, network_config
from sdgdepth_cli.model.config import ModelConfig, switched_off

VARIANTS: dict[str, tuple[str, ...]] = {
    "full": (),
    **{switch.metadata["flag"].replace("-", "_"): (switch.name,) for switch in fields(Ablation)},
}
"""The switches each variant turns off."""


PRIOR_VARIANTS = {
    "no_prior": {"prior": None},
    "prior_only": {},
}
"""For presets with a dense prior: stereo alone into DDC (the fusion removed), and the prior alone
(the fusion's stereo weight forced to 0; knock-out only)."""


def variant_config(base: ModelConfig, name: str) -> ModelConfig:
    """The config of variant ``name`` of the network ``base``."""
    if name in PRIOR_VARIANTS:
        return replace(base, **PRIOR_VARIANTS[name])
    return switched_off(base, VARIANTS[name])


def knockout_network(full: Checkpoint, source: str, preset: str | None, name: str) -> DepthModel:
    """The full network's weights (read from ``source``) in its variant ``name``."""
    label, config = network_config(full, preset, source)
    network = SDGDepthNet(variant_config(config, name))
    kept = network.state_dict()
    load_state(network, {k: v for k, v in full.state.items() if k in kept}, source)
    return DepthModel(network, label, torch.device("cpu"))


def prior_only(model: DepthModel) -> DepthModel:
    """``model`` with the fusion's stereo weight forced to 0: DDC refines the prior alone."""
    with torch.no_grad():
        model.network.fusion.weight_head.bias[2] = -1e4
    return model
