"""Export the network to ONNX or TorchScript for a fixed frame size, checked against PyTorch.

An exported file holds one frame size: the network pads the frame to its size multiple (edge
pixels repeated, as ``predict`` does) and crops its maps back, inside the graph, so the file takes
the frame as it comes. Inputs and outputs are those of :mod:`sdgdepth_cli.methods.exported`, which
runs the files. ONNX files take any batch (exported from a batch of two: ``torch.export`` would fix
a batch of one); TorchScript files, traced, take one frame. The file records the preset and its
config, so ``infer --engine`` plans a run as it does for the PyTorch model.

ONNX goes through ``torch.export``; TorchScript through tracing. Both see the layers' export forms
where PyTorch's fast CPU paths use operators they do not know (the prior's scatter over the hints,
oneDNN's fused convolutions): :func:`sdgdepth_cli.model.tracing.exporting`.
"""

from __future__ import annotations

import json
import logging
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.io.atomic import atomic_path
from sdgdepth_cli.methods.exported import FORMATS, INPUTS, METADATA_KEY, ExportedModel, require_onnx
from sdgdepth_cli.model.config import config_to_dict
from sdgdepth_cli.model.predictor import DepthModel, padded_maps

WITHIN_M = 1e-3
MIN_SHARE_WITHIN = 0.999
"""An export is kept when at least this share of the checked pixels is within :data:`WITHIN_M` of PyTorch's depth."""
_MAX_BATCH = 256


class FrameNetwork(nn.Module):
    """The inference network for frames of ``size`` ``(H, W)``: :func:`padded_maps`, its maps returned
    as a tuple in the order of ``outputs``."""

    def __init__(self, model: DepthModel, size: tuple[int, int]) -> None:
        super().__init__()
        self.network = model.inference_network
        self.size = size
        with torch.no_grad():  # one probe: which maps this preset has
            self.outputs = tuple(padded_maps(self.network, *example_inputs(size)))

    def forward(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor) -> tuple[torch.Tensor, ...]:
        maps = padded_maps(self.network, left, right, hint_disparity, focal_baseline)
        return tuple(maps[name] for name in self.outputs)


def example_inputs(size: tuple[int, int], seed: int = 0, batch: int = 1) -> tuple[torch.Tensor, ...]:
    """``batch`` random frames of ``size`` with hints on 5 % of the pixels (what an export is traced
    and first checked with)."""
    generator = torch.Generator().manual_seed(seed)
    h, w = size
    left = torch.rand(batch, 3, h, w, generator=generator) * 255
    right = torch.roll(left, -4, dims=-1)
    hints = torch.where(torch.rand(batch, 1, h, w, generator=generator) < 0.05, torch.full((batch, 1, h, w), 4.0),
                        torch.zeros(batch, 1, h, w))
    return left, right, hints, torch.full((batch,), 100.0)


def metadata(model: DepthModel, network: FrameNetwork, fmt: str) -> dict[str, Any]:
    """What an exported file records about itself."""
    return {"format": fmt, "preset": model.preset, "config": config_to_dict(model.config),
            "size": list(network.size), "outputs": list(network.outputs), "batch": None if fmt == "onnx" else 1}


def export(model: DepthModel, size: tuple[int, int], fmt: str, path: Path, observer: Observer = SILENT) -> dict[str, Any]:
    """Write ``model`` for frames of ``size`` as ``fmt`` (one of :data:`FORMATS`) to ``path``
    (atomically: :func:`~sdgdepth_cli.io.atomic.atomic_path`); returns its :func:`metadata`.
    ``observer`` is told each stage of the export as it starts."""
    with atomic_path(path) as staged:
        return _write(model, size, fmt, staged, observer)


def _write(model: DepthModel, size: tuple[int, int], fmt: str, path: Path, observer: Observer) -> dict[str, Any]:
    """Write the file of :func:`export` at ``path`` itself; its :func:`metadata`."""
    network = FrameNetwork(model, size).eval()
    record = metadata(model, network, fmt)
    with torch.no_grad(), warnings.catch_warnings(), _quiet_logger("torch.onnx"):
        warnings.simplefilter("ignore")  # the tracer's and exporter's notes on constants: about shapes we fix
        if fmt == "onnx":
            require_onnx()
            observer.stage("recording the graph")
            batch = torch.export.Dim("batch", min=1, max=_MAX_BATCH)
            program = torch.export.export(network, example_inputs(size, batch=2),
                                          dynamic_shapes={name: {0: batch} for name in INPUTS})
            observer.stage("writing ONNX (operators, constant folding)")
            onnx_program = torch.onnx.export(program, input_names=list(INPUTS), output_names=list(network.outputs),
                                             dynamo=True, optimize=True, verbose=False)
            onnx_program.model.metadata_props[METADATA_KEY] = json.dumps(record)
            onnx_program.save(str(path))
        elif fmt == "torchscript":
            observer.stage("tracing")
            traced = torch.jit.trace(network, example_inputs(size), check_trace=False)
            torch.jit.save(traced, str(path), _extra_files={METADATA_KEY: json.dumps(record)})
        else:
            raise ValueError(f"unknown export format {fmt!r} (known: {', '.join(FORMATS)})")
    return record


@contextmanager
def _quiet_logger(name: str) -> Iterator[None]:
    """Errors only from logger ``name`` meanwhile (the ONNX exporter lists every optional operator
    library it does not find, none of which this network uses)."""
    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


@dataclass(frozen=True)
class ExportReport:
    """What ``sdgdepth export`` wrote and how closely it follows PyTorch."""

    path: str
    format: str
    preset: str
    size: tuple[int, int]
    outputs: tuple[str, ...]
    frames_checked: int
    largest_m: float
    share_within: float
    """Of the checked pixels, the share whose depth is within 1 mm of PyTorch's."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def export_checked(weights: Path | None, preset: str | None, size: tuple[int, int], fmt: str, path: Path,
                   frames: list[tuple[torch.Tensor, ...]], observer: Observer = SILENT) -> ExportReport:
    """Load the network, :func:`export` it and compare the file with it on a random frame and
    ``frames``; ``observer`` follows the stages and the frames checked."""
    from sdgdepth_cli.model import load_model

    model = load_model(weights, preset=preset, device="cpu", inference_only=True)
    with atomic_path(path) as staged:  # a file already at ``path`` stays unless the new one passes
        record = _write(model, size, fmt, staged, observer)
        checked = [example_inputs(size, seed=1), *frames]
        observer.stage("checking against PyTorch", total=len(checked))
        largest, share = largest_difference(model, ExportedModel(staged), checked, observer)
        if share < MIN_SHARE_WITHIN:
            raise InputError(path, f"not written: the export differs from PyTorch by more than {WITHIN_M * 1000:g} mm "
                                   f"on {100 * (1 - share):.2f} % of the pixels (largest {largest:.4f} m)")
    return ExportReport(str(path), fmt, model.preset, size, tuple(record["outputs"]), len(frames), largest, share)


def largest_difference(model: DepthModel, exported: ExportedModel, frames: list[tuple[torch.Tensor, ...]],
                       observer: Observer = SILENT) -> tuple[float, float]:
    """The largest depth difference [m] between ``model`` and ``exported`` over ``frames``
    (``predict`` arguments), and the share of pixels within :data:`WITHIN_M`."""
    differences = []
    for inputs in frames:
        ours = model.predict(*inputs)["depth"]
        theirs = exported.predict(*inputs)["depth"]
        differences.append((ours - theirs).abs().flatten().numpy())
        observer.advance()
    values = np.concatenate(differences)
    return float(values.max()), float(np.mean(values <= WITHIN_M))
