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


def _safe(d: np.ndarray) -> np.ndarray:
    """Direction components with exact zeros nudged, so slab divisions never give 0/0."""
    return np.where(d == 0, np.float32(1e-12), d)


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
    """Slab-method ``t`` of rays ``(..., 3)`` entering a yawed box from outside; inf = miss."""
    o = to_box_frame((origin - centre).astype(np.float32), yaw)
    local = _safe(to_box_frame(d, yaw))
    t_near = np.full(d.shape[:-1], -np.inf, dtype=np.float32)
    t_far = np.full(d.shape[:-1], np.inf, dtype=np.float32)
    for k in range(3):
        inv = np.float32(1.0) / local[..., k]
        t1 = (np.float32(-half[k] - o[k])) * inv
        t2 = (np.float32(half[k] - o[k])) * inv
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
    """``t`` of rays ``(..., 3)`` hitting the side of a vertical cylinder from outside; inf = miss.

    Caps are not tested: scenes keep every ray origin below the top of each pole and above the
    ground, so a ray can only enter a pole through its side.
    """
    ox = np.float32(origin[0] - centre_xz[0])
    oz = np.float32(origin[2] - centre_xz[1])
    dx, dz = d[..., 0], d[..., 2]
    a = dx * dx + dz * dz
    b = np.float32(2.0) * (ox * dx + oz * dz)
    c = np.float32(ox * ox + oz * oz - radius * radius)
    disc = b * b - np.float32(4.0) * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (np.float32(2.0) * a)
    y = np.float32(origin[1]) + t * d[..., 1]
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
