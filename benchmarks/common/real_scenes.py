"""What the real-scene benchmarks share: a scene's file name, the RMSE / MAE of a depth map against
dense ground truth, and the prior-or-other oracle."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.evaluation.metrics import depth_metrics


def scene_file_name(scene: str) -> str:
    """A scene id as one file name (``2014/Adirondack`` -> ``2014_Adirondack``): the name of its
    held-out checkpoint (``train_real``), manifest and network run here."""
    return scene.replace("/", "_")


def scores(depth: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """RMSE and MAE [mm] where ``truth`` > 0."""
    metrics = depth_metrics(depth, truth)
    return {"rmse": float(metrics["rmse"]), "mae": float(metrics["mae"])}


def oracle(prior: np.ndarray, other: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per pixel whichever of ``prior`` and ``other`` is nearer ``truth`` (the prior where no truth)."""
    return np.where((truth > 0) & (np.abs(other - truth) < np.abs(prior - truth)), other, prior)
