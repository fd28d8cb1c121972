"""Vectorised ray casting against the scene's primitives, shared by both cameras and the LiDAR.

Rays come as a :class:`RayGrid`: one origin and a 2-D grid of directions (image rows x columns
for a camera, beams x azimuth steps for the LiDAR). Each primitive is only tested against the
rays in the grid windows that can see its bounding box (the grid computes them), which keeps a
375x1242 frame with ~60 primitives near one full-image pass per primitive *kind* rather than
per primitive. A ray's parameter ``t`` is in units of its direction vector: depth along z for
camera rays (direction z = 1), range in metres for the LiDAR's unit directions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sdgdepth_cli.synth.scene import Scene

MISS = -1
_EPS_T = 1e-4  # hits closer than this to the origin are ignored (self-intersection guard)
Window = tuple[slice, slice]


class RayGrid(Protocol):
    """A 2-D grid of rays from one origin."""

    origin: np.ndarray  # (3,) world, metres
    directions: np.ndarray  # (R, C, 3) float32, world frame

    def windows(self, corners: np.ndarray) -> list[Window]:
        """Grid windows (row slice, column slice) holding every ray that may hit the convex
        hull of ``corners`` ``(K, 3)``; conservative, never misses a ray."""
        ...


@dataclass
class Hits:
    """First hits of a ray grid: ``t`` (R, C) float32 (inf = miss), ``prim`` (R, C) int32."""

    t: np.ndarray
    prim: np.ndarray

    def points(self, grid: RayGrid) -> np.ndarray:
        """World hit points (R, C, 3); rows of misses are inf/nan and must be masked."""
        with np.errstate(invalid="ignore"):
            return grid.origin.astype(np.float32) + self.t[..., None] * grid.directions


def intersect_ground(origin: np.ndarray, d: np.ndarray, ground_y: float) -> np.ndarray:
    """``t`` where rays ``(..., 3)`` from ``origin`` cross the plane ``y = ground_y`` from above
    (y points down); inf where they do not."""
    dy = d[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (np.float32(ground_y - origin[1]) / dy).astype(np.float32)
    return np.where((dy > 0) & (t > _EPS_T), t, np.float32(np.inf))


def to_box_frame(vectors: np.ndarray, yaw: float) -> np.ndarray:
    """Rotate world vectors ``(..., 3)`` into a box frame yawed by ``yaw`` radians about y.

    The box's axes in the world are ``R_y(yaw) @ e_k`` with ``R_y = [[c,0,s],[0,1,0],[-s,0,c]]``.
    """
    c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    return np.stack([c * x - s * z, y, s * x + c * z], axis=-1)


def intersect_box(
    origin: np.ndarray, d: np.ndarray, centre: np.ndarray, half: np.ndarray, yaw: float
) -> np.ndarray:
    """Slab-method ``t`` of rays entering a yawed box from outside; inf = miss.

    ``origin`` and ``d`` are ``(3,)`` or ``(..., 3)`` and broadcast against each other (one
    origin with many directions for views, many origins with one direction for shadows).
    """
    o = to_box_frame((origin - centre).astype(np.float32), yaw)
    c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    local = (c * dx - s * dz, dy, s * dx + c * dz)
    shape = np.broadcast_shapes(o.shape[:-1], dx.shape)
    t_near = np.full(shape, -np.inf, dtype=np.float32)
    t_far = np.full(shape, np.inf, dtype=np.float32)
    # A zero direction component gives +-inf slab bounds, which is the right limit; only an
    # origin exactly on a slab plane with a parallel ray gives NaN, which then reads as a miss.
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(3):
            inv = np.float32(1.0) / local[k]
            t1 = (np.float32(-half[k]) - o[..., k]) * inv
            t2 = (np.float32(half[k]) - o[..., k]) * inv
            np.maximum(t_near, np.minimum(t1, t2), out=t_near)
            np.minimum(t_far, np.maximum(t1, t2), out=t_far)
        hit = (t_far >= t_near) & (t_near > _EPS_T)
    return np.where(hit, t_near, np.float32(np.inf))


def intersect_cylinder(
    origin: np.ndarray,
    d: np.ndarray,
    centre_xz: np.ndarray,
    radius: float,
    y_top: float,
    y_bottom: float,
) -> np.ndarray:
    """``t`` of rays hitting the side of a vertical cylinder from outside; inf = miss.

    ``origin``/``d`` broadcast as in :func:`intersect_box`. Caps are not tested: a ray from
    below a pole's top (cameras, LiDAR and surface points under it) can only enter through the
    side, and one from above its top that goes up (towards the sun) never meets it.
    """
    origin = np.asarray(origin, np.float32)
    ox = origin[..., 0] - np.float32(centre_xz[0])
    oz = origin[..., 2] - np.float32(centre_xz[1])
    dx, dz = d[..., 0], d[..., 2]
    a = dx * dx + dz * dz
    b = np.float32(2.0) * (ox * dx + oz * dz)
    c = ox * ox + oz * oz - np.float32(radius * radius)
    disc = b * b - np.float32(4.0) * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (np.float32(2.0) * a)
    y = origin[..., 1] + t * d[..., 1]
    hit = (disc >= 0) & (t > _EPS_T) & (y >= y_top) & (y <= y_bottom)
    return np.where(hit, t, np.float32(np.inf)).astype(np.float32)


def _update(hits: Hits, window: Window, t: np.ndarray, prim_id: int) -> None:
    """Keep, inside ``window``, the nearer of the current hits and the new ``t``."""
    current = hits.t[window]
    closer = t < current
    current[closer] = t[closer]
    hits.prim[window][closer] = prim_id


def cast(scene: Scene, grid: RayGrid, max_t: float) -> Hits:
    """First hit of every ray of ``grid`` in ``scene`` within ``t <= max_t`` (else a miss)."""
    d = grid.directions
    o = np.asarray(grid.origin, dtype=np.float64)
    t = intersect_ground(o, d, scene.ground_y)
    hits = Hits(t=t, prim=np.where(np.isfinite(t), np.int32(scene.GROUND), np.int32(MISS)))
    for b in range(scene.n_boxes):
        centre, half, yaw = scene.box_centre[b], scene.box_half[b], float(scene.box_yaw[b])
        for window in grid.windows(scene.box_corners(b)):
            _update(hits, window, intersect_box(o, d[window], centre, half, yaw), scene.box_id(b))
    for c in range(scene.n_cylinders):
        args = (
            scene.cyl_centre_xz[c],
            float(scene.cyl_radius[c]),
            float(scene.cyl_y_top[c]),
            float(scene.cyl_y_bottom[c]),
        )
        for window in grid.windows(scene.cylinder_corners(c)):
            _update(hits, window, intersect_cylinder(o, d[window], *args), scene.cylinder_id(c))
    far = hits.t > max_t
    hits.t[far] = np.inf
    hits.prim[far] = MISS
    return hits


_SHADOW_CELL_M = 1.0  # bin size of the across-light point index used by :func:`shadowed`


def shadowed(scene: Scene, points: np.ndarray, prim: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """Which surface points (n, 3) have a box or pole between them and a light infinitely far in
    direction ``towards`` (3,) (unit). ``prim`` (n,) are the points' own primitives, skipped:
    boxes and cylinders are convex, so they cannot shadow their own lit side. Boolean (n,).

    The rays are parallel, so each primitive is tested only against points whose projection on
    the plane across the light falls near the primitive's projected bounding rectangle: points
    are binned into square cells of that plane once, and each primitive reads the row-wise
    contiguous runs of cells its rectangle covers.
    """
    n = points.shape[0]
    result = np.zeros(n, bool)
    if n == 0:
        return result
    towards = np.asarray(towards, np.float64)
    e1 = np.cross(towards, [0.0, 0.0, 1.0] if abs(towards[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(towards, e1)
    basis = np.stack([e1, e2, towards], axis=1)
    coords = points @ basis.astype(np.float32)  # across 1, across 2, along the light
    along = np.ascontiguousarray(coords[:, 2])
    cell = np.floor(coords[:, :2] * np.float32(1.0 / _SHADOW_CELL_M)).astype(np.int32)
    low = cell.min(axis=0)
    cell -= low
    rows, cols = int(cell[:, 0].max()) + 1, int(cell[:, 1].max()) + 1
    key = cell[:, 0] * np.int32(cols) + cell[:, 1]
    order = np.argsort(key)
    starts = np.concatenate([[0], np.cumsum(np.bincount(key, minlength=rows * cols))])
    direction = towards.astype(np.float32)
    primitives = [(scene.box_id(b), scene.box_corners(b)) for b in range(scene.n_boxes)]
    primitives += [(scene.cylinder_id(c), scene.cylinder_corners(c)) for c in range(scene.n_cylinders)]
    for prim_id, corners in primitives:
        c = corners @ basis
        c0 = np.floor(c[:, :2].min(axis=0) / _SHADOW_CELL_M).astype(np.int64) - low
        c1 = np.floor(c[:, :2].max(axis=0) / _SHADOW_CELL_M).astype(np.int64) - low
        r0, r1 = max(int(c0[0]), 0), min(int(c1[0]), rows - 1)
        k0, k1 = max(int(c0[1]), 0), min(int(c1[1]), cols - 1)
        if r0 > r1 or k0 > k1:
            continue
        runs = [order[starts[r * cols + k0]:starts[r * cols + k1 + 1]] for r in range(r0, r1 + 1)]
        idx = np.concatenate(runs)
        idx = idx[(along[idx] < c[:, 2].max()) & (prim[idx] != prim_id)]
        if idx.size == 0:
            continue
        if prim_id <= scene.n_boxes:
            b = prim_id - 1
            t = intersect_box(points[idx], direction, scene.box_centre[b], scene.box_half[b],
                              float(scene.box_yaw[b]))
        else:
            k = prim_id - 1 - scene.n_boxes
            t = intersect_cylinder(points[idx], direction, scene.cyl_centre_xz[k], float(scene.cyl_radius[k]),
                                   float(scene.cyl_y_top[k]), float(scene.cyl_y_bottom[k]))
        result[idx[np.isfinite(t)]] = True
    return result
