"""Run a file that ``sdgdepth export`` wrote, as the PyTorch model is run (``infer --engine``).

Inputs: ``left``, ``right`` ``(B, 3, H, W)`` float32 RGB 0..255, ``hint_disparity`` ``(B, 1, H, W)``
px (0 = none), ``focal_baseline`` ``(B,)`` px m; outputs: the maps of
:meth:`~sdgdepth_cli.model.predictor.DepthModel.predict` that the preset has, ``(B, H, W)`` each,
named as it names them. ONNX files take any batch; TorchScript files take one frame, and
:class:`ExportedModel` runs a batch through them frame by frame. Writing the files is
:mod:`sdgdepth_cli.convert.export`'s job.
"""

from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path
from typing import Any

import torch

from sdgdepth_cli.core.errors import InputError, library_reason
from sdgdepth_cli.model.config import ModelConfig, config_from_dict

FORMATS = ("onnx", "torchscript")
SUFFIXES = {"onnx": ".onnx", "torchscript": ".pt"}
ENGINE_FORMATS = {"onnxruntime": "onnx", "torchscript": "torchscript"}
"""``infer --engine`` -> the export format it runs."""
INPUTS = ("left", "right", "hint_disparity", "focal_baseline")
METADATA_KEY = "sdgdepth.json"
"""The key (ONNX metadata) or extra file (TorchScript) that holds the preset, config, size and outputs."""


def require_onnx() -> None:
    """Raise :class:`InputError` naming the extra to install when the ONNX packages are missing."""
    missing = [name for name in ("onnx", "onnxscript", "onnxruntime") if importlib.util.find_spec(name) is None]
    if missing:
        raise InputError(None, f"ONNX needs {', '.join(missing)}: pip install -e \".[onnx]\" (or pip install sdgdepth[onnx])")



class ExportedModel:
    """An exported file run as :class:`~sdgdepth_cli.model.predictor.DepthModel` is: the same
    ``predict`` arguments and maps, on the CPU, fp32, for frames of the size it was exported for."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.device = torch.device("cpu")
        self.threads = torch.get_num_threads()
        """CPU threads the engine computes with: PyTorch's (``infer --threads``)."""
        self.session: Any = None
        """The onnxruntime session of an ONNX file (None for TorchScript)."""
        try:
            record = self._open(path)
        except InputError:
            raise
        except Exception as exc:  # onnxruntime's errors derive from Exception alone; torch's are RuntimeErrors
            raise InputError(path, f"not a file of `sdgdepth export` ({library_reason(exc)})") from None
        self.engine = record["format"]
        self.runtime = next(engine for engine, fmt in ENGINE_FORMATS.items() if fmt == self.engine)
        """What runs the file (``infer --engine``)."""
        self.preset: str = record["preset"]
        self.config: ModelConfig = config_from_dict(record["config"])
        self.size = tuple(record["size"])
        self.outputs = tuple(record["outputs"])
        self.batch: int | None = record.get("batch", 1)
        """Frames per call the file takes; None: any."""

    def _open(self, path: Path) -> dict[str, Any]:
        """Load ``path`` with its runtime and return its :func:`metadata`."""
        if path.suffix == SUFFIXES["onnx"]:
            require_onnx()
            import onnxruntime

            options = onnxruntime.SessionOptions()
            options.log_severity_level = 3  # errors only: its notes on nodes it cannot fold are not the user's
            options.intra_op_num_threads = self.threads
            # No memory pattern: it plans one arena for shapes seen before, and the prior's shapes follow
            # the hints of each frame; without it the engine peaks lower and runs faster
            # (docs/guide/export.md).
            options.enable_mem_pattern = False
            session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            self.session = session
            self._run = lambda inputs: [torch.from_numpy(m) for m in session.run(None, {
                name: x.numpy() for name, x in zip(INPUTS, inputs)})]
            return json.loads(session.get_modelmeta().custom_metadata_map[METADATA_KEY])
        extra = {METADATA_KEY: ""}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # PyTorch's advice to move to torch.compile
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
            record = json.loads(extra[METADATA_KEY])
            # Frozen (weights as constants) and optimised for inference here, where it runs, not in
            # the file: torch folds the batch norms and moves the convolutions to oneDNN (about twice
            # as fast, docs/guide/export.md), but a module so optimised does not load again once saved.
            module = torch.jit.optimize_for_inference(torch.jit.freeze(module.eval()))
        self._run = lambda inputs: list(module(*inputs))
        return record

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
