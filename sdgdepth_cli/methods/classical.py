"""Reference methods the network must beat, on the same frames and metrics.

- :func:`lidar_nearest`: every pixel takes the depth of the nearest LiDAR hint (LiDAR only).
- :func:`lidar_linear`: linear interpolation over a Delaunay triangulation of the hints
  (LiDAR only); pixels outside the hints' convex hull take the nearest hint.
- :func:`lidar_morphological`: Ku et al.'s classical completion, "In Defense of Classical Image
  Processing: Fast Depth Completion on the CPU" (CRV 2018): dilations and closings of the
  inverted depth with OpenCV (LiDAR only).
- :func:`image_guided`: joint bilateral interpolation of the hints guided by the left image
  (:mod:`sdgdepth_cli.model.prior` with the ``guided`` preset's window, without its stereo check).
- :func:`stereo_guided`: the same, each hint also checked against the right image at its
  disparity: the ``guided`` preset's own prior, the network without its learned parts.
- :func:`sgbm_depth`: OpenCV's semi-global block matching on the stereo pair (no LiDAR but for
  its search range, which the hints set), holes filled from the background along each row.

All take and return depth maps in metres, float32 ``(H, W)``, 0 = no value.
:class:`BaselinePredictor` runs any of them behind the network's ``predict`` interface, which is
how ``sdgdepth infer --method`` writes their depth maps like the network's. OpenCV provides
the distance transform, the triangulation (``cv2.Subdiv2D``) and SGBM, so these need nothing
beyond the project's dependencies; only the per-pixel barycentric interpolation is numpy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from sdgdepth_cli.evaluation.hole_filling import fill_holes_like_devkit
from sdgdepth_cli.model.config import GUIDED
from sdgdepth_cli.model.prior import PriorConfig, joint_bilateral_prior

_CHUNK_PIXELS = 1 << 20  # bounding-box pixels tested at once by lidar_linear
WIDE_PRIOR = PriorConfig(radius=9, spatial_sigma=4.0, colour_sigma=12.0)
"""A wider joint bilateral window (sigma 4 px, radius 9, colour sigma 12): smoother, and on
synthetic frames a quarter to a half worse in MAE than the default; kept for comparison."""
STEREO_CHECKED_PRIOR = GUIDED.prior
"""The ``guided`` preset's prior: the default window with the stereo check."""


def lidar_nearest(hint_depth: np.ndarray) -> np.ndarray:
    """Dense depth (H, W) float32: each pixel gets the value of the nearest (Euclidean) hint.

    Uses OpenCV's exact distance transform with per-pixel labels: every hint pixel is its own
    label, and each pixel learns the label of the nearest one.
    """
    hints = np.asarray(hint_depth, np.float32)
    valid = hints > 0
    if not valid.any():
        raise ValueError("no LiDAR hint to interpolate from")
    _, labels = cv2.distanceTransformWithLabels(
        (~valid).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL
    )
    value_of_label = np.zeros(labels.max() + 1, np.float32)
    value_of_label[labels[valid]] = hints[valid]
    return value_of_label[labels]


def lidar_linear(hint_depth: np.ndarray) -> np.ndarray:
    """Dense depth (H, W) float32 by linear interpolation inside Delaunay triangles of the hints.

    Each pixel inside a triangle gets the barycentric blend of its three corner depths; pixels
    outside every triangle (beyond the convex hull of the hints) get the nearest hint. Hints that
    span no triangle (fewer than three, or all on one line, as on every frame 1 px high or wide)
    have a hull without area, so the whole frame is outside it and takes the nearest hint: the
    same rule, rather than failing a frame for where its scan lines happened to fall.
    """
    hints = np.asarray(hint_depth, np.float32)
    height, width = hints.shape
    out = lidar_nearest(hints)
    rows, cols = np.nonzero(hints > 0)
    # A bounding rectangle far larger than the image pushes Subdiv2D's virtual outer vertices
    # away, so that the hull edges of the hints are Delaunay edges (no gaps along the border).
    span = 50 * max(width, height)
    subdiv = cv2.Subdiv2D((-span, -span, 2 * span + width, 2 * span + height))
    subdiv.insert(np.stack([cols, rows], axis=1).astype(np.float32))
    tri = np.asarray(subdiv.getTriangleList(), np.float32).reshape(-1, 3, 2)  # () when no triangle
    inside = np.all((tri[..., 0] >= 0) & (tri[..., 0] < width) & (tri[..., 1] >= 0) & (tri[..., 1] < height),
                    axis=1)
    tri = tri[inside]  # drops triangles touching Subdiv2D's virtual outer vertices
    if tri.shape[0] == 0:
        return out
    corners = tri.astype(np.int64)
    values = hints[corners[..., 1], corners[..., 0]]  # (T, 3) corner depths
    # Exact rasterisation, vectorised: every pixel of every triangle's bounding box is tested
    # with barycentric weights, in chunks of triangles to bound memory. (OpenCV's fillConvexPoly
    # claims edge pixels outside thin triangles, which LiDAR scan lines produce in numbers.)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    box_w, box_h = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    area = box_w * box_h
    ends = np.cumsum(area)
    start = 0
    while start < len(corners):
        stop = int(np.searchsorted(ends, ends[start] - area[start] + _CHUNK_PIXELS, side="right"))
        stop = max(stop, start + 1)
        t = np.repeat(np.arange(start, stop), area[start:stop])
        first = np.repeat(ends[start:stop] - area[start:stop], area[start:stop])
        local = np.arange(first.size) + first[0] - first
        px = lo[t, 0] + local % box_w[t]
        py = lo[t, 1] + local // box_w[t]
        weights = _barycentric(corners, t, px, py)
        inside = weights.min(axis=1) >= -1e-9
        blended = np.sum(weights[inside] * values[t[inside]], axis=1)
        out[py[inside], px[inside]] = blended.astype(np.float32)
        start = stop
    return out


def _barycentric(corners: np.ndarray, t: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Barycentric weights (n, 3) of pixels (px, py) (n,) in triangles ``corners[t]`` (T, 3, 2);
    degenerate (collinear) triangles give -1 weights (inside none)."""
    a, b, c = (corners[t, k].astype(np.float64) for k in range(3))
    den = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    ok = np.abs(den) > 1e-9
    den = np.where(ok, den, 1.0)
    wa = ((b[:, 1] - c[:, 1]) * (px - c[:, 0]) + (c[:, 0] - b[:, 0]) * (py - c[:, 1])) / den
    wb = ((c[:, 1] - a[:, 1]) * (px - c[:, 0]) + (a[:, 0] - c[:, 0]) * (py - c[:, 1])) / den
    weights = np.stack([wa, wb, 1.0 - wa - wb], axis=1)
    weights[~ok] = -1.0
    return weights


_MORPH_MAX_DEPTH = 100.0  # m; inversion pivot, so that dilation (a max) keeps the nearest surface
_DIAMOND_5 = np.array([[0, 0, 1, 0, 0], [0, 1, 1, 1, 0], [1, 1, 1, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0]], np.uint8)


def lidar_morphological(hint_depth: np.ndarray) -> np.ndarray:
    """Dense depth (H, W) float32 by Ku et al.'s morphological completion ("IP-Basic", CRV 2018).

    On the inverted depth (100 m - d, so that a dilation keeps the nearest surface): 5x5 diamond
    dilation, 5x5 closing, 7x7 dilation of the still empty pixels, each column's topmost value
    extended up to the image's top, a 31x31 dilation of what is left, then a 5x5 median and a
    5x5 Gaussian blur of the filled pixels (the paper's default KITTI pipeline).
    """
    hints = np.asarray(hint_depth, np.float32)
    if not (hints > 0).any():
        raise ValueError("no LiDAR hint to interpolate from")
    depth = np.where(hints > 0.1, _MORPH_MAX_DEPTH - np.minimum(hints, _MORPH_MAX_DEPTH - 0.1), 0).astype(np.float32)
    depth = cv2.dilate(depth, _DIAMOND_5)
    depth = cv2.morphologyEx(depth, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    empty = depth < 0.1
    depth[empty] = cv2.dilate(depth, np.ones((7, 7), np.uint8))[empty]
    filled = depth > 0.1
    rows = np.where(filled.any(axis=0), filled.argmax(axis=0), depth.shape[0])  # first filled row per column
    above = np.arange(depth.shape[0])[:, None] < rows[None, :]
    top_values = depth[np.minimum(rows, depth.shape[0] - 1), np.arange(depth.shape[1])]
    depth = np.where(above & (rows < depth.shape[0])[None, :], top_values[None, :], depth)
    empty = depth < 0.1
    depth[empty] = cv2.dilate(depth, np.ones((31, 31), np.uint8))[empty]
    filled = depth > 0.1
    depth[filled] = cv2.medianBlur(depth, 5)[filled]
    filled = depth > 0.1
    depth[filled] = cv2.GaussianBlur(depth, (5, 5), 0)[filled]
    return np.where(depth > 0.1, _MORPH_MAX_DEPTH - depth, 0).astype(np.float32)


def image_guided(hint_depth: np.ndarray, left: np.ndarray, config: PriorConfig = PriorConfig()) -> np.ndarray:
    """Dense depth (H, W) float32 by joint bilateral interpolation of the hints, weighted by a
    spatial Gaussian times a CIELAB colour Gaussian of the uint8 RGB ``left`` image (by default
    the ``guided`` preset's window: sigma 2 px, radius 8, colour sigma 4; :data:`WIDE_PRIOR` is a
    wider one); pixels with no hint in reach are filled from coarser levels."""
    return _joint_bilateral_depth(hint_depth, left, config)


def stereo_guided(hint_depth: np.ndarray, left: np.ndarray, right: np.ndarray, focal_baseline: float,
                  config: PriorConfig = STEREO_CHECKED_PRIOR) -> np.ndarray:
    """:func:`image_guided` with each hint's weights also checked against the uint8 RGB ``right``
    image at the hint's disparity (``focal_baseline`` [px m] / depth): a hint counts where it
    explains what the right camera sees, so hints from a surface the pixel does not show (across
    a depth edge of one colour, or seen through a foreground edge) lose their weight."""
    return _joint_bilateral_depth(hint_depth, left, config, right, focal_baseline)


def _joint_bilateral_depth(hint_depth: np.ndarray, left: np.ndarray, config: PriorConfig,
                           right: np.ndarray | None = None, focal_baseline: float = 0.0) -> np.ndarray:
    """The depth average of :func:`~sdgdepth_cli.model.prior.joint_bilateral_prior`, numpy in and out;
    with ``right`` (and the rig's ``focal_baseline``) the stereo check of ``config`` reads it."""
    hints = np.asarray(hint_depth, np.float32)
    if not (hints > 0).any():
        raise ValueError("no LiDAR hint to interpolate from")
    as_batch = lambda x: torch.from_numpy(np.ascontiguousarray(x, np.float32))  # noqa: E731
    image = lambda rgb: as_batch(rgb).permute(2, 0, 1)[None]  # noqa: E731
    depth = as_batch(hints)[None, None]
    right_image = disparity = None
    if right is not None:  # the stereo check reads each hint's disparity
        right_image = image(right)
        disparity = torch.where(depth > 0, focal_baseline / depth.clamp(min=1e-6), torch.zeros_like(depth))
    with torch.no_grad():
        prior, _ = joint_bilateral_prior(depth, image(left), config, right_image, disparity)
    return prior[0, 0].numpy()


SGBM_RANGE_MARGIN = 0.25
"""The search range reaches this share beyond the hints' disparities on both sides."""
_SGBM_STEP = 16  # OpenCV's numDisparities must be a multiple of 16
SGBM_BLOCK_SIZE = 5
"""StereoSGBM's block (matched window) side, px."""


def sgbm_search_range(hint_depth: np.ndarray | None, focal_baseline: float, width: int) -> tuple[int, int]:
    """``(min_disparity, num_disparities)`` for StereoSGBM on a frame ``width`` px wide: the hints'
    disparities with :data:`SGBM_RANGE_MARGIN` on both sides, the count a multiple of 16; without
    hints from 0 to half the width (a point this near is seen by both cameras over half the
    image at most). Never past the image: StereoSGBM needs ``min + count < width``.

    >>> sgbm_search_range(np.array([[3740 * 0.16 / 211, 3740 * 0.16 / 43]]), 3740 * 0.16, 1282)  # Aloe
    (32, 240)
    >>> sgbm_search_range(None, 721.0 * 0.54, 1242)
    (0, 608)
    """
    ceiling = max(_SGBM_STEP, (width // 2) // _SGBM_STEP * _SGBM_STEP)
    hints = np.asarray(hint_depth if hint_depth is not None else [], np.float32)
    hints = hints[hints > 0]
    if hints.size == 0:
        return 0, ceiling
    disparities = np.float32(focal_baseline) / hints
    low = int(np.floor(float(disparities.min()) * (1 - SGBM_RANGE_MARGIN)))
    high = float(disparities.max()) * (1 + SGBM_RANGE_MARGIN)
    count = int(np.ceil(max(high - low, 1.0) / _SGBM_STEP)) * _SGBM_STEP
    count = min(count, ceiling)
    return max(0, min(low, width - count - 1)), count


def sgbm_min_size(block_size: int = SGBM_BLOCK_SIZE) -> tuple[int, int]:
    """Smallest frame ``(height, width)`` px that :func:`sgbm_depth` matches on: two blocks high,
    as :func:`sgbm_disparity` needs, and wide enough for :func:`sgbm_search_range`'s smallest
    search, 16 disparities (OpenCV's step), to lie within half the width.

    >>> sgbm_min_size()
    (10, 32)
    """
    return 2 * block_size, max(2 * block_size, 2 * _SGBM_STEP)


def sgbm_disparity(left: np.ndarray, right: np.ndarray, min_disparity: int, num_disparities: int,
                   block_size: int = SGBM_BLOCK_SIZE) -> np.ndarray:
    """OpenCV StereoSGBM disparity [px] ``(H, W)`` float32 of uint8 RGB images searched over
    ``[min_disparity, min_disparity + num_disparities)``; 0 where it finds no valid match
    (occlusions, the left border, failed uniqueness, speckle or left-right checks), everywhere on
    images too small to match (narrower than the search range or than two blocks).

    Parameters are OpenCV's commonly used KITTI settings: 3-way SGBM, P1 = 8*3*b^2,
    P2 = 32*3*b^2, uniqueness 10 %, speckle filter 100 px / 2 px, left-right check 1 px.
    """
    height, width = left.shape[:2]
    if width <= min_disparity + num_disparities or min(height, width) < 2 * block_size:
        return np.zeros((height, width), np.float32)
    matcher = cv2.StereoSGBM_create(
        minDisparity=min_disparity, numDisparities=num_disparities, blockSize=block_size,
        P1=8 * 3 * block_size**2, P2=32 * 3 * block_size**2, disp12MaxDiff=1,
        uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    raw = matcher.compute(cv2.cvtColor(left, cv2.COLOR_RGB2BGR), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    # Invalid pixels hold (min_disparity - 1) * 16; valid ones at least min_disparity * 16.
    disparity = raw.astype(np.float32) / 16.0
    return np.where((raw >= min_disparity * 16) & (disparity > 0), disparity, 0).astype(np.float32)


def sgbm_depth(left: np.ndarray, right: np.ndarray, focal_baseline: float, hint_depth: np.ndarray | None = None,
               block_size: int = SGBM_BLOCK_SIZE, fill: bool = True) -> np.ndarray:
    """Depth (H, W) float32 from OpenCV StereoSGBM on uint8 RGB images (stereo only: the hints
    set nothing but the search range, :func:`sgbm_search_range`). With ``fill`` it is dense like
    the other baselines: each hole takes the smaller disparity (the farther surface: SGBM's holes
    are mostly occlusions, which the background causes) of its nearest valid neighbours along the
    row, the devkit's hole filling applied to disparities; else 0 where SGBM finds no valid match.
    Raises ValueError with ``fill`` where SGBM matches no pixel at all (nothing to fill from, as
    the other baselines without a hint), rather than return a map without a value."""
    low, count = sgbm_search_range(hint_depth, focal_baseline, left.shape[1])
    disparity = sgbm_disparity(left, right, low, count, block_size)
    if fill:
        if not disparity.any():
            raise ValueError("SGBM matched no pixel (a textureless pair, or one too narrow for the hinted "
                             "disparities): no depth to fill the frame from")
        disparity = fill_holes_like_devkit(disparity)
    valid = disparity > 0
    depth = np.zeros(disparity.shape, np.float32)
    depth[valid] = np.float32(focal_baseline) / disparity[valid]
    return depth


DepthMethod = Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]
"""``(hint_depth (H, W) m, left, right (H, W, 3) uint8 RGB, focal_baseline px m) -> depth (H, W) m``."""


@dataclass(frozen=True)
class Method:
    """A classical method as ``infer --method`` runs it (a :data:`DepthMethod`): its function,
    and the smallest frame ``min_size`` (height, width) px its maths works on, ``why`` that size."""

    depth: DepthMethod
    min_size: tuple[int, int]
    why: str

    def __call__(self, hint_depth: np.ndarray, left: np.ndarray, right: np.ndarray,
                 focal_baseline: float) -> np.ndarray:
        return self.depth(hint_depth, left, right, focal_baseline)

    def check_size(self, height: int, width: int) -> None:
        """Raise ValueError, in one line, for a frame smaller than ``min_size`` in either side."""
        min_height, min_width = self.min_size
        if height < min_height or width < min_width:
            raise ValueError(f"frame is {height}x{width} px (HxW), below the {min_height}x{min_width} minimum: "
                             f"{self.why}")


_ANY_SIZE = (1, 1)
_PUSH_PULL = "its hole filling (push-pull) averages 2x2 blocks; without them pixels no hint reaches stay empty"

METHODS: dict[str, Method] = {
    "lidar-nearest": Method(lambda hints, left, right, fb: lidar_nearest(hints), _ANY_SIZE,
                            "any frame: each pixel copies the nearest hint"),
    "lidar-linear": Method(lambda hints, left, right, fb: lidar_linear(hints), _ANY_SIZE,
                           "any frame: where the hints span no triangle (as on 1 px high or wide frames) "
                           "the nearest hint fills"),
    "lidar-morphological": Method(lambda hints, left, right, fb: lidar_morphological(hints), _ANY_SIZE,
                                  "any frame: OpenCV extends its kernels past the borders"),
    "image-guided": Method(lambda hints, left, right, fb: image_guided(hints, left), (2, 2), _PUSH_PULL),
    "stereo-guided": Method(stereo_guided, (2, 2), _PUSH_PULL),
    "sgbm": Method(lambda hints, left, right, fb: sgbm_depth(left, right, fb, hints), sgbm_min_size(),
                   f"SGBM needs two {SGBM_BLOCK_SIZE} px blocks in height, and its smallest search "
                   f"({_SGBM_STEP} disparities) within half the width"),
}
"""The classical methods by the name ``infer --method`` takes; :class:`BaselinePredictor` refuses
frames below a method's ``min_size``."""


class BaselinePredictor:
    """A classical method with the network's ``predict`` signature (the runner's ``Predictor``).

    Returns ``depth`` [m], ``refined_disparity`` (focal_baseline / depth, px), ``hint`` (the input
    disparity hints) and ``confidence`` (1 where the method gave a depth), each ``(B, H, W)``.
    Raises ValueError (which the run records as the batch's frames failing, ``<method> failed:
    ...``) for frames below the method's ``min_size`` and where the method has nothing to work from.
    """

    device = torch.device("cpu")

    def __init__(self, name: str) -> None:
        if name not in METHODS:
            raise ValueError(f"unknown method {name!r} (known: {', '.join(METHODS)})")
        self.preset = self.method = name
        self._method = METHODS[name]

    def predict(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor | float, precision: str = "fp32") -> dict[str, torch.Tensor]:
        self._method.check_size(*left.shape[-2:])
        fb = torch.as_tensor(focal_baseline, dtype=torch.float32).expand(left.shape[0])
        depths = []
        for i in range(left.shape[0]):
            disparity = hint_disparity[i, 0].float().cpu().numpy()
            hints = np.where(disparity > 0, float(fb[i]) / np.maximum(disparity, 1e-6), 0).astype(np.float32)
            image = lambda x: x[i].permute(1, 2, 0).clamp(0, 255).round().to(torch.uint8).cpu().numpy()  # noqa: E731
            depths.append(torch.from_numpy(self._method(hints, image(left), image(right), float(fb[i]))))
        depth = torch.stack(depths)
        disparity = torch.where(depth > 0, fb.view(-1, 1, 1) / depth.clamp(min=1e-6), torch.zeros_like(depth))
        return {"depth": depth, "refined_disparity": disparity, "hint": hint_disparity[:, 0].float().cpu(),
                "confidence": (depth > 0).float()}
