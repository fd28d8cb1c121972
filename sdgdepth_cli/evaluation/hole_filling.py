"""The KITTI devkit's hole filling of a prediction before it is scored (``interpolateBackground``).

Written in numpy rather than taken from the devkit (C++, not a library): vectorised over the holes,
with the devkit's semantics (``tests/evaluation/test_metrics.py`` checks them against a literal
port of its loop).
"""

from __future__ import annotations

import numpy as np


def _gap_neighbours(valid: np.ndarray, line_length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each invalid entry of the flat mask ``valid`` (lines of ``line_length`` entries): its
    index, and the nearest valid index before / after it on the same line (-1 where none).

    Works on the (usually few) holes only, by binary search among the valid indices, which is
    much faster than scanning whole lines with cumulative maxima.
    """
    valid_at = np.flatnonzero(valid)
    holes = np.flatnonzero(~valid)
    none = np.full(holes.shape, -1, dtype=np.int64)
    if valid_at.size == 0:
        return holes, none, none
    after = np.searchsorted(valid_at, holes)  # first valid index after each hole
    prev = valid_at[np.maximum(after - 1, 0)]
    nxt = valid_at[np.minimum(after, valid_at.size - 1)]
    line = holes // line_length
    prev = np.where((after > 0) & (prev // line_length == line), prev, none)
    nxt = np.where((after < valid_at.size) & (nxt // line_length == line), nxt, none)
    return holes, prev, nxt


def _fill_from(values: np.ndarray, holes: np.ndarray, prev: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    """Hole values: the smaller neighbour between two, else the one neighbour; NaN with none."""
    left = np.where(prev >= 0, values[np.maximum(prev, 0)], np.nan)
    right = np.where(nxt >= 0, values[np.maximum(nxt, 0)], np.nan)
    return np.fmin(left, right)  # fmin ignores a NaN side


def fill_holes_like_devkit(pred: np.ndarray) -> np.ndarray:
    """The devkit's ``interpolateBackground``, vectorised: ``(H, W)`` depth, 0 = hole -> filled.

    Along each row a gap between two values takes the smaller of the two; the row is then
    extrapolated to its left and right ends with its first and last value. Rows left empty are
    then filled from the nearest filled row above/below (extrapolation to the top and bottom of
    each column). Divergence, only where the devkit gives undefined results: an empty row
    *between* filled rows, which the devkit leaves at its invalid marker -1 (and then scores as
    depth -1), takes the smaller of the rows above and below here. An all-empty map stays 0.

    >>> fill_holes_like_devkit(np.array([[0, 2.0, 0, 5.0, 0]])).tolist()
    [[2.0, 2.0, 2.0, 5.0, 5.0]]
    """
    pred = np.asarray(pred, dtype=np.float32)
    if pred.ndim != 2:
        raise ValueError(f"a depth map must be 2-D (H, W), got shape {pred.shape}")
    height, width = pred.shape
    valid = np.isfinite(pred) & (pred > 0)
    out = np.where(valid, pred, np.float32(0)).astype(np.float32).ravel()
    # Rows: every row with at least one value becomes complete.
    holes, prev, nxt = _gap_neighbours(valid.ravel(), width)
    filled = _fill_from(out, holes, prev, nxt)
    known = ~np.isnan(filled)
    out[holes[known]] = filled[known]
    # Columns: after the row pass a row is either complete or empty, so fill whole rows.
    rows = out.reshape(height, width)
    holes, prev, nxt = _gap_neighbours(valid.any(axis=1), height)
    for row, above, below in zip(holes.tolist(), prev.tolist(), nxt.tolist()):
        if above >= 0 and below >= 0:
            rows[row] = np.minimum(rows[above], rows[below])
        elif above >= 0 or below >= 0:
            rows[row] = rows[max(above, below)]
    return rows
