"""Reading and writing weights: the authors' published checkpoints, bare state dicts, and ours.

Our module tree names things after the architecture (``propagation``, ``coarse_stems``, ...); the
published checkpoints use the research code's names (``expand_net``, ``dres0``, ...). The table
built by :func:`authors_key_table` maps one to the other by key prefix, both ways. A few published
modules never take part in the published forward pass; their weights are dropped on loading
(:data:`UNUSED_AUTHORS_PREFIXES`) and restored as zeros when writing the authors' format.

Our format: ``{"format": "sdgdepth", "version": 2, "preset": name, "config": config, "model":
state_dict, ...}``: ``config`` is the network's full :class:`ModelConfig` as plain data, so that a
checkpoint keeps its meaning when a preset is edited; ``preset`` is the name it was made from, a
label. Version 1 files have no ``config``: their network is the named preset's with the components
their ``ablation`` entry (``{switch: False}``) switches off.
"""

from __future__ import annotations

import io
import pickle
import re
import warnings
import zipfile
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import nn

from sdgdepth_cli.core.errors import InputError, library_reason
from sdgdepth_cli.core.version import WRITER_PREFIX, __version__
from sdgdepth_cli.io.atomic import write_bytes_atomic
from sdgdepth_cli.io.files import check_regular_file
from sdgdepth_cli.model.config import (
    PAPER_PRESET,
    PRESETS,
    ModelConfig,
    config_from_dict,
    config_to_dict,
    get_preset,
    switched_off,
)

FORMAT_NAME = "sdgdepth"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, FORMAT_VERSION)

UNUSED_AUTHORS_PREFIXES = (
    "sparse_convolution.",
    "combine1.combine3.",
    "combine1.redir3.",
    "disp_to_depth_net.refine_net.bn_relu_depth.",
)


def _pyramid_rules() -> list[tuple[str, str]]:
    rules = [("firstconv.", "stem."), ("pyramid_pooling.", "pooling.")]
    rules += [(f"layer{k}.", f"encoder.{k - 2}.") for k in range(2, 7)]
    rules += [(f"pyramid_pooling.path_module_list.{i}.cbr_unit.", f"pooling.branches.{i}.") for i in range(4)]
    rules += [(f"upconv{k}.", f"decoder_up.{6 - k}.") for k in range(6, 2, -1)]
    rules += [(f"iconv{k}.", f"decoder_merge.{5 - k}.") for k in range(5, 1, -1)]
    rules += [(f"gw{k}.", f"gwc_heads.{k - 2}.") for k in range(2, 7)]
    rules += [(f"concat{k}.", f"concat_heads.{k - 2}.") for k in range(2, 7)]
    return rules


def _context_rules() -> list[tuple[str, str]]:
    rules = [("conv_start_img.", "image_stem."), ("conv_x.", "guide_conv."), ("bn_relu.", "guide_norm."),
             ("conv0a.", "full_skip."), ("conv_start.", "down_stem."), ("conv_out1.", "out_conv."),
             ("conv_out2.", "out_merge.")]
    rules += [(f"conv{k}a.", f"encoder_a.{k - 1}.") for k in range(1, 5)]
    rules += [(f"deconv{k}a.", f"decoder_a.{4 - k}.") for k in range(4, 0, -1)]
    rules += [(f"conv{k}b.", f"encoder_b.{k - 1}.") for k in range(1, 5)]
    rules += [(f"deconv{k}b.", f"decoder_b.{4 - k}.") for k in range(4, -1, -1)]
    return rules


@lru_cache(maxsize=1)
def authors_key_table() -> tuple[tuple[str, str], ...]:
    """``(authors_prefix, our_prefix)`` pairs; a key is renamed by its longest matching prefix."""
    nested = {
        "feature_extraction.": ("image_features.", _pyramid_rules()),
        "sparse_feature_extraction.": ("hint_features.", _pyramid_rules()),
        "expand_net.net.": ("propagation.context.", _context_rules()),
        "disp_to_depth_net.refine_net.": ("conversion.context.", _context_rules()),
    }
    table = [(theirs, ours) for theirs, (ours, _) in nested.items()]
    for theirs_top, (ours_top, rules) in nested.items():
        table += [(theirs_top + a, ours_top + b) for a, b in rules]
    ddc = "disp_to_depth_net.refine_net."
    table += [(ddc + "conv_disp.", "conversion.disparity_conv."), (ddc + "conv_depth.", "conversion.depth_conv."),
              (ddc + "bn_relu_disp.0.", "conversion.encoding_norm.0."),
              (ddc + "conv_disp_out.", "conversion.disparity_head."), (ddc + "conv_depth_out.", "conversion.depth_head."),
              ("expand_net.conv_offset.", "propagation.offset_head.")]
    for i, suffix in enumerate(("", "_5", "_6")):
        table += [(f"dres0{suffix}.", f"coarse_stems.{i}.enter."), (f"dres1{suffix}.", f"coarse_stems.{i}.refine.")]
    table += [("combine1.", "coarse_fusion."), ("dres3.", "coarse_hourglass."), ("classif2.", "coarse_head."),
              ("classif0.", "coarse_aux_heads.0."), ("classif1.", "coarse_aux_heads.1.")]
    for s in ("s3", "s2"):
        stage = f"refine_{s}."
        table += [(f"confidence0_{s}.", stage + "stem.enter."), (f"confidence1_{s}.", stage + "stem.refine."),
                  (f"confidence2_{s}.", stage + "hourglasses.0."), (f"confidence3_{s}.", stage + "hourglasses.1."),
                  (f"confidence_classif1_{s}.", stage + "head."), (f"confidence_classif0_{s}.", stage + "aux_heads.0."),
                  (f"confidence_classifmid_{s}.", stage + "aux_heads.1."),
                  (f"gamma_{s}", stage + "range_gamma"), (f"beta_{s}", stage + "range_beta")]
    return tuple(table)


def _rename(key: str, table: list[tuple[str, str]]) -> str | None:
    best = max((pair for pair in table if key.startswith(pair[0])), key=lambda p: len(p[0]), default=None)
    return None if best is None else best[1] + key[len(best[0]):]


def is_authors_state_dict(state: Mapping[str, Any]) -> bool:
    """True when the keys use the published research code's module names."""
    return any(k.startswith(("feature_extraction.", "expand_net.", "dres0.")) for k in state)


def from_authors_state_dict(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Rename a published state dict to our key names; drops the modules the forward never uses.

    Keys that no rule covers are kept unchanged, so that loading reports them as unexpected.
    """
    table = list(authors_key_table())
    out = {}
    for key, value in state.items():
        if key.startswith(UNUSED_AUTHORS_PREFIXES):
            continue
        out[_rename(key, table) or key] = value
    return out


def to_authors_state_dict(state: Mapping[str, torch.Tensor],
                          unused_shapes: Mapping[str, tuple[int, ...]] | None = None) -> dict[str, torch.Tensor]:
    """Our key names back to the published ones. ``unused_shapes`` (key -> shape) re-creates the
    published-but-unused tensors as zeros so that the research code loads the file strictly."""
    table = [(ours, theirs) for theirs, ours in authors_key_table()]
    out = {(_rename(key, table) or key): value for key, value in state.items()}
    for key, shape in (unused_shapes or {}).items():
        out[key] = torch.zeros(shape, dtype=torch.int64 if key.endswith("num_batches_tracked") else torch.float32)
    return out


def _strip_module_prefix(state: Mapping[str, Any]) -> dict[str, Any]:
    if state and all(k.startswith("module.") for k in state):
        return {k[len("module."):]: v for k, v in state.items()}
    return dict(state)


class Checkpoint(NamedTuple):
    """What a checkpoint holds for building a network."""

    state: dict[str, torch.Tensor]
    """Our state dict (the authors' key names already mapped)."""
    preset: str | None
    """The preset name it records (a label), None when it records none."""
    config: ModelConfig | None
    """The network's config it records, None when it records none (the authors' files, bare state
    dicts, version 1 files of a preset this version does not know)."""
    written_by: str | None = None
    """The sdgdepth that wrote it (``"sdgdepth 0.1.0"``), None when it records none."""


def recorded_config(obj: Mapping[str, Any], source: str) -> ModelConfig | None:
    """The config an object of our format records (see the module docstring); :class:`InputError`
    for an unusable one."""
    try:
        if obj.get("version") == 1:
            name = obj.get("preset")
            off = [switch for switch, on in (obj.get("ablation") or {}).items() if not on]
            return switched_off(PRESETS[name], off) if name in PRESETS else None
        return config_from_dict(obj["config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(source, f"checkpoint config is not usable ({exc})") from None


PRESET_LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
"""What a recorded preset label may be: it is printed and written into records as it is."""


def recorded_preset(obj: Mapping[str, Any], source: str) -> str | None:
    """The preset label an object of our format records, checked to be a short plain name;
    :class:`InputError` for anything else (it would be printed unchecked)."""
    label = obj.get("preset")
    if label is None or (isinstance(label, str) and PRESET_LABEL.fullmatch(label)):
        return label
    shown = repr(label)
    shown = shown if len(shown) <= 40 else shown[:37] + "..."
    raise InputError(source, f"checkpoint records an unusable preset label {shown} "
                             "(expected a short name of letters, digits, '_', '.', '+', '-')")


def parse_checkpoint(obj: Any, source: str) -> Checkpoint:
    """Our state dict, recorded preset and config from any supported checkpoint object."""
    preset = config = written_by = None
    if isinstance(obj, Mapping) and obj.get("format") == FORMAT_NAME:
        if obj.get("version") not in READABLE_VERSIONS:
            raise InputError(source, f"unsupported sdgdepth checkpoint version {obj.get('version')!r}")
        state, preset, config = obj.get("model"), recorded_preset(obj, source), recorded_config(obj, source)
        written_by = obj.get("written_by") if isinstance(obj.get("written_by"), str) else None
    elif isinstance(obj, Mapping) and isinstance(obj.get("model"), Mapping):
        state = obj["model"]  # the authors' {'model': ..., 'optimizer': ..., 'step': ...}
    elif isinstance(obj, Mapping) and isinstance(obj.get("state_dict"), Mapping):
        state = obj["state_dict"]
    else:
        state = obj
    if not isinstance(state, Mapping) or not state or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise InputError(source, "not a model checkpoint (no state dict of tensors found)")
    state = _strip_module_prefix(state)
    if is_authors_state_dict(state):
        state = from_authors_state_dict(state)
    return Checkpoint(state, preset, config, written_by)


def network_config(checkpoint: Checkpoint, preset: str | None, source: str) -> tuple[str, ModelConfig]:
    """The preset name and config to build ``checkpoint``'s network with: the config it records,
    else that of ``preset``, of its recorded preset, or :data:`~sdgdepth_cli.model.config.PAPER_PRESET`. :class:`InputError` when
    ``preset`` contradicts the recorded one or names no preset."""
    if preset and checkpoint.preset and preset != checkpoint.preset:
        raise InputError(source, f"checkpoint was saved for preset {checkpoint.preset!r}, not {preset!r}")
    name = checkpoint.preset or preset or PAPER_PRESET
    if checkpoint.config is not None:
        return name, checkpoint.config
    try:
        return name, get_preset(name)
    except KeyError as exc:
        raise InputError(source, str(exc.args[0])) from None


def read_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint file safely (``weights_only=True``): our state dict, its preset and config."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "weights file not found")
    check_regular_file(path, "weights file")  # a FIFO would block, a folder is no checkpoint
    problem = _container_problem(path)
    if problem is not None:
        raise InputError(path, f"cannot load weights: {problem}")
    try:
        with warnings.catch_warnings():
            # A legacy pickle of protocol 3+ makes torch warn that its safe unpickler "might not
            # support" it; it either loads or is refused below, so the warning says nothing more.
            warnings.filterwarnings("ignore", "Detected pickle protocol", UserWarning)
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        # torch's message suggests weights_only=False, which would run code from the file: never.
        raise InputError(path, "cannot load weights (not a PyTorch checkpoint, or one holding "
                               "objects other than tensors, which are refused)") from None
    except Exception as exc:  # torch raises many types for damaged files, with messages about its own code
        reason = library_reason(exc).split(" (Could this error")[0]  # torch's guess at its own cause
        raise InputError(path, f"cannot load weights: a damaged or foreign checkpoint ({reason})") from None
    return parse_checkpoint(obj, str(path))


TORCH_ZIP_RECORDS = ("data.pkl", "version")
"""Records every archive ``torch.save`` writes holds (under one top folder)."""
ZIP_LOCAL_HEADER = b"PK\x03\x04"
PICKLE_PROTOCOL_2_PLUS = 0x80
"""The first byte of a pickle of protocol 2 or later, as files saved by ``torch.save`` before
its zip format (PyTorch 1.6) begin."""


def _container_problem(path: Path) -> str | None:
    """Why ``path`` cannot be a checkpoint at all (empty; neither the zip archive ``torch.save``
    writes nor a legacy pickle), or None. Checked first because ``torch.load`` reports such
    files as ``KeyError: 101`` or a bare ``EOFError``."""
    with open(path, "rb") as handle:
        start = handle.read(len(ZIP_LOCAL_HEADER))
    if not start:
        return "the file is empty"
    if zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as archive:
            records = {name.rpartition("/")[2] for name in archive.namelist()}
        missing = [record for record in TORCH_ZIP_RECORDS if record not in records]
        return f"a zip archive, but not one torch.save wrote (no {missing[0]} in it)" if missing else None
    if start == ZIP_LOCAL_HEADER:
        return "a zip archive cut short or damaged (its central directory is missing): copy the file again"
    if start[0] != PICKLE_PROTOCOL_2_PLUS:
        return "not a PyTorch checkpoint (neither the zip archive torch.save writes nor a pickle)"
    return None


def save_checkpoint(path: str | Path, state: Mapping[str, torch.Tensor], config: ModelConfig, preset: str,
                    extra: Mapping[str, Any] | None = None) -> None:
    """Write our format atomically: the weights, their full ``config``, the ``preset`` name it
    was made from and the package version that wrote it; ``extra`` (optimizer state, epoch, ...)
    is stored beside."""
    payload = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "written_by": WRITER_PREFIX + __version__,
               "preset": preset, "config": config_to_dict(config), "model": dict(state), **(extra or {})}
    buffer = io.BytesIO()  # torch.save reports a full disk as a RuntimeError: write the bytes ourselves
    torch.save(payload, buffer)
    write_bytes_atomic(path, buffer.getvalue())


def load_state(model: nn.Module, state: Mapping[str, torch.Tensor], source: str,
               allow_missing: bool = False) -> list[str]:
    """Load ``state`` strictly; a mismatch or a non-finite tensor is one :class:`InputError` line
    naming the first keys.

    ``allow_missing``: modules of ``model`` that ``state`` lacks keep their initial weights (to
    start a larger preset from a smaller one's training); returns those keys.
    """
    expected = model.state_dict()
    absent = [k for k in expected if k not in state]
    missing = [] if allow_missing else absent
    unexpected = [k for k in state if k not in expected]
    misshaped = [f"{k} {tuple(state[k].shape)} vs {tuple(v.shape)}" for k, v in expected.items()
                 if k in state and tuple(state[k].shape) != tuple(v.shape)]
    problems = []
    for label, keys in (("missing", missing), ("unexpected", unexpected), ("mis-shaped", misshaped)):
        if keys:
            more = f" (+{len(keys) - 3} more)" if len(keys) > 3 else ""
            problems.append(f"{len(keys)} {label}: {', '.join(keys[:3])}{more}")
    if problems:
        raise InputError(source, "weights do not fit this network: " + "; ".join(problems))
    check_finite(state, source)
    model.load_state_dict(state, strict=not allow_missing)
    return absent


def check_finite(state: Mapping[str, torch.Tensor], source: str) -> None:
    """:class:`InputError` naming the first tensor of ``state`` that holds NaN or infinity
    (such weights give NaN depth everywhere, or a training run that fails after an epoch)."""
    for key, value in state.items():
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise InputError(source, f"weights are not finite: tensor {key!r} holds {bad} NaN or infinite "
                                     f"value(s) of {value.numel()}")
