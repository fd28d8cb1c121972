"""The synthetic held-out sets, scored: the network and the classical methods over a prepared
manifest, overall and per depth range, with the manifest's hints or uniform ones drawn from the
ground truth."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import torch

from sdgdepth_cli.evaluation.metrics import DepthRange, score_arrays
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import METHODS, WIDE_PRIOR, DepthMethod, image_guided
from sdgdepth_cli.model import DepthModel
from sdgdepth_cli.training.augment import Frame
from sdgdepth_cli.training.sensor import SensorConfig, sensor_nuisances

RANGES = (DepthRange(0, 20), DepthRange(20, 100))


KEYS = ("rmse", "mae", "irmse", "imae")


def baseline_methods() -> dict[str, DepthMethod]:
    """Every classical method of ``infer --method`` under the report's names (``lidar_nearest``, ...),
    and image-guided interpolation with the wide window besides."""
    methods = {name.replace("-", "_"): method for name, method in METHODS.items()}
    methods["image_guided_wide"] = lambda hints, left, right, fb: image_guided(hints, left, WIDE_PRIOR)
    return methods


def uniform_hint_depth(gt_depth: np.ndarray, density: float, seed: int) -> np.ndarray:
    """Depth hints at ``density`` of the pixels, drawn uniformly among the valid ground truth."""
    rng = np.random.default_rng([seed, 1000])
    valid = np.flatnonzero(gt_depth > 0)
    chosen = rng.choice(valid, size=min(valid.size, int(gt_depth.size * density)), replace=False)
    hints = np.zeros(gt_depth.size, np.float32)
    hints[chosen] = gt_depth.reshape(-1)[chosen]
    return hints.reshape(gt_depth.shape)


def through_the_camera(left: np.ndarray, right: np.ndarray, seed: int, index: int) -> tuple[np.ndarray, np.ndarray]:
    """The two views of frame ``index`` through training's simulated sensor (``training.sensor``:
    exposure, gamma, white balance and view differences, vignetting, blur, noise, JPEG, vertical
    mis-rectification), drawn from ``seed``; the hints are not touched."""
    empty = np.zeros(left.shape[:2], np.float32)
    frame = sensor_nuisances(Frame(left, right, empty, empty), np.random.default_rng([seed, index]),
                             SensorConfig(uniform_hint_prob=0.0))
    return frame.left, frame.right


def held_out_frames(manifest: str, hints: str = "prepared", hint_density: float = 0.05,
                    max_depth: float | None = None, nuisance_seed: int | None = None) -> Iterator[tuple]:
    """Per frame ``(entry, left, right, gt_depth, hint_depth, hint_disparity)``, the ground truth
    beyond ``max_depth`` [m] removed and, with ``hints="uniform"``, hints drawn from it; with
    ``nuisance_seed``, the views :func:`through_the_camera`."""
    for index, entry in enumerate(read_manifest(manifest)):
        left, right = read_rgb(entry.left), read_rgb(entry.right)
        if nuisance_seed is not None:
            left, right = through_the_camera(left, right, nuisance_seed, index)
        gt = read_map(entry.gt_depth, "depth")
        if max_depth is not None:
            gt = np.where(gt <= max_depth, gt, 0).astype(np.float32)
        if hints == "uniform":
            hint_depth = uniform_hint_depth(gt, hint_density, index)
            hint_disp = np.where(hint_depth > 0, entry.focal_baseline / np.maximum(hint_depth, 1e-6), 0).astype(np.float32)
        else:
            hint_depth, hint_disp = read_map(entry.hint_depth, "depth"), read_map(entry.hint_disparity, "disparity")
        yield entry, left, right, gt, hint_depth, hint_disp


def evaluate(model: DepthModel, manifest: str, baselines: bool = True, hints: str = "prepared",
             hint_density: float = 0.05, max_depth: float | None = None, nuisance_seed: int | None = None) -> dict:
    """Mean RMSE/MAE [mm], iRMSE/iMAE [1/km] per method, overall and per range; with
    ``max_depth`` [m], ground truth beyond it is not scored (nor sampled as a hint)."""
    methods = baseline_methods() if baselines else {}
    preds: dict[str, list] = {name: [] for name in ("model", *methods)}
    gts, seconds = [], 0.0
    for entry, left, right, gt, hint_depth, hint_disp in held_out_frames(manifest, hints, hint_density, max_depth, nuisance_seed):
        as_tensor = lambda x: torch.from_numpy(x).permute(2, 0, 1)[None].float()  # noqa: E731
        start = time.perf_counter()
        out = model.predict(as_tensor(left), as_tensor(right), torch.from_numpy(hint_disp)[None, None], entry.focal_baseline)
        seconds += time.perf_counter() - start
        preds["model"].append(out["depth"][0].numpy())
        for name, method in methods.items():
            preds[name].append(method(hint_depth, left, right, entry.focal_baseline))
        gts.append(gt)
    report = {"frames": len(gts), "model_seconds_per_frame": round(seconds / max(len(gts), 1), 3), "methods": {}}
    for name, maps in preds.items():
        result = score_arrays(zip(maps, gts), ranges=RANGES)
        report["methods"][name] = {region: {k: round(result.mean[region][k], 1) for k in KEYS} for region in result.mean}
    return report
