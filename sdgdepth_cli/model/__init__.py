"""The SDG-Depth network and its stable Python API.

>>> import torch
>>> from sdgdepth_cli.model import load_model
>>> model = load_model(None, preset="lite", device="cpu")  # or a checkpoint: load_model("model_kitti.pth")
>>> left = torch.rand(1, 3, 60, 90) * 255                   # RGB 0..255, any size
>>> right, hint_disparity = left.roll(-2, dims=-1), torch.zeros(1, 1, 60, 90)  # hints [px], 0 = none
>>> out = model.predict(left, right, hint_disparity, focal_baseline=380.0)
>>> out["depth"].shape  # (B, H, W), metres
torch.Size([1, 60, 90])

The names are imported on first use, so that importing a torch-free module of this package
(:mod:`~sdgdepth_cli.model.config`, which ``sdgdepth --help`` reads) imports no torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sdgdepth_cli.model.config import DEFAULT_PRESET, PRESETS, ModelConfig, get_preset
    from sdgdepth_cli.model.loading import BUNDLED_PRESET, bundled_presets, bundled_weights, load_model
    from sdgdepth_cli.model.network import SDGDepthNet
    from sdgdepth_cli.model.predictor import DepthModel

__all__ = ["BUNDLED_PRESET", "DEFAULT_PRESET", "bundled_presets", "DepthModel", "ModelConfig", "PRESETS", "SDGDepthNet", "bundled_weights", "get_preset", "load_model"]

_HOMES = {"DEFAULT_PRESET": "config", "PRESETS": "config", "ModelConfig": "config", "get_preset": "config",
          "BUNDLED_PRESET": "loading", "bundled_presets": "loading", "bundled_weights": "loading",
          "load_model": "loading", "SDGDepthNet": "network", "DepthModel": "predictor"}
"""The submodule each name of :data:`__all__` is defined in."""


def __getattr__(name: str) -> Any:
    """``name`` of :data:`__all__` from its submodule, imported now (PEP 562)."""
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    globals()[name] = value
    return value
