"""A cheap deterministic stand-in for the network, to test the run's mechanics quickly.

It honours the predict contract (shapes, units, per-frame independence) but is no network:
tests of the real network's outputs through ``infer`` use the reference weights instead.
"""

from __future__ import annotations

import torch


class StandInModel:
    """``predict`` with the network's signature; records the batch sizes it was called with."""

    preset = "stand-in"

    def __init__(self) -> None:
        self.device = torch.device("cpu")
        self.batch_sizes: list[int] = []

    def predict(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor, precision: str = "fp32") -> dict[str, torch.Tensor]:
        assert left.shape == right.shape and left.shape[1] == 3 and hint_disparity.shape[1] == 1
        self.batch_sizes.append(left.shape[0])
        disparity = 2.0 + (left - right).abs().mean(1) / 8.0 + hint_disparity[:, 0]
        refined = disparity + 0.1
        return {
            "depth": focal_baseline[:, None, None] / refined,
            "refined_disparity": refined,
            "disparity": disparity,
            "disparity_s3": disparity,
            "disparity_s4": disparity,
            "hint": torch.where(hint_disparity[:, 0] > 0, hint_disparity[:, 0], disparity),
            "confidence": torch.sigmoid(disparity - 4.0),
        }
