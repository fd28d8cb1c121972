"""Pinhole cameras of the rig: ray grids, and rendering a view to an image plus dense depth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdgdepth_cli.synth.raycast import MISS, Hits, Window, cast, shadowed
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.scene import Scene
from sdgdepth_cli.synth.shading import haze, light, sky, sun_facing, surface
from sdgdepth_cli.synth.textures import albedo

MAX_RENDER_M = 1000.0  # rays travel this far for colour (the ground fades into haze)
MAX_DEPTH_M = 250.0  # beyond this a pixel has no depth value (16-bit PNGs stop at 256 m)
_NEAR = 0.05
# Display gamma (1/2.2) as a lookup table over 4096 linear levels: far cheaper than a power.
_GAMMA_LUT = (np.linspace(0.0, 1.0, 4096, dtype=np.float32) ** np.float32(1 / 2.2)).astype(np.float32)


class PinholeGrid:
    """One ray per pixel centre of a rectified camera: direction ``((u-cx)/f, (v-cy)/f, 1)``, so
    the ray parameter ``t`` is the depth (z) of the hit."""

    def __init__(self, rig: Rig, camera: int) -> None:
        self.rig = rig
        self.origin = rig.camera_centre(camera)
        cols = (np.arange(rig.width, dtype=np.float32) - np.float32(rig.cx)) / np.float32(rig.fx)
        rows = (np.arange(rig.height, dtype=np.float32) - np.float32(rig.cy)) / np.float32(rig.fx)
        self.directions = np.empty((rig.height, rig.width, 3), np.float32)
        self.directions[..., 0] = cols[None, :]
        self.directions[..., 1] = rows[:, None]
        self.directions[..., 2] = 1.0

    def windows(self, corners: np.ndarray) -> list[Window]:
        """The pixel rectangle covering the projected corners; the whole image when a corner is
        behind the camera (a convex body's image is then not bounded by its corners' images)."""
        rel = corners - self.origin
        if np.any(rel[:, 2] < _NEAR):
            if np.all(rel[:, 2] < _NEAR):
                return []
            return [(slice(None), slice(None))]
        u = self.rig.fx * rel[:, 0] / rel[:, 2] + self.rig.cx
        v = self.rig.fx * rel[:, 1] / rel[:, 2] + self.rig.cy
        c0, c1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, self.rig.width)
        r0, r1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1, self.rig.height)
        if c0 >= c1 or r0 >= r1:
            return []
        return [(slice(r0, r1), slice(c0, c1))]


@dataclass(frozen=True)
class Photometry:
    """Per-view camera response: multiplicative gain (3,), additive bias, sensor noise sigma
    (all on the [0, 1] display scale); small differences between the views are deliberate."""

    gain: np.ndarray
    bias: float
    noise: float

    @staticmethod
    def sample(rng: np.random.Generator) -> "Photometry":
        return Photometry(gain=rng.uniform(0.96, 1.04) * rng.uniform(0.985, 1.015, 3),
                          bias=float(rng.uniform(-0.015, 0.015)), noise=float(rng.uniform(0.004, 0.01)))


@dataclass
class View:
    """A rendered view: ``image`` (H, W, 3) uint8 RGB, ``depth`` (H, W) float32 metres (0 = sky or
    beyond ``MAX_DEPTH_M``), ``hits`` the raw ray-cast result, ``points`` (H, W, 3) world."""

    image: np.ndarray
    depth: np.ndarray
    hits: Hits
    points: np.ndarray


def render_view(scene: Scene, rig: Rig, camera: int, photometry: Photometry,
                rng: np.random.Generator) -> View:
    """Ray-cast camera ``camera`` (2 = left, 3 = right) from its own centre and shade it."""
    grid = PinholeGrid(rig, camera)
    hits = cast(scene, grid, MAX_RENDER_M)
    points = hits.points(grid)
    h, w = hits.t.shape
    flat_prim = hits.prim.reshape(-1)
    hit = np.flatnonzero(flat_prim != MISS)
    miss = np.flatnonzero(flat_prim == MISS)
    all_dirs = grid.directions.reshape(-1, 3)
    colour = np.empty((h * w, 3), np.float32)
    colour[miss] = sky(scene, all_dirs[miss])

    prim = flat_prim[hit]
    pts = points.reshape(-1, 3)[hit]
    dirs = all_dirs[hit]
    ray_len = np.sqrt(dirs[:, 0] * dirs[:, 0] + dirs[:, 1] * dirs[:, 1] + np.float32(1.0))  # z = 1
    distance = hits.t.reshape(-1)[hit] * ray_len
    u, v, normal = surface(scene, prim, pts)
    cos = np.abs(normal[:, 0] * dirs[:, 0] + normal[:, 1] * dirs[:, 1] + normal[:, 2]) / ray_len
    footprint = distance / np.float32(rig.fx) / np.maximum(cos, 0.05)
    sun = sun_facing(scene, normal)
    facing = np.flatnonzero(sun > 0)
    sun[facing[shadowed(scene, pts[facing], prim[facing], scene.sun)]] = 0.0
    lit = light(scene, albedo(scene, prim, u, v, footprint, pts), normal, sun)
    colour[hit] = haze(scene, lit, distance)

    levels = np.clip(colour * np.float32(scene.exposure * (_GAMMA_LUT.size - 1)), 0, _GAMMA_LUT.size - 1)
    image = to_display(_GAMMA_LUT[levels.astype(np.int32)].reshape(h, w, 3), photometry, rng)
    depth = np.where(hits.t <= MAX_DEPTH_M, hits.t, np.float32(0)).astype(np.float32)
    return View(image=image, depth=depth, hits=hits, points=points)


def to_display(display: np.ndarray, photometry: Photometry, rng: np.random.Generator) -> np.ndarray:
    """Display-referred colour (H, W, 3) in 0..1 through the camera's ``photometry`` (gain, bias,
    sensor noise) to uint8 RGB."""
    display = display * photometry.gain.astype(np.float32) + np.float32(photometry.bias)
    display += rng.standard_normal(display.shape, dtype=np.float32) * np.float32(photometry.noise)
    return np.clip(np.rint(display * 255.0), 0, 255).astype(np.uint8)
