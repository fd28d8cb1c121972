"""Surface coordinates, normals and lighting of hit points; sky and haze for the cameras.

Surface coordinates ``(u, v)`` are metres on the object: along a box face's horizontal edge and
height above the ground for walls (so windows and bricks line up with floors), both horizontal
axes on box tops, arc length and height on poles. The ground is laid out in road coordinates
by :mod:`sdgdepth_cli.synth.textures` itself.
"""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.synth.scene import Scene
from sdgdepth_cli.synth.textures import fbm


def surface(scene: Scene, prim: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(u, v, normal)`` of hit points: u, v (n,) metres, outward unit normal (n, 3) world."""
    n = prim.size
    u = np.zeros(n, np.float32)
    v = np.zeros(n, np.float32)
    normal = np.zeros((n, 3), np.float32)
    normal[:, 1] = -1.0  # ground: up
    height = np.float32(scene.ground_y) - points[:, 1]

    is_box = (prim >= 1) & (prim <= scene.n_boxes)
    if np.any(is_box):
        b = prim[is_box] - 1
        c = np.cos(scene.box_yaw[b]).astype(np.float32)
        s = np.sin(scene.box_yaw[b]).astype(np.float32)
        rel = points[is_box] - scene.box_centre[b].astype(np.float32)
        local = np.stack([c * rel[:, 0] - s * rel[:, 2], rel[:, 1], s * rel[:, 0] + c * rel[:, 2]], 1)
        half = scene.box_half[b].astype(np.float32)
        axis = np.argmax(np.abs(local) / half, axis=1)
        rows = np.arange(b.size)
        sign = np.sign(local[rows, axis]).astype(np.float32)
        n_local = np.zeros_like(local)
        n_local[rows, axis] = sign
        normal[is_box] = np.stack([c * n_local[:, 0] + s * n_local[:, 2], n_local[:, 1],
                                   -s * n_local[:, 0] + c * n_local[:, 2]], 1)
        face_shift = (axis * 2 + (sign > 0)).astype(np.float32) * 37.0  # decorrelate faces
        side_u = np.where(axis == 0, local[:, 2] + half[:, 2], local[:, 0] + half[:, 0])
        u[is_box] = np.where(axis == 1, local[:, 0], side_u) + face_shift
        v[is_box] = np.where(axis == 1, local[:, 2], height[is_box])

    is_cyl = prim > scene.n_boxes
    if np.any(is_cyl):
        k = prim[is_cyl] - 1 - scene.n_boxes
        dx = points[is_cyl, 0] - scene.cyl_centre_xz[k, 0].astype(np.float32)
        dz = points[is_cyl, 2] - scene.cyl_centre_xz[k, 1].astype(np.float32)
        angle = np.arctan2(dz, dx)
        u[is_cyl] = angle * scene.cyl_radius[k].astype(np.float32)
        v[is_cyl] = height[is_cyl]
        normal[is_cyl] = np.stack([np.cos(angle), np.zeros_like(angle), np.sin(angle)], 1)
    return u, v, normal


def sun_facing(scene: Scene, normal: np.ndarray) -> np.ndarray:
    """Cosine (n,) between surface normals (n, 3) and the sun direction, 0 where facing away."""
    sx, sy, sz = (np.float32(c) for c in scene.sun)
    return np.maximum(normal[:, 0] * sx + normal[:, 1] * sy + normal[:, 2] * sz, np.float32(0))


def light(scene: Scene, albedo: np.ndarray, normal: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Lambertian sun (``sun`` (n,): :func:`sun_facing`, 0 in shadow) plus sky ambient, brighter
    on up-facing surfaces: linear RGB (n, 3)."""
    ambient = 0.3 + 0.15 * np.clip(-normal[:, 1], 0.0, 1.0)
    return albedo * (ambient + 0.85 * sun)[:, None]


def sky(scene: Scene, directions: np.ndarray) -> np.ndarray:
    """Sky colour (n, 3) for ray directions (n, 3): a horizon-to-zenith gradient with clouds.

    It depends on the direction only (the sky is infinitely far), so both views agree on it
    at zero disparity.
    """
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    elevation = np.arcsin(np.clip(-d[:, 1], -1.0, 1.0))
    mix = np.clip(elevation / 0.6, 0.0, 1.0) ** 0.6
    colour = scene.sky_horizon * (1 - mix[:, None]) + scene.sky_zenith * mix[:, None]
    azimuth = np.arctan2(d[:, 0], d[:, 2])
    seed = np.full(d.shape[0], int(scene.materials.seed[0]) + 99, np.int64)
    clouds = fbm(azimuth * 40.0, elevation * 90.0, 12.0, seed, np.full(d.shape[0], 0.1, np.float32), 4)
    cover = np.clip((clouds - 0.5) * 4.0, 0.0, 1.0)[:, None] * np.float32(0.8)
    return (colour * (1 - cover) + np.float32(0.9) * cover).astype(np.float32)


def haze(scene: Scene, colour: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Fade colours (n, 3) towards the horizon colour with distance (n,) metres."""
    fog = (1.0 - np.exp(-distance / scene.haze_m)).astype(np.float32)[:, None]
    return colour * (1 - fog) + scene.sky_horizon.astype(np.float32) * fog
