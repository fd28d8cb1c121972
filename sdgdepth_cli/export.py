"""Export the network to ONNX or TorchScript for a fixed frame size, and run an exported file.

An exported file holds one frame size: the network pads the frame to its size multiple (edge
pixels repeated, as ``predict`` does) and crops its maps back, inside the graph, so the file takes
the frame as it comes. Inputs: ``left``, ``right`` ``(B, 3, H, W)`` float32 RGB 0..255,
``hint_disparity`` ``(B, 1, H, W)`` px (0 = none), ``focal_baseline`` ``(B,)`` px m; outputs: the maps
of :meth:`~sdgdepth_cli.model.predictor.DepthModel.predict` that the preset has, ``(B, H, W)`` each,
named as it names them. ONNX files take any batch ``B`` (exported from a batch of two: ``torch.export``
would fix a batch of one); TorchScript files, traced, take ``B = 1``, and ``ExportedModel`` runs a
batch through them frame by frame. The file records the preset and its config, so ``infer --engine``
plans a run as it does for the PyTorch model.

ONNX goes through ``torch.export``; TorchScript through tracing. Both see the layers' export forms
where PyTorch's fast CPU paths use operators they do not know (the prior's scatter over the hints,
oneDNN's fused convolutions): :func:`sdgdepth_cli.model.tracing.exporting`.
"""

from __future__ import annotations

import importlib.util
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

from sdgdepth_cli.errors import InputError, library_reason
from sdgdepth_cli.io.atomic import atomic_path
from sdgdepth_cli.model.config import ModelConfig, config_from_dict, config_to_dict
from sdgdepth_cli.model.predictor import DepthModel, padded_maps

FORMATS = ("onnx", "torchscript")
SUFFIXES = {"onnx": ".onnx", "torchscript": ".pt"}
ENGINE_FORMATS = {"onnxruntime": "onnx", "torchscript": "torchscript"}
"""``infer --engine`` -> the export format it runs."""
INPUTS = ("left", "right", "hint_disparity", "focal_baseline")
WITHIN_M = 1e-3
MIN_SHARE_WITHIN = 0.999
"""An export is kept when at least this share of the checked pixels is within :data:`WITHIN_M` of PyTorch's depth."""
_MAX_BATCH = 256
_METADATA = "sdgdepth.json"
"""The key (ONNX metadata) or extra file (TorchScript) that holds the preset, config, size and outputs."""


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


def export(model: DepthModel, size: tuple[int, int], fmt: str, path: Path) -> dict[str, Any]:
    """Write ``model`` for frames of ``size`` as ``fmt`` (one of :data:`FORMATS`) to ``path``
    (atomically: :func:`~sdgdepth_cli.io.atomic.atomic_path`); returns its :func:`metadata`."""
    with atomic_path(path) as staged:
        return _write(model, size, fmt, staged)


def _write(model: DepthModel, size: tuple[int, int], fmt: str, path: Path) -> dict[str, Any]:
    """Write the file of :func:`export` at ``path`` itself; its :func:`metadata`."""
    network = FrameNetwork(model, size).eval()
    record = metadata(model, network, fmt)
    with torch.no_grad(), warnings.catch_warnings(), _quiet_logger("torch.onnx"):
        warnings.simplefilter("ignore")  # the tracer's and exporter's notes on constants: about shapes we fix
        if fmt == "onnx":
            _require_onnx()
            batch = torch.export.Dim("batch", min=1, max=_MAX_BATCH)
            program = torch.onnx.export(network, example_inputs(size, batch=2), input_names=list(INPUTS),
                                        output_names=list(network.outputs), dynamo=True, optimize=False,
                                        verbose=False, dynamic_shapes={name: {0: batch} for name in INPUTS})
            program.model.metadata_props[_METADATA] = json.dumps(record)
            program.save(str(path))
        elif fmt == "torchscript":
            traced = torch.jit.trace(network, example_inputs(size), check_trace=False)
            torch.jit.save(traced, str(path), _extra_files={_METADATA: json.dumps(record)})
        else:
            raise ValueError(f"unknown export format {fmt!r} (known: {', '.join(FORMATS)})")
    return record


def _require_onnx() -> None:
    """Raise :class:`InputError` naming the extra to install when the ONNX packages are missing."""
    missing = [name for name in ("onnx", "onnxscript", "onnxruntime") if importlib.util.find_spec(name) is None]
    if missing:
        raise InputError(None, f"ONNX needs {', '.join(missing)}: pip install -e \".[onnx]\" (or pip install sdgdepth[onnx])")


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


class ExportedModel:
    """An exported file run as :class:`~sdgdepth_cli.model.predictor.DepthModel` is: the same
    ``predict`` arguments and maps, on the CPU, fp32, for frames of the size it was exported for."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.device = torch.device("cpu")
        try:
            record = self._open(path)
        except InputError:
            raise
        except Exception as exc:  # onnxruntime's errors derive from Exception alone; torch's are RuntimeErrors
            raise InputError(path, f"not a file of `sdgdepth export` ({library_reason(exc)})") from None
        self.engine = record["format"]
        self.preset: str = record["preset"]
        self.config: ModelConfig = config_from_dict(record["config"])
        self.size = tuple(record["size"])
        self.outputs = tuple(record["outputs"])
        self.batch: int | None = record.get("batch", 1)
        """Frames per call the file takes; None: any."""

    def _open(self, path: Path) -> dict[str, Any]:
        """Load ``path`` with its runtime and return its :func:`metadata`."""
        if path.suffix == SUFFIXES["onnx"]:
            _require_onnx()
            import onnxruntime

            options = onnxruntime.SessionOptions()
            options.log_severity_level = 3  # errors only: its notes on nodes it cannot fold are not the user's
            options.intra_op_num_threads = torch.get_num_threads()  # as PyTorch's (infer --threads)
            session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            self._run = lambda inputs: [torch.from_numpy(m) for m in session.run(None, {
                name: x.numpy() for name, x in zip(INPUTS, inputs)})]
            return json.loads(session.get_modelmeta().custom_metadata_map[_METADATA])
        extra = {_METADATA: ""}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # PyTorch's advice to move to torch.export
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
        self._run = lambda inputs: list(module(*inputs))
        return json.loads(extra[_METADATA])

    @torch.no_grad()
    def predict(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor | float, precision: str = "fp32") -> dict[str, torch.Tensor]:
        """``DepthModel.predict`` through the exported file (a TorchScript one frame by frame); another
        frame size or a precision other than fp32 raises ``ValueError``."""
        if precision != "fp32":
            raise ValueError(f"{self.path}: an exported model runs in fp32, not {precision}")
        if tuple(left.shape[-2:]) != self.size:
            raise ValueError(f"{self.path}: exported for {self.size[0]}x{self.size[1]} frames, "
                             f"not {left.shape[-2]}x{left.shape[-1]} (export again with --size)")
        fb = torch.as_tensor(focal_baseline, dtype=torch.float32).expand(left.shape[0]).contiguous()
        inputs = [x.float().cpu().contiguous() for x in (left, right, hint_disparity)] + [fb]
        step = left.shape[0] if self.batch is None else self.batch
        parts = [self._run([x[i : i + step] for x in inputs]) for i in range(0, left.shape[0], step)]
        return {name: torch.cat([maps[k] for maps in parts]) for k, name in enumerate(self.outputs)}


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
                   frames: list[tuple[torch.Tensor, ...]]) -> ExportReport:
    """Load the network, :func:`export` it and compare the file with it on a random frame and
    ``frames``."""
    from sdgdepth_cli.model import load_model

    model = load_model(weights, preset=preset, device="cpu", inference_only=True)
    with atomic_path(path) as staged:  # a file already at ``path`` stays unless the new one passes
        record = _write(model, size, fmt, staged)
        largest, share = largest_difference(model, ExportedModel(staged), [example_inputs(size, seed=1), *frames])
        if share < MIN_SHARE_WITHIN:
            raise InputError(path, f"not written: the export differs from PyTorch by more than {WITHIN_M * 1000:g} mm "
                                   f"on {100 * (1 - share):.2f} % of the pixels (largest {largest:.4f} m)")
    return ExportReport(str(path), fmt, model.preset, size, tuple(record["outputs"]), len(frames), largest, share)


def largest_difference(model: DepthModel, exported: ExportedModel,
                       frames: list[tuple[torch.Tensor, ...]]) -> tuple[float, float]:
    """The largest depth difference [m] between ``model`` and ``exported`` over ``frames``
    (``predict`` arguments), and the share of pixels within :data:`WITHIN_M`."""
    differences = []
    for inputs in frames:
        ours = model.predict(*inputs)["depth"]
        theirs = exported.predict(*inputs)["depth"]
        differences.append((ours - theirs).abs().flatten().numpy())
    values = np.concatenate(differences)
    return float(values.max()), float(np.mean(values <= WITHIN_M))
