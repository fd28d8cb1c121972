"""Flying objects over a photograph: scenes in the style of FlyingThings3D (Mayer et al., CVPR 2016).

The procedural textures of the driving and close-range scenes have statistics no camera sees;
here every surface is a real photograph. A scene is a background plane far away, textured with
one photograph, and 6-14 objects at random depths and poses in front of it, each textured with a
random crop of a photograph: flat shapes (superellipses, from diamonds to rectangles, slanted up
to 60 degrees) and spheres. Object disparities are drawn log-uniformly between the background's
and :data:`MAX_DISPARITY_PX` on the rig's own focal length and baseline, so near objects reach
disparities few driving scenes have.

Images are rendered at twice the resolution and averaged down (anti-aliased edges, as a lens and
a sensor give); depth is ray-cast at the pixel centres. The LiDAR is the same 64-beam scan as in
the other scenes, cast from its own origin against the same objects, so its see-through points
and shadows behave alike. The scene is fixed by the generator and by the photographs themselves
(taken in name order), so the same seed and photographs give the same frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.synth.camera import MAX_DEPTH_M, Photometry, PinholeGrid, to_display
from sdgdepth_cli.synth.lidar import LidarSpec, SphericalGrid
from sdgdepth_cli.synth.rig import Rig

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".webp", ".bmp", ".tif", ".tiff")
MAX_DISPARITY_PX = 250.0
"""The nearest objects' disparity on the rig (FlyingThings3D reaches about this at 960 px)."""
BACKGROUND_DISPARITY_PX = (4.0, 24.0)
"""The background plane's disparity range: within the LiDAR's 120 m on KITTI's rig."""
OBJECTS = (6, 14)
"""Fewest and most objects per scene."""
MAX_PHOTO_SIDE = 1600
"""Photographs are shrunk to at most this many pixels on their longer side when loaded."""
SUPERSAMPLING = 2
_PLANE, _SPHERE = 0, 1


@dataclass(frozen=True)
class FlyingObject:
    """One textured object (world frame of :mod:`~sdgdepth_cli.synth.rig`, metres).

    A plane has ``centre``, orthonormal in-plane ``axes`` (2, 3), ``half_sizes`` (2,) and a
    superellipse ``exponent`` (|s1|^p + |s2|^p <= 1 in plane coordinates scaled to the half
    sizes); a sphere has ``centre`` and ``half_sizes[0]`` as its radius. ``photo`` indexes the
    scene's photographs, ``crop`` = (x, y, width, height) in that photograph's pixels, ``light``
    (3,) is the direction the shading comes from and ``brightness`` its strength; the crop is
    repeated ``tiles`` times along each axis (mirrored), so a large plane keeps the photograph's
    own sharpness."""

    kind: int
    centre: np.ndarray
    axes: np.ndarray
    half_sizes: np.ndarray
    exponent: float
    photo: int
    crop: tuple[int, int, int, int]
    light: np.ndarray
    brightness: float
    tiles: float = 1.0


@dataclass(frozen=True)
class FlyingScene:
    """The background plane (first) and the objects in front of it; ``photos`` their texture files."""

    objects: tuple[FlyingObject, ...]
    photos: tuple[Path, ...]
    kind: str = "flying"


def list_photos(folder: Path) -> tuple[Path, ...]:
    """The photographs in ``folder`` (recursively), in name order; ValueError naming the folder
    when it holds none."""
    photos = tuple(sorted(p for p in Path(folder).rglob("*") if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES))
    if not photos:
        raise ValueError(f"{folder}: no photographs ({', '.join(PHOTO_SUFFIXES)}) for flying scenes")
    return photos


@lru_cache(maxsize=64)
def load_photo(path: Path) -> np.ndarray:
    """``path`` as uint8 RGB, its longer side at most :data:`MAX_PHOTO_SIDE` (cached per process)."""
    image = read_rgb(path)
    scale = MAX_PHOTO_SIDE / max(image.shape[:2])
    if scale < 1:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return image


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _frame_axes(rng: np.random.Generator, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal in-plane axes of a plane whose normal lies within ``max_tilt_deg`` of the
    direction back to the camera (-z), rotated in plane at random."""
    tilt, azimuth = np.deg2rad(rng.uniform(0, max_tilt_deg)), rng.uniform(0, 2 * np.pi)
    normal = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), -np.cos(tilt)])
    first = _unit(np.cross(normal, [0.0, 1.0, 0.0] if abs(normal[1]) < 0.9 else [1.0, 0.0, 0.0]))
    second = np.cross(normal, first)
    spin = rng.uniform(0, 2 * np.pi)
    return np.stack([np.cos(spin) * first + np.sin(spin) * second, -np.sin(spin) * first + np.cos(spin) * second])


def _crop(rng: np.random.Generator, shape: tuple[int, ...], aspect: float, min_share: float) -> tuple[int, int, int, int]:
    """A random rectangle of a photograph of ``shape`` with width / height ``aspect``, its
    shorter side at least ``min_share`` of what fits."""
    height, width = shape[:2]
    fit_h = min(height, width / aspect)
    crop_h = max(2, int(fit_h * rng.uniform(min_share, 1.0)))
    crop_w = max(2, min(width, int(crop_h * aspect)))
    return int(rng.integers(0, width - crop_w + 1)), int(rng.integers(0, height - crop_h + 1)), crop_w, crop_h


def sample_flying_scene(rng: np.random.Generator, rig: Rig, photos: tuple[Path, ...]) -> FlyingScene:
    """A random scene on ``rig`` textured with ``photos``; everything it draws comes from ``rng``."""
    fb = rig.fx * rig.baseline
    background_disparity = rng.uniform(*BACKGROUND_DISPARITY_PX)
    depth = fb / background_disparity
    reach = 1.6 * depth * np.hypot(rig.width, rig.height) / 2 / rig.fx  # beyond the view's corners, tilted too
    photo = int(rng.integers(len(photos)))
    crop = _crop(rng, load_photo(photos[photo]).shape, 1.0, 0.8)
    objects = [FlyingObject(_PLANE, np.array([0.0, 0.0, depth]), _frame_axes(rng, 30.0), np.array([reach, reach]),
                            exponent=40.0, photo=photo, crop=crop, light=_unit(rng.normal(size=3) - [0, 0, 2]),
                            brightness=rng.uniform(0.8, 1.1), tiles=max(1.0, 2 * reach * rig.fx / depth / crop[2]))]
    low = np.log(max(background_disparity * 1.3, 3.0))
    for _ in range(int(rng.integers(OBJECTS[0], OBJECTS[1] + 1))):
        disparity = np.exp(rng.uniform(low, np.log(MAX_DISPARITY_PX)))
        z = fb / disparity
        u, v = rng.uniform(-0.1, 1.1) * rig.width, rng.uniform(-0.1, 1.1) * rig.height
        centre = np.array([(u - rig.cx) * z / rig.fx, (v - rig.cy) * z / rig.fx, z])
        size = rng.uniform(0.04, 0.3) * rig.height * z / rig.fx
        photo = int(rng.integers(len(photos)))
        kind = _SPHERE if rng.random() < 0.3 else _PLANE
        half = np.array([size, size]) if kind == _SPHERE else size * rng.uniform(0.5, 1.5, 2)
        aspect = 2.0 if kind == _SPHERE else half[0] / half[1]
        objects.append(FlyingObject(kind, centre, _frame_axes(rng, 60.0), half, float(rng.choice([1.0, 2.0, 4.0, 12.0])),
                                    photo, _crop(rng, load_photo(photos[photo]).shape, aspect, 0.15),
                                    _unit(rng.normal(size=3) - [0, 0, 1.5]), rng.uniform(0.7, 1.2)))
    return FlyingScene(tuple(objects), photos)


def _intersect(obj: FlyingObject, origin: np.ndarray, directions: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray parameter ``t`` (N,) of the first hit of rays ``directions`` (N, 3) from ``origin``
    (inf where missed) and texture coordinates in 0..1 (N,), (N,) there."""
    rel = (origin - obj.centre).astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        if obj.kind == _PLANE:
            normal = np.cross(obj.axes[0], obj.axes[1]).astype(np.float32)
            t = -(rel @ normal) / (directions @ normal)
            local = rel[None] + t[:, None] * directions
            s = (local @ obj.axes.T.astype(np.float32)) / obj.half_sizes.astype(np.float32)
            inside = (np.minimum(np.abs(s), 2) ** obj.exponent).sum(axis=1) <= 1
            u, v = (s[:, 0] + 1) / 2, (s[:, 1] + 1) / 2
        else:
            radius = np.float32(obj.half_sizes[0])
            a = np.einsum("ij,ij->i", directions, directions)
            b = 2 * directions @ rel
            disc = b * b - 4 * a * (rel @ rel - radius * radius)
            t = (-b - np.sqrt(disc)) / (2 * a)
            inside = disc >= 0
            n = (rel[None] + t[:, None] * directions) / radius
            u = np.arctan2(n[:, 0], -n[:, 2]) / (2 * np.pi) + 0.5
            v = np.arccos(np.clip(n[:, 1], -1, 1)) / np.pi
        hit = inside & (t > 1e-3)
    return np.where(hit, t, np.float32(np.inf)).astype(np.float32), u.astype(np.float32), v.astype(np.float32)


def _first_hits(scene: FlyingScene, origin: np.ndarray, directions: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest ``t``, object index (-1 = none) and texture coordinates of each ray (N, 3)."""
    best = np.full(directions.shape[0], np.inf, np.float32)
    which = np.full(directions.shape[0], -1, np.int32)
    u = np.zeros_like(best)
    v = np.zeros_like(best)
    lengths = np.sqrt(np.einsum("ij,ij->i", directions, directions))
    for index, obj in enumerate(scene.objects):
        rays = _rays_towards(obj, origin, directions, lengths)
        t, ou, ov = _intersect(obj, origin, directions[rays])
        nearer = t < best[rays]
        hit = rays[nearer]
        best[hit], which[hit], u[hit], v[hit] = t[nearer], index, ou[nearer], ov[nearer]
    return best, which, u, v


def _rays_towards(obj: FlyingObject, origin: np.ndarray, directions: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Indices of the rays that may hit ``obj``: those inside the cone around its bounding
    sphere (every ray when the origin lies inside that sphere). Intersecting only these is what
    keeps a frame of small objects cheap."""
    bound = float(np.linalg.norm(obj.half_sizes)) if obj.kind == _PLANE else float(obj.half_sizes[0])
    towards = (obj.centre - origin).astype(np.float32)
    distance = float(np.linalg.norm(towards))
    if distance <= bound * 1.001:
        return np.arange(directions.shape[0])
    cos_limit = np.sqrt(1.0 - (bound / distance) ** 2)
    return np.flatnonzero(directions @ (towards / distance) >= (cos_limit - 1e-6) * lengths)


def _texture(scene: FlyingScene, obj: FlyingObject, samples: int) -> np.ndarray:
    """The object's photograph crop, shrunk (pixel areas averaged) to about as many texels as the
    object has image samples: a remap of a far larger texture would alias."""
    x, y, w, h = obj.crop
    texture = load_photo(scene.photos[obj.photo])[y:y + h, x:x + w]
    shrink = np.sqrt(2.0 * samples / (w * h * obj.tiles**2))
    if shrink < 1:
        texture = cv2.resize(texture, (max(2, round(w * shrink)), max(2, round(h * shrink))), interpolation=cv2.INTER_AREA)
    return texture


def _mirrored(coordinate: np.ndarray) -> np.ndarray:
    """Coordinates of a texture repeated by mirroring, folded back into 0..1 (a triangle wave).

    >>> _mirrored(np.array([0.25, 1.25, 2.25])).tolist()
    [0.25, 0.75, 0.25]
    """
    return (1 - np.abs(np.mod(coordinate, 2) - 1)).astype(np.float32)


def _sample(texture: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples (N, 3) of ``texture`` at coordinates ``u``, ``v`` in 0..1 (N,), mirrored
    at its borders. OpenCV's remap takes maps below 32767 columns: the samples go in rows of 4096."""
    h, w = texture.shape[:2]
    rows_needed = -(-u.size // 4096)
    grid = np.zeros((2, rows_needed * 4096), np.float32)
    grid[0, : u.size], grid[1, : u.size] = u * (w - 1), v * (h - 1)
    sampled = cv2.remap(texture, grid[0].reshape(rows_needed, 4096), grid[1].reshape(rows_needed, 4096),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return sampled.reshape(-1, 3)[: u.size]


def _shade(scene: FlyingScene, which: np.ndarray, u: np.ndarray, v: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Display colour in 0..1 (N, 3): each object's photograph crop at (u, v), lit from its side."""
    colour = np.zeros((which.size, 3), np.float32)
    for index, obj in enumerate(scene.objects):
        mine = np.flatnonzero(which == index)
        if mine.size == 0:
            continue
        sampled = _sample(_texture(scene, obj, mine.size), _mirrored(u[mine] * obj.tiles), _mirrored(v[mine] * obj.tiles))
        if obj.kind == _SPHERE:
            normal = (points[mine] - obj.centre) / obj.half_sizes[0]
        else:
            normal = np.broadcast_to(np.cross(obj.axes[0], obj.axes[1]), (mine.size, 3))
        lambert = np.abs(normal @ obj.light).astype(np.float32)
        colour[mine] = sampled / np.float32(255) * (obj.brightness * (0.55 + 0.45 * lambert))[:, None]
    return colour


def render_flying_view(scene: FlyingScene, rig: Rig, camera: int, photometry: Photometry,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera ``camera`` (2 = left, 3 = right): uint8 RGB image (H, W, 3), depth (H, W) [m, 0 =
    none] and world points (H, W, 3) at the pixel centres. The image is shaded at
    :data:`SUPERSAMPLING` samples per pixel and axis, then averaged."""
    grid = PinholeGrid(rig, camera)
    t, which, _, _ = _first_hits(scene, grid.origin, grid.directions.reshape(-1, 3))
    points = grid.origin + t[:, None] * grid.directions.reshape(-1, 3)
    depth = np.where((which >= 0) & (t <= MAX_DEPTH_M), t, 0).astype(np.float32).reshape(rig.height, rig.width)
    k = SUPERSAMPLING
    offsets = (np.arange(k, dtype=np.float32) + 0.5) / k - 0.5  # sample positions inside a pixel
    cols = (np.arange(rig.width, dtype=np.float32)[:, None] + offsets[None]).reshape(-1)
    rows = (np.arange(rig.height, dtype=np.float32)[:, None] + offsets[None]).reshape(-1)
    directions = np.empty((rows.size, cols.size, 3), np.float32)
    directions[..., 0] = ((cols - np.float32(rig.cx)) / np.float32(rig.fx))[None]
    directions[..., 1] = ((rows - np.float32(rig.cy)) / np.float32(rig.fx))[:, None]
    directions[..., 2] = 1.0
    flat = directions.reshape(-1, 3)
    ft, fwhich, fu, fv = _first_hits(scene, grid.origin, flat)
    colour = _shade(scene, fwhich, fu, fv, grid.origin + np.where(np.isfinite(ft), ft, 0)[:, None] * flat)
    colour = colour.reshape(rig.height, k, rig.width, k, 3).mean(axis=(1, 3))
    return to_display(colour, photometry, rng), depth, points.reshape(rig.height, rig.width, 3).astype(np.float32)


def flying_scan(scene: FlyingScene, rig: Rig, spec: LidarSpec, rng: np.random.Generator) -> np.ndarray:
    """One LiDAR turn against the scene: float32 (N, 4) points x, y, z (Velodyne frame, metres),
    reflectance (the texture's luminance)."""
    grid = SphericalGrid(rig, spec)
    directions = grid.directions.reshape(-1, 3)
    t, which, u, v = _first_hits(scene, grid.origin.astype(np.float32), directions)
    keep = (which >= 0) & (t >= spec.min_range_m) & (t <= spec.max_range_m)
    if spec.dropout > 0:
        keep &= rng.random(keep.shape) >= spec.dropout
    points = grid.origin + t[keep, None] * directions[keep]
    reflectance = _shade(scene, which[keep], u[keep], v[keep], points) @ np.array([0.3, 0.59, 0.11], np.float32)
    ranges = t[keep]
    if spec.range_noise_m > 0:
        ranges = ranges + rng.standard_normal(ranges.shape, dtype=np.float32) * np.float32(spec.range_noise_m)
    xyz = ranges[:, None] * grid.directions_velo.reshape(-1, 3)[keep]
    return np.concatenate([xyz, np.clip(reflectance, 0, 1)[:, None]], axis=1).astype(np.float32)
