"""A simulated 64-beam spinning LiDAR (Velodyne HDL-64E-like), ray-cast from its own origin.

The LiDAR sits where KITTI's does relative to the cameras (``Rig.lidar_origin``: ~0.27 m behind
and ~0.08 m above camera 0), so projecting its points into the left image shows the same
artefacts as real KITTI data: near depth edges a point seen by the LiDAR can lie behind a
foreground object that hides it from the camera (it then projects onto the foreground with a
larger depth), and surfaces seen by only one sensor get points in one and not the other.

Beams: 32 upper lasers evenly from +2.0 to -8.33 deg and 32 lower ones from -8.83 to -24.9 deg,
as on the HDL-64E. Azimuth: a full 360 deg turn in ``azimuth_step_deg`` steps (0.17 deg, the
HDL-64E's resolution at KITTI's 10 Hz, ~2100 columns and ~120k points per scan).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdgdepth_cli.synth.raycast import MISS, Window, cast
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.scene import Scene
from sdgdepth_cli.synth.shading import surface
from sdgdepth_cli.synth.textures import albedo

BEAM_ELEVATIONS_DEG = np.concatenate([np.linspace(2.0, -8.33, 32), np.linspace(-8.83, -24.9, 32)])


@dataclass(frozen=True)
class LidarSpec:
    """Scan parameters: ``azimuth_step_deg``, ranges in metres, Gaussian ``range_noise_m``
    (1 sigma; 0 = exact), ``dropout`` = fraction of returns randomly lost."""

    azimuth_step_deg: float = 0.17
    min_range_m: float = 2.0
    max_range_m: float = 120.0
    range_noise_m: float = 0.02
    dropout: float = 0.0

    @property
    def columns(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))


class SphericalGrid:
    """Rays (beam, azimuth column) of one LiDAR turn; ``directions_velo`` (64, n, 3) are unit
    vectors in the Velodyne frame (x forward, y left, z up), ``directions`` the same in the world."""

    def __init__(self, rig: Rig, spec: LidarSpec) -> None:
        self.rotation = rig.T_velo_to_cam[:3, :3]
        self.origin = rig.lidar_origin
        self.elevation = np.deg2rad(BEAM_ELEVATIONS_DEG)
        self.step = 2 * np.pi / spec.columns
        self.azimuth = -np.pi + (np.arange(spec.columns) + 0.5) * self.step
        ce = np.cos(self.elevation)[:, None]
        self.directions_velo = np.stack(
            [ce * np.cos(self.azimuth)[None, :], ce * np.sin(self.azimuth)[None, :],
             np.broadcast_to(np.sin(self.elevation)[:, None], (64, spec.columns))], axis=-1
        ).astype(np.float32)
        self.directions = (self.directions_velo @ self.rotation.T.astype(np.float32)).astype(np.float32)

    def to_velo(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) in the Velodyne frame."""
        return (points - self.origin) @ self.rotation

    def windows(self, corners: np.ndarray) -> list[Window]:
        """Beams and azimuth columns that can see the bounding sphere of ``corners`` (K, 3)."""
        local = self.to_velo(corners)
        centre = local.mean(axis=0)
        radius = np.linalg.norm(local - centre, axis=1).max()
        distance = np.linalg.norm(centre)
        if distance <= radius * 1.001:
            return [(slice(None), slice(None))]
        alpha = np.arcsin(radius / distance)
        el = np.arctan2(centre[2], np.hypot(centre[0], centre[1]))
        beams = np.nonzero((self.elevation >= el - alpha) & (self.elevation <= el + alpha))[0]
        if beams.size == 0:
            return []
        rows = slice(int(beams.min()), int(beams.max()) + 1)
        if abs(el) + alpha >= np.pi / 2 - 1e-3:
            return [(rows, slice(None))]
        spread = np.arcsin(min(1.0, np.sin(alpha) / np.cos(abs(el) + alpha)))
        az = np.arctan2(centre[1], centre[0])
        n = self.azimuth.size
        first = int(np.floor((az - spread + np.pi) / self.step)) - 1
        last = int(np.ceil((az + spread + np.pi) / self.step)) + 1
        if last - first >= n:
            return [(rows, slice(None))]
        first, last = first % n, last % n
        if first < last:
            return [(rows, slice(first, last + 1))]
        return [(rows, slice(first, n)), (rows, slice(0, last + 1))]


def scan(scene: Scene, rig: Rig, spec: LidarSpec, rng: np.random.Generator) -> np.ndarray:
    """One LiDAR turn: float32 (N, 4) points x, y, z (Velodyne frame, metres), reflectance [0, 1].

    Reflectance is the surface albedo's luminance times a falloff with the incidence angle,
    so lane markings and light walls return brighter than asphalt and dark glass.
    """
    grid = SphericalGrid(rig, spec)
    hits = cast(scene, grid, spec.max_range_m)
    keep = (hits.prim != MISS) & (hits.t >= spec.min_range_m)
    if spec.dropout > 0:
        keep &= rng.random(keep.shape) >= spec.dropout
    t = hits.t[keep]
    prim = hits.prim[keep]
    dirs_world = grid.directions[keep]
    world = grid.origin.astype(np.float32) + t[:, None] * dirs_world
    u, v, normal = surface(scene, prim, world)
    colour = albedo(scene, prim, u, v, np.full(t.shape, 0.02, np.float32), world)
    cos = np.abs(np.einsum("ij,ij->i", normal, dirs_world))
    reflectance = np.clip(colour @ np.array([0.3, 0.59, 0.11], np.float32) * (0.4 + 0.9 * cos), 0, 1)
    if spec.range_noise_m > 0:
        t = t + rng.standard_normal(t.shape, dtype=np.float32) * np.float32(spec.range_noise_m)
    xyz = t[:, None] * grid.directions_velo[keep]
    return np.concatenate([xyz, reflectance[:, None]], axis=1).astype(np.float32)


def coverage(points: np.ndarray, rig: Rig, spec: LidarSpec) -> np.ndarray:
    """Which world points (n, 3) lie in the LiDAR's field of view: between its lowest and
    highest beam (plus half a beam gap) and within its range limits. Boolean (n,)."""
    rotation = rig.T_velo_to_cam[:3, :3].astype(np.float32)
    rel = points.astype(np.float32) - rig.lidar_origin.astype(np.float32)
    up = rel @ rotation[:, 2]  # Velodyne z (up) component
    distance = np.sqrt(np.einsum("ij,ij->i", rel, rel))
    top = np.sin(np.deg2rad(BEAM_ELEVATIONS_DEG.max() + 0.17))
    bottom = np.sin(np.deg2rad(BEAM_ELEVATIONS_DEG.min() - 0.25))
    return ((up <= top * distance) & (up >= bottom * distance)
            & (distance >= spec.min_range_m) & (distance <= spec.max_range_m))

