"""Do a frame's inputs agree with each other? Hints against stereo, the order of the views, rectification.

The commonest rig mistakes fail silently: LiDAR depth in millimetres (a 16-bit PNG in the ROS /
RealSense convention read as metres x 256, or float millimetres), a baseline in millimetres or
centimetres, the left and right images exchanged, a pair that is not rectified. Each gives a
plausible-looking but wrong depth map. :func:`check_frame` looks for them with the images alone
as the witness, cheaply (OpenCV's semi-global matcher on a reduced copy, ORB features):

- view order: the matcher looks for positive disparities (the scene shifted left in the right
  view) and keeps only matches that pass its left-right check; run on the views as given and
  exchanged, far more consistent matches exchanged means the views are swapped;
- hint scale: the median ratio of the hints' disparities to the matcher's at the same pixels;
  hints from a rig with consistent units agree within tens of percent, unit mistakes give ratios
  of 1/1000, 1/100, 1/3.9 (millimetres read as metres x 256), 100 or 1000, named as such;
- rectification: the median vertical shift of matched ORB features between the views.

A finding is a warning for the frame (or its failure with ``--strict``); a frame too plain to
match (sky, fog, a blank wall) gives no finding rather than a false one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MATCH_WIDTH = 320
"""The images are matched at this width at most: a small cost per frame (``benchmarks/bench_input_checks.py``),
and the verdicts of full size."""
MIN_MATCH_SIZE = (16, 64)
"""The smallest (height, width) matched: the matcher's block and its least search (32 px) fit."""
MIN_SAMPLES = 50
"""Hint pixels with a stereo match needed to judge the hint scale."""
SCALE_TOLERANCE = 1.5
"""Hints and stereo disagreeing by more than this factor, either way, is a finding."""
SWAP_FACTOR = 2.0
SWAP_MIN_VALID = 0.10
"""Views count as swapped when exchanging them gives SWAP_FACTOR times the consistent matches,
and at least this share of the pixels."""
MAX_VERTICAL_OFFSET_PX = 1.5
"""The median vertical offset of matched features above which a pair is not rectified."""
MIN_FEATURE_MATCHES = 30
MIN_FEATURE_IMAGE = 64
"""ORB finds no feature within 31 px (its patch) of a border: smaller images are not checked."""
KNOWN_SCALES = (
    (1e-3, "LiDAR depth in millimetres where metres are expected"),
    (1e-2, "LiDAR depth in centimetres where metres are expected"),
    (0.256, "a depth PNG holding millimetres (the ROS / RealSense convention) read as metres x 256"),
    (1e2, "a baseline in centimetres where metres are expected"),
    (1e3, "a baseline in millimetres where metres are expected"),
)
"""Ratios hint / stereo disparity that unit mistakes give, and the mistake (within 25 %)."""
KNOWN_SCALE_MARGIN = 1.25


@dataclass(frozen=True)
class Finding:
    """One disagreement between a frame's inputs: which check found it, and a one-line message."""

    check: str
    message: str


@dataclass(frozen=True)
class CheckPolicy:
    """Which checks a command makes on each frame's inputs, and what a finding does."""

    images: bool = True
    """Match the views (:func:`check_frame`); off where a later step checks the same frame."""
    strict: bool = False
    """A finding of :func:`check_frame` fails the frame instead of being a warning."""


def _grey(image: np.ndarray, scale: float) -> np.ndarray:
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    if scale == 1:
        return grey
    size = (max(1, round(grey.shape[1] * scale)), max(1, round(grey.shape[0] * scale)))
    return cv2.resize(grey, size, interpolation=cv2.INTER_AREA)


def _matcher(width: int) -> cv2.StereoSGBM:
    """A semi-global matcher over disparities up to half the width, with its left-right check."""
    levels = max(16, (width // 2) // 16 * 16)
    block = 5
    return cv2.StereoSGBM_create(minDisparity=0, numDisparities=levels, blockSize=block,
                                 P1=8 * block * block, P2=32 * block * block, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=50, speckleRange=2)


def _disparity(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Disparity of ``left`` against ``right`` (grey, reduced), NaN where no consistent match."""
    raw = _matcher(left.shape[1]).compute(left, right).astype(np.float32) / 16  # fixed point, 4 bits
    return np.where(raw > 0, raw, np.nan)


def stereo_disparity(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The matcher's disparity at the images' own size (px, NaN = none), and the share of pixels
    with a consistent match as given and with the views exchanged."""
    height, width = left.shape[:2]
    scale = min(1.0, MATCH_WIDTH / width)
    if height * scale < MIN_MATCH_SIZE[0] or width * scale < MIN_MATCH_SIZE[1]:
        return np.full((height, width), np.nan, np.float32), 0.0, 0.0
    grey_left, grey_right = _grey(left, scale), _grey(right, scale)
    as_given = _disparity(grey_left, grey_right)
    exchanged = _disparity(grey_right, grey_left)  # swapped views match only this way round
    full = cv2.resize(as_given, (left.shape[1], left.shape[0]), interpolation=cv2.INTER_NEAREST) / scale
    return full, float(np.isfinite(as_given).mean()), float(np.isfinite(exchanged).mean())


def _scale_cause(ratio: float) -> str:
    for known, cause in KNOWN_SCALES:
        if known / KNOWN_SCALE_MARGIN <= ratio <= known * KNOWN_SCALE_MARGIN:
            return f"likely {cause}"
    return "check the focal length, the baseline and the LiDAR's units"


def hint_scale(hint_disparity: np.ndarray, stereo: np.ndarray) -> Finding | None:
    """A finding when the hints' disparities and stereo's disagree by more than SCALE_TOLERANCE
    (median ratio over the hint pixels stereo matched), None when they agree or too few match."""
    both = (hint_disparity > 0) & np.isfinite(stereo) & (stereo >= 1)
    if both.sum() < MIN_SAMPLES:
        return None
    ratio = float(np.median(hint_disparity[both] / stereo[both]))
    if 1 / SCALE_TOLERANCE <= ratio <= SCALE_TOLERANCE:
        return None
    return Finding("hint scale", f"the hints' disparities are {ratio:.3g} times what stereo matching finds "
                                 f"at the same pixels: {_scale_cause(ratio)}")


def view_order(valid_as_given: float, valid_exchanged: float) -> Finding | None:
    """A finding when exchanging the views gives far more consistent stereo matches."""
    if valid_exchanged >= SWAP_MIN_VALID and valid_exchanged >= SWAP_FACTOR * valid_as_given:
        return Finding("view order", f"the left and right images look swapped: stereo matches "
                                     f"{100 * valid_exchanged:.0f} % of the pixels with them exchanged against "
                                     f"{100 * valid_as_given:.0f} % as given")
    return None


def vertical_offset(left: np.ndarray, right: np.ndarray) -> float | None:
    """The vertical offset (px) between the views: the size of the median signed vertical shift of
    ORB features matched between them (cross-checked); None with fewer than MIN_FEATURE_MATCHES
    matches or an image smaller than MIN_FEATURE_IMAGE."""
    if min(left.shape[:2]) < MIN_FEATURE_IMAGE:
        return None
    orb = cv2.ORB_create(nfeatures=1000)
    points_left, features_left = orb.detectAndCompute(_grey(left, 1.0), None)
    points_right, features_right = orb.detectAndCompute(_grey(right, 1.0), None)
    if features_left is None or features_right is None:
        return None
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(features_left, features_right)
    if len(matches) < MIN_FEATURE_MATCHES:
        return None
    shifts = [points_left[m.queryIdx].pt[1] - points_right[m.trainIdx].pt[1] for m in matches]
    return float(abs(np.median(shifts)))  # signed: mismatches scatter both ways, an offset is one-sided


def rectification(left: np.ndarray, right: np.ndarray) -> Finding | None:
    """A finding when matched features lie more than MAX_VERTICAL_OFFSET_PX apart vertically."""
    offset = vertical_offset(left, right)
    if offset is None or offset <= MAX_VERTICAL_OFFSET_PX:
        return None
    return Finding("rectification", f"the images do not look rectified: matched features lie {offset:.1f} px "
                                    "apart vertically (median); rectify the pair first")


def check_frame(left: np.ndarray, right: np.ndarray, hint_disparity: np.ndarray) -> list[Finding]:
    """Every disagreement between a frame's images ``(H, W, 3)`` uint8 and its hint disparity
    ``(H, W)`` px (0 = none): the view order, the hint scale (judged only when the order is
    right) and the rectification."""
    stereo, valid, exchanged = stereo_disparity(left, right)
    findings = [view_order(valid, exchanged)]
    if findings[0] is None:
        findings.append(hint_scale(hint_disparity, stereo))
    findings.append(rectification(left, right))
    return [finding for finding in findings if finding is not None]
