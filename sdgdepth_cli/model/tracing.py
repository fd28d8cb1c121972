"""Whether the network is being exported, so that layers take their export forms."""

from __future__ import annotations

import torch


def exporting() -> bool:
    """True while ``torch.export`` (the ONNX exporter) or the TorchScript tracer records the network:
    then the layers whose fast CPU paths use operators those formats do not know (the prior's scatter
    over the hints, oneDNN's fused convolutions) take their export forms, the same arithmetic in
    PyTorch's standard operators."""
    return torch.compiler.is_exporting() or torch.jit.is_tracing()
