"""KITTI depth-completion metrics as pure functions, with the official devkit's semantics.

Semantics follow ``evaluate_depth.cpp`` / ``io_depth.h`` of the KITTI depth devkit:

- Ground truth is valid where its value is > 0 (PNG value / 256 = metres).
- Prediction pixels without a value (0) are filled by
  :func:`~sdgdepth_cli.evaluation.hole_filling.fill_holes_like_devkit` before
  scoring, so every ground-truth pixel is scored.
- Each metric is computed per image over its valid ground-truth pixels; the benchmark figure
  is the plain mean over images (:func:`mean_over_frames`).

Inputs are depth maps in metres, float ``(H, W)``, 0 = no value. Returned units (the units of
the KITTI leaderboard, also used by ``sdgdepth score`` in tables, JSON and ``--fail-if``):

====================  ===========================================================  ==========
key                   definition (per image, over valid GT pixels, d = ln g - ln p)  unit
====================  ===========================================================  ==========
mae, rmse             mean |g - p|, sqrt(mean (g - p)^2)                            mm
imae, irmse           mean |1/g - 1/p|, sqrt(mean (1/g - 1/p)^2)                    1/km
log_mae, log_rmse     mean |d|, sqrt(mean d^2)                                      ln(m)
silog                 sqrt(mean d^2 - (mean d)^2)                                   ln(m)
abs_rel, sq_rel       mean |g - p| / g, mean (g - p)^2 / g^2                        ratio
delta1..3             fraction with max(p/g, g/p) < 1.25, 1.25^2, 1.25^3            fraction
epe                   mean |D_p - D_g|, D = focal x baseline / depth                px
d1                    % with |D_p - D_g| > 3 px and > 5 % of D_g (KITTI stereo D1)  %
====================  ===========================================================  ==========

The devkit's ``stats_depth.txt`` writes the first nine in metres and 1/m instead of mm and
1/km; :data:`METRICS` holds the factor (``devkit_scale``) and the devkit's own names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from sdgdepth_cli.evaluation.hole_filling import fill_holes_like_devkit

MM_PER_M = 1000.0
D1_ABS_PX = 3.0
D1_REL = 0.05

Protocol = Literal["devkit", "paper", "held"]
PROTOCOLS: tuple[Protocol, ...] = ("devkit", "paper", "held")
"""devkit: holes filled, every GT pixel scored; paper: the authors' pixel selection; held: the GT
pixels where the prediction holds a value, unfilled (a masked prediction scored as it is)."""
# The SDG-Depth authors' evaluation (their evaluate.py): depth cap, disparity range, default limits.
PAPER_DEPTH_CAP_M = 100.0
PAPER_MAX_DISPARITY_PX = 192.0
PAPER_MIN_DEPTH_M = 0.0
PAPER_MAX_DEPTH_M = 100.0


@dataclass(frozen=True)
class MetricInfo:
    """One metric: our key, how to show it, and how the devkit names and scales it."""

    key: str
    label: str
    unit: str
    devkit_name: str | None = None
    devkit_scale: float = 1.0  # our value x devkit_scale = the value in stats_depth.txt
    needs_calibration: bool = False


# Order of the devkit's stats_depth.txt first, then the extras.
METRICS: tuple[MetricInfo, ...] = (
    MetricInfo("mae", "MAE", "mm", "mae", 1 / MM_PER_M),
    MetricInfo("rmse", "RMSE", "mm", "rmse", 1 / MM_PER_M),
    MetricInfo("imae", "iMAE", "1/km", "inverse mae", 1 / MM_PER_M),
    MetricInfo("irmse", "iRMSE", "1/km", "inverse rmse", 1 / MM_PER_M),
    MetricInfo("log_mae", "log MAE", "ln m", "log mae"),
    MetricInfo("log_rmse", "log RMSE", "ln m", "log rmse"),
    MetricInfo("silog", "SILog", "ln m", "scale invariant log"),
    MetricInfo("abs_rel", "AbsRel", "ratio", "abs relative"),
    MetricInfo("sq_rel", "SqRel", "ratio", "squared relative"),
    MetricInfo("delta1", "δ<1.25", "fraction"),
    MetricInfo("delta2", "δ<1.25²", "fraction"),
    MetricInfo("delta3", "δ<1.25³", "fraction"),
    MetricInfo("epe", "EPE", "px", needs_calibration=True),
    MetricInfo("d1", "D1", "%", needs_calibration=True),
)
METRIC_KEYS: tuple[str, ...] = tuple(m.key for m in METRICS)
METRIC_BY_KEY: dict[str, MetricInfo] = {m.key: m for m in METRICS}
ALL_PIXELS = "all"


@dataclass(frozen=True)
class DepthRange:
    """A ground-truth depth interval ``[lo, hi)`` in metres, e.g. ``0-20``."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (0 <= self.lo < self.hi):
            raise ValueError(f"a depth range needs 0 <= lo < hi, got {self.lo}-{self.hi}")

    @property
    def name(self) -> str:
        return f"{self.lo:g}-{self.hi:g}"

    @classmethod
    def parse(cls, text: str) -> DepthRange:
        """``"0-20"`` -> ``DepthRange(0, 20)``; raises ValueError on anything else."""
        lo, sep, hi = text.strip().partition("-")
        if not sep:
            raise ValueError(f"expected LO-HI in metres, got {text!r}")
        return cls(float(lo), float(hi))


def pixel_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    focal_baseline: float | None = None,
    max_pred_disparity: float | None = None,
) -> dict[str, float]:
    """All metrics over paired 1-D arrays of positive depths (metres); units as in the module doc.

    EPE and D1 are NaN without ``focal_baseline`` (focal [px] x baseline [m]); everything is NaN
    for empty inputs. ``max_pred_disparity`` (px, with ``focal_baseline``) caps the predicted
    disparity used by the inverse and disparity metrics, as the authors' evaluation does.
    """
    p = np.asarray(pred, dtype=np.float64).ravel()
    g = np.asarray(gt, dtype=np.float64).ravel()
    if p.shape != g.shape:
        raise ValueError(f"pred and gt must pair up, got {p.shape} and {g.shape}")
    if p.size == 0:
        return {key: math.nan for key in METRIC_KEYS}
    if np.any(p <= 0) or np.any(g <= 0):
        raise ValueError("pixel_metrics needs positive depths (fill holes and mask GT first)")
    err = np.abs(g - p)
    inv_p = 1.0 / p
    if max_pred_disparity is not None and focal_baseline is not None:
        inv_p = np.minimum(inv_p, max_pred_disparity / focal_baseline)
    inv_err = np.abs(1.0 / g - inv_p)
    log_diff = np.log(g) - np.log(p)
    ratio = np.maximum(p / g, g / p)
    mean_sq_log = float(np.mean(log_diff**2))
    out = {
        "mae": float(np.mean(err)) * MM_PER_M,
        "rmse": math.sqrt(float(np.mean(err**2))) * MM_PER_M,
        "imae": float(np.mean(inv_err)) * MM_PER_M,
        "irmse": math.sqrt(float(np.mean(inv_err**2))) * MM_PER_M,
        "log_mae": float(np.mean(np.abs(log_diff))),
        "log_rmse": math.sqrt(mean_sq_log),
        # max(., 0): rounding can push the variance a hair below zero for a perfect fit
        "silog": math.sqrt(max(mean_sq_log - float(np.mean(log_diff)) ** 2, 0.0)),
        "abs_rel": float(np.mean(err / g)),
        "sq_rel": float(np.mean(err**2 / g**2)),
        "delta1": float(np.mean(ratio < 1.25)),
        "delta2": float(np.mean(ratio < 1.25**2)),
        "delta3": float(np.mean(ratio < 1.25**3)),
        "epe": math.nan,
        "d1": math.nan,
    }
    if focal_baseline is not None:
        disp_p, disp_g = focal_baseline * inv_p, focal_baseline / g
        disp_err = np.abs(disp_p - disp_g)
        out["epe"] = float(np.mean(disp_err))
        out["d1"] = float(np.mean((disp_err > D1_ABS_PX) & (disp_err > D1_REL * disp_g))) * 100.0
    return out


def gt_mask(gt: np.ndarray, min_depth: float | None = None, max_depth: float | None = None) -> np.ndarray:
    """Valid ground truth: value > 0 (and finite), optionally within ``[min_depth, max_depth]``."""
    gt = np.asarray(gt)
    mask = np.isfinite(gt) & (gt > 0)
    if min_depth is not None:
        mask &= gt >= min_depth
    if max_depth is not None:
        mask &= gt <= max_depth
    return mask


def paper_mask(
    pred: np.ndarray,
    gt: np.ndarray,
    focal_baseline: float,
    min_depth: float | None = None,
    max_depth: float | None = None,
) -> np.ndarray:
    """Pixels the SDG-Depth authors' evaluation scores (their ``evaluate.py``), strict bounds:

    GT valid with ``min_depth < g < max_depth`` (default 0-100 m), GT disparity
    ``focal_baseline / g`` below 192 px and above ``focal_baseline / 100`` (g < 100 m), and the
    prediction positive with disparity above ``focal_baseline / 100`` (p < 100 m).
    """
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    lo = PAPER_MIN_DEPTH_M if min_depth is None else min_depth
    hi = PAPER_MAX_DEPTH_M if max_depth is None else max_depth
    with np.errstate(divide="ignore"):
        gt_disp = np.where(gt > 0, focal_baseline / np.where(gt > 0, gt, 1), 0)
    return (
        np.isfinite(gt) & (gt > 0) & (gt > lo) & (gt < hi) & (gt < PAPER_DEPTH_CAP_M)
        & (gt_disp < PAPER_MAX_DISPARITY_PX)
        & np.isfinite(pred) & (pred > 0) & (pred < PAPER_DEPTH_CAP_M)
    )


def depth_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    *,
    min_depth: float | None = None,
    max_depth: float | None = None,
    focal_baseline: float | None = None,
    protocol: Protocol = "devkit",
) -> dict[str, float]:
    """Metrics of one ``(H, W)`` prediction against its ``(H, W)`` ground truth (metres, 0 = none).

    ``protocol="devkit"``: holes in ``pred`` are filled first and every valid GT pixel (within
    the optional limits, inclusive) is scored. ``"paper"``: no filling, pixels of
    :func:`paper_mask` only (needs ``focal_baseline``). Units as in the module docstring.

    >>> m = depth_metrics(np.array([[10.0, 20.0]]), np.array([[10.0, 22.0]]))
    >>> round(m["rmse"], 1), round(m["mae"], 1)  # millimetres
    (1414.2, 1000.0)
    """
    return frame_metrics(
        pred, gt, min_depth=min_depth, max_depth=max_depth, focal_baseline=focal_baseline, protocol=protocol
    ).metrics[ALL_PIXELS]


# Pooled squared error per ground-truth depth bin, for the "RMSE by depth" plot.
BIN_WIDTH_M = 5.0
NUM_BINS = 40  # 0-200 m; deeper pixels go into the last bin


@dataclass
class FrameScore:
    """Per-frame result: metrics per region (``"all"`` and range names), pixel counts, and the
    per-depth-bin sums (squared error in m^2, pixel count) that pool into an RMSE-by-depth curve."""

    metrics: dict[str, dict[str, float]]
    pixels: dict[str, int]
    density: float = 1.0
    """Share of the frame's pixels where the prediction holds a value (before any hole filling)."""
    filled: int = 0
    """Scored GT pixels without a prediction, which the devkit protocol filled (0 under the others)."""
    bin_sq_err: np.ndarray = field(default_factory=lambda: np.zeros(NUM_BINS))
    bin_count: np.ndarray = field(default_factory=lambda: np.zeros(NUM_BINS, dtype=np.int64))


def frame_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    *,
    ranges: Sequence[DepthRange] = (),
    min_depth: float | None = None,
    max_depth: float | None = None,
    focal_baseline: float | None = None,
    protocol: Protocol = "devkit",
) -> FrameScore:
    """Score one frame overall and per ground-truth depth range (see :func:`depth_metrics`).

    Raises ValueError when shapes differ, under the devkit and held protocols when ``pred`` has no
    value at all, and under the paper protocol without ``focal_baseline``.
    """
    pred = np.asarray(pred, dtype=np.float32)
    gt = np.asarray(gt, dtype=np.float32)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise ValueError(f"prediction shape {pred.shape} differs from ground truth shape {gt.shape}")
    max_pred_disparity = None
    held = pred > 0
    filled = 0
    if protocol in ("devkit", "held") and not held.any():
        raise ValueError("prediction has no valid pixel" + (", nothing to fill holes from" if protocol == "devkit" else ""))
    if protocol == "devkit":
        mask = gt_mask(gt, min_depth, max_depth)
        filled = int((mask & ~held).sum())
        pred = fill_holes_like_devkit(pred)
    elif protocol == "held":
        mask = gt_mask(gt, min_depth, max_depth) & held
    elif protocol == "paper":
        if focal_baseline is None:
            raise ValueError("the paper protocol needs calibration (focal x baseline), e.g. from a manifest")
        mask = paper_mask(pred, gt, focal_baseline, min_depth, max_depth)
        max_pred_disparity = PAPER_MAX_DISPARITY_PX
    else:
        raise ValueError(f"unknown protocol {protocol!r} (use {', '.join(PROTOCOLS)})")
    p, g = pred[mask], gt[mask]
    metrics = {ALL_PIXELS: pixel_metrics(p, g, focal_baseline, max_pred_disparity)}
    pixels = {ALL_PIXELS: int(p.size)}
    for depth_range in ranges:
        inside = (g >= depth_range.lo) & (g < depth_range.hi)
        metrics[depth_range.name] = pixel_metrics(p[inside], g[inside], focal_baseline, max_pred_disparity)
        pixels[depth_range.name] = int(inside.sum())
    bins = np.minimum((g / BIN_WIDTH_M).astype(np.int64), NUM_BINS - 1)
    sq_err = (p.astype(np.float64) - g) ** 2
    return FrameScore(
        metrics=metrics,
        pixels=pixels,
        density=float(held.mean()),
        filled=filled,
        bin_sq_err=np.bincount(bins, weights=sq_err, minlength=NUM_BINS),
        bin_count=np.bincount(bins, minlength=NUM_BINS),
    )


def mean_over_frames(per_frame: Iterable[dict[str, float]]) -> dict[str, float]:
    """The benchmark figure: each metric's plain mean over the frames where it is defined (not NaN).

    >>> mean_over_frames([{"rmse": 1.0}, {"rmse": 3.0}])["rmse"]
    2.0
    """
    rows = list(per_frame)
    out: dict[str, float] = {}
    for key in METRIC_KEYS:
        values = np.array([row.get(key, math.nan) for row in rows], dtype=np.float64)
        values = values[~np.isnan(values)]
        out[key] = float(values.mean()) if values.size else math.nan
    return out


@dataclass
class ScoreResult:
    """Per-frame scores and their means per region (``"all"`` plus each range name)."""

    per_frame: list[FrameScore]
    mean: dict[str, dict[str, float]]
    rmse_by_depth: list[tuple[float, float, float, int]]  # (lo m, hi m, RMSE mm, pixels), non-empty bins


def summarise(frames: Sequence[FrameScore]) -> ScoreResult:
    """Means over frames per region and the pooled RMSE per depth bin."""
    regions = list(frames[0].metrics) if frames else [ALL_PIXELS]
    mean = {region: mean_over_frames(f.metrics[region] for f in frames) for region in regions}
    sq = np.sum([f.bin_sq_err for f in frames], axis=0) if frames else np.zeros(NUM_BINS)
    count = np.sum([f.bin_count for f in frames], axis=0) if frames else np.zeros(NUM_BINS, dtype=np.int64)
    curve = [
        (i * BIN_WIDTH_M, (i + 1) * BIN_WIDTH_M, math.sqrt(sq[i] / count[i]) * MM_PER_M, int(count[i]))
        for i in range(NUM_BINS)
        if count[i] > 0
    ]
    return ScoreResult(per_frame=list(frames), mean=mean, rmse_by_depth=curve)


def score_arrays(
    pairs: Iterable[tuple[np.ndarray, np.ndarray]],
    *,
    ranges: Sequence[DepthRange] = (),
    min_depth: float | None = None,
    max_depth: float | None = None,
    focal_baselines: Sequence[float | None] | float | None = None,
    protocol: Protocol = "devkit",
) -> ScoreResult:
    """Score ``(pred, gt)`` depth pairs (metres, 0 = none): per-frame metrics and their means.

    The entry point for scoring in-memory results, e.g.::

        result = score_arrays(zip(preds, gts), ranges=[DepthRange(0, 20), DepthRange(20, 100)])
        result.mean["all"]["rmse"]      # mm, the benchmark figure
        result.mean["0-20"]["irmse"]    # 1/km over GT pixels with 0 <= depth < 20 m

    ``focal_baselines``: one value for all frames or one per frame (enables EPE and D1).
    """
    frames: list[FrameScore] = []
    for index, (pred, gt) in enumerate(pairs):
        if isinstance(focal_baselines, Sequence):
            fb = focal_baselines[index]
        else:
            fb = focal_baselines
        frames.append(
            frame_metrics(
                pred, gt, ranges=ranges, min_depth=min_depth, max_depth=max_depth, focal_baseline=fb,
                protocol=protocol,
            )
        )
    return summarise(frames)
