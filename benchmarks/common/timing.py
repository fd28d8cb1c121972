"""One frame and one network to time, and the options of a per-call timing script (shared by the
model, kernel, scaling and GPU benchmarks)."""

from __future__ import annotations

import argparse
from argparse import Namespace
from pathlib import Path

import torch

from sdgdepth_cli.model.predictor import DepthModel


def synthetic_frame(height: int, width: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, float]:
    """A seeded frame for ``predict``: a random left view, the right one shifted by 12 px, hints of
    12 px disparity at 5 % of the pixels, and focal x baseline 389."""
    g = torch.Generator().manual_seed(0)
    left = torch.rand(1, 3, height, width, generator=g) * 255
    right = torch.roll(left, -12, dims=3)
    hint = torch.where(torch.rand(1, 1, height, width, generator=g) < 0.05, torch.full((1, 1, height, width), 12.0),
                       torch.zeros(1))
    return left, right, hint, 389.0


def load_preset(preset: str, inference_only: bool) -> DepthModel:
    """The model of ``preset`` (``official``: the reference fixture's stand-in for the authors'
    weights; else the bundled ones) as ``infer`` loads it (``inference_only``) or with its
    batch-norm network kept."""
    from benchmarks.common.reference import authors_state_dict
    from sdgdepth_cli.model import load_model
    from sdgdepth_cli.runtime.heap import release_free_memory

    weights = authors_state_dict() if preset == "official" else None  # the fixture's stand-in, or the bundle
    model = load_model(weights, preset=preset, device="cpu", inference_only=inference_only)
    del weights  # what infer frees inside load_model, since it reads its weights from a file
    release_free_memory()
    return model


def per_call_options(description: str, argv: list[str] | None, results_default: Path | None = None) -> Namespace:
    """Options of the per-call benchmarks (one ``predict`` of a preset, then its calls timed one by
    one): ``--preset``, ``--threads`` (applied here), the frame's ``--height`` and ``--width``, ``--repeats``;
    with ``results_default``, also ``--results`` (the folder of the results file)."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="official", choices=("official", "lite", "guided"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--height", type=int, default=384)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--repeats", type=int, default=5)
    if results_default is not None:
        parser.add_argument("--results", type=Path, default=results_default, metavar="DIR",
                            help="folder of the results file (default: outside the checkout)")
    options = parser.parse_args(argv)
    torch.set_num_threads(options.threads)
    return options
