"""An ``infer`` job end to end: the input (a manifest, a prepared folder or a dataset folder to
prepare first), the model or classical method, the run, and the frames prepare could not make.

:func:`infer_job` is what ``sdgdepth infer`` calls once; it reports progress and one-line
messages through an :class:`~sdgdepth_cli.core.observer.Observer`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.core.version import __version__, newer_than_this
from sdgdepth_cli.inference.frames import FrameFailure
from sdgdepth_cli.inference.inputs import check_dataset, find_manifest, prepare_into
from sdgdepth_cli.inference.outputs import OutputSpec, check_outputs
from sdgdepth_cli.inference.plan import ScaleRequest
from sdgdepth_cli.inference.run_options import RunOptions, Shard
from sdgdepth_cli.inference.runner import Predictor, run_inference
from sdgdepth_cli.inference.summary import RunSummary
from sdgdepth_cli.inference.support import support_constants
from sdgdepth_cli.inference.uncertainty import FITTED
from sdgdepth_cli.io.manifest import ManifestEntry, read_manifest
from sdgdepth_cli.runtime.launch import LaunchContext
from sdgdepth_cli.runtime.precision import AUTO

MAX_LISTED_REDONE = 5
"""Frames redone for other inputs are named up to this many; all are counted."""


@dataclass(frozen=True)
class InferRequest:
    """What ``sdgdepth infer`` was asked to do (its options, parsed)."""

    input_path: Path
    out_dir: Path
    weights: Path | None = None
    preset: str | None = None
    method: str = "network"
    engine: str = "pytorch"
    """pytorch, or onnxruntime / torchscript to run an exported file (``sdgdepth export``) given as ``weights``."""
    batch_size: int = 1
    device: str = "auto"
    precision: str = "fp32"
    formats: tuple[str, ...] = ("png",)
    extras: frozenset[str] = frozenset()
    shard: Shard = Shard()
    overwrite: bool = False
    layout: str = "auto"
    splits: tuple[str, ...] = ()
    raw_root: Path | None = None
    io_threads: int = 2
    scale: float | None = 1.0
    """Resize the frames by this factor for the network; None: ``auto`` (:class:`~sdgdepth_cli.inference.plan.ScaleRequest`)."""
    max_width: int | None = None
    """... and run the network at most this many pixels wide."""
    memory_limit_mib: float | None = None
    strict: bool = False
    limit: int | None = None
    """Only the first N frames (manifest order; a dataset folder: prepare's id order)."""
    max_uncertainty_m: float | None = None
    """Mask the pixels whose depth's standard deviation exceeds this [m] (no value in every map)."""
    mask_unsupported: bool = False
    """Mask the pixels neither hints nor stereo support (no value in every map)."""


def infer_job(request: InferRequest, launch: LaunchContext, observer: Observer = SILENT) -> RunSummary:
    """Run ``request`` as process ``launch`` (of torchrun, or alone): its shard of the frames.

    Input problems found before the first frame raise :class:`~sdgdepth_cli.core.errors.InputError`;
    the summary counts the frames that failed, those prepare could not make included."""
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.runtime.devices import resolve_device

    device = resolve_device(request.device, launch.local_rank)
    shard = request.shard.of_process(launch)
    spec = OutputSpec(request.out_dir, request.formats, request.extras, max_uncertainty_m=request.max_uncertainty_m,
                      mask_unsupported=request.mask_unsupported)
    manifest = find_manifest(request.input_path)
    if manifest is not None:
        entries = read_manifest(manifest)[:request.limit]
        check_outputs(spec, entries)
    else:
        check_dataset(request.input_path, request.layout, request.splits, request.raw_root)
    model, made_with = _predictor(request, device)
    newer = newer_writer_warning(model, request.weights) if shard.index == 0 else None
    if newer:  # said before the first frame, and kept in the summary
        observer.say(f"warning: {newer}")
    if spec.needs_uncertainty:  # the maps change with its constants
        made_with["uncertainty_model"] = asdict(FITTED)
    if request.max_uncertainty_m is not None:  # and with the threshold: another one redoes the frames
        made_with["max_uncertainty_m"] = request.max_uncertainty_m
    if spec.needs_uncertainty or spec.mask_unsupported:  # both read which pixels are supported
        made_with["support"] = support_constants()
    if spec.mask_unsupported:
        made_with["mask_unsupported"] = True
    output_folder(request.out_dir)  # before any frame is run
    not_prepared: list[FrameFailure] = []
    if manifest is None:
        entries, not_prepared = _prepare(request, spec, shard, observer)
    summary = _run(request, model, made_with, entries, spec, shard, observer)
    summary.warnings[:0] = [newer] if newer else []
    summary.failures[:0] = not_prepared
    summary.failed += len(not_prepared)
    summary.frames += len(not_prepared)
    return summary


def _predictor(request: InferRequest, device: torch.device) -> tuple[Predictor, dict[str, Any]]:
    """The network with ``request``'s weights, or the classical method it names; and what its
    outputs depend on besides the inputs (the method, the weights' stamp)."""
    from sdgdepth_cli.io.provenance import stamp
    from sdgdepth_cli.methods.classical import BaselinePredictor
    from sdgdepth_cli.model import bundled_weights, load_model

    if request.method != "network":
        return BaselinePredictor(request.method), {"method": request.method}
    if request.engine != "pytorch":
        return _exported(request), {"method": request.method, "engine": request.engine, "weights": stamp(request.weights)}
    model = load_model(request.weights, preset=request.preset, device=device, inference_only=True)
    weights = request.weights if request.weights is not None else bundled_weights(model.preset)
    return model, {"method": request.method, "weights": stamp(weights)}


def newer_writer_warning(model: Predictor, weights: Path | None) -> str | None:
    """The line to warn with when ``model``'s checkpoint was written by a newer sdgdepth than this
    one (its config may hold what this version reads differently); None otherwise."""
    written_by = getattr(model, "written_by", None)
    if written_by is None or not newer_than_this(written_by):
        return None
    return (f"{weights or 'the bundled weights'}: written by {written_by}, newer than this sdgdepth {__version__}; "
            f"update sdgdepth if its results look wrong")


def _exported(request: InferRequest) -> Predictor:
    """The exported file ``request.weights`` for ``request.engine``; what the engine cannot do is
    refused in one line (another format, a GPU, a reduced precision)."""
    from sdgdepth_cli.methods.exported import ENGINE_FORMATS, SUFFIXES, ExportedModel

    fmt = ENGINE_FORMATS[request.engine]
    if request.weights is None or request.weights.suffix != SUFFIXES[fmt]:
        raise InputError(request.weights, f"--engine {request.engine} runs a {SUFFIXES[fmt]} file from "
                                          f"`sdgdepth export --format {fmt}`, given as --weights")
    if request.precision != "fp32" or request.device not in ("auto", "cpu"):
        raise InputError(request.weights, f"--engine {request.engine} runs on the CPU in fp32 (not --device "
                                          f"{request.device}, --precision {request.precision})")
    if request.preset is not None:
        raise InputError(request.weights, "an exported file records its preset: --preset does not apply")
    return ExportedModel(request.weights)


def _prepare(request: InferRequest, spec: OutputSpec, shard: Shard,
             observer: Observer) -> tuple[list[ManifestEntry], list[FrameFailure]]:
    """Prepare the dataset folder into ``out_dir/prepared``: its entries, and the frames it could
    not make (reported by the first shard only, so that each is said once)."""
    observer.stage("prepare")
    prepared = prepare_into(request.input_path, request.out_dir, request.layout, request.splits, request.raw_root,
                            observer, request.limit)
    check_outputs(spec, prepared.entries)
    not_prepared = prepared.skipped if shard.index == 0 else []
    for failure in not_prepared:
        observer.say(f"frame {failure.id} failed: {failure.reason}")
    for line in prepared.warnings if shard.index == 0 else []:
        observer.say(f"warning: {line}")
    return prepared.entries, not_prepared


def _run(request: InferRequest, model: Predictor, made_with: dict[str, Any], entries: list[ManifestEntry],
         spec: OutputSpec, shard: Shard, observer: Observer) -> RunSummary:
    """The network (or method) over this shard of ``entries``; names the first frames redone."""
    precision = request.precision
    if request.method != "network" and precision == AUTO:
        precision = "fp32"  # a classical method has no arithmetic to choose
    options = RunOptions(batch_size=request.batch_size, precision=precision, shard=shard, overwrite=request.overwrite,
                         made_with=made_with, io_threads=request.io_threads, scale=ScaleRequest(request.scale, request.max_width),
                         memory_limit_mib=request.memory_limit_mib, strict=request.strict)
    summary = run_inference(model, entries, spec, options, observer)
    for frame_id, reason in list(summary.redone.items())[:MAX_LISTED_REDONE]:
        observer.say(f"frame {frame_id} redone: {reason}")
    return summary
