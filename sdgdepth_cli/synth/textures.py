"""Procedural textures: albedo as a function of surface coordinates fixed on each object.

Because a texture depends only on where a ray hits an object (never on the camera), both views
see the same surface pattern, which is what makes stereo matching meaningful. Patterns fade to
their mean where one pixel covers more than a pattern cell (``footprint``, metres per pixel on
the surface), a cheap substitute for the area integration a real lens does; without it far
textures alias into view-dependent noise.

Noise is value noise: bilinear interpolation of a fixed random lattice, sampled with
``cv2.remap`` (OpenCV's bilinear lookup with wrap-around is several times faster than the same
gather written in numpy).
"""

from __future__ import annotations

import cv2
import numpy as np

from sdgdepth_cli.synth.scene import Kind, Road, Scene

_LATTICE = 256
_TABLE = np.random.default_rng(20110926).random((_LATTICE, _LATTICE), dtype=np.float32)
_ROW = 4096  # cv2.remap wants maps below 32767 per side: 1-D batches become rows of this length


def _wrap(x: np.ndarray, period: float | np.ndarray) -> np.ndarray:
    """``x mod period`` in [0, period) via floor (numpy's float ``mod`` is much slower)."""
    period = np.asarray(period, np.float32)
    return x - np.floor(x / period) * period


def _remap(table: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinearly sample ``table`` at lattice coordinates (u, v) ``(n,)`` float32, wrapping."""
    n = u.size
    rows = max(1, -(-n // _ROW))
    maps = np.zeros((2, rows * _ROW), np.float32)
    maps[0, :n] = _wrap(u, _LATTICE)
    maps[1, :n] = _wrap(v, _LATTICE)
    out = cv2.remap(table, maps[0].reshape(rows, _ROW), maps[1].reshape(rows, _ROW),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1)[:n]


def _offset(seed: np.ndarray) -> np.ndarray:
    """Lattice offset (..., 2) float32 per integer seed, so primitives get unrelated noise."""
    mixed = (np.asarray(seed, np.int64) * 7919) % 62951
    return np.stack([(mixed % 251) + 0.37, (mixed // 251) + 0.61], axis=-1).astype(np.float32)


def fbm(u: np.ndarray, v: np.ndarray, cell: np.ndarray | float, seed: np.ndarray | int,
        footprint: np.ndarray, octaves: int = 4) -> np.ndarray:
    """Fractal value noise in [0, 1] (mean 0.5) at surface coordinates ``u, v`` (n,) metres.

    ``cell`` is the largest noise cell in metres; each octave halves it and weighs half as much.
    Octaves whose cell is below ~1.5 pixels' ``footprint`` fade to their mean. ``seed``: one
    integer, or one per sample.
    """
    total = np.zeros(u.shape, np.float32)
    weight_sum = 0.0
    freq = np.float32(1.0) / np.asarray(cell, np.float32)
    offset = _offset(seed)
    du, dv = offset[..., 0], offset[..., 1]
    weight = 1.0
    for k in range(octaves):
        fade = np.clip(2.0 - 1.5 * footprint * freq, 0.0, 1.0).astype(np.float32)
        if np.any(fade > 0):
            shift = np.float32(41.3 * k)
            sample = _remap(_TABLE, (u + du) * freq + shift, (v + dv) * freq - shift)
            total += np.float32(weight) * (0.5 + fade * (sample - 0.5))
        else:
            total += np.float32(weight * 0.5)
        weight_sum += weight
        freq = freq * np.float32(2.0)
        weight *= 0.5
    return total / np.float32(weight_sum)


def _cell_random(i: np.ndarray, j: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """One random value in [0, 1) per integer cell (i, j) (n,), e.g. per brick or per window."""
    offset = _offset(seed + 17).astype(np.int64)
    ii = (i + offset[..., 0]) % _LATTICE
    jj = (j + offset[..., 1]) % _LATTICE
    return _TABLE[jj, ii]


def _lines(coord: np.ndarray, period: float | np.ndarray, width: float, footprint: np.ndarray) -> np.ndarray:
    """Coverage in [0, 1] of lines ``width`` m wide every ``period`` m along ``coord``; where a
    pixel is wider than the line the coverage fades to the line's area fraction."""
    phase = _wrap(coord, period)
    dist = np.minimum(phase, period - phase)
    sharp = (dist < width / 2).astype(np.float32)
    mean = np.float32(width) / np.asarray(period, np.float32)
    fade = np.clip(1.5 - footprint / width, 0.0, 1.0).astype(np.float32)
    return mean + fade * (sharp - mean)


def _ground(road: Road, mat: dict, s: np.ndarray, l: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Asphalt with lane markings, a kerb, paved sidewalks and grass/dirt verges; ``mat`` holds
    the ground's scalar parameters, ``s, l`` (n,) are road coordinates."""
    seed = mat["seed"]
    grain = fbm(s, l, 0.4, seed, fp, octaves=5)
    patches = fbm(s, l, 6.0, seed + 1, fp, octaves=2)
    asphalt = mat["colour_a"] * (1.0 + mat["contrast"] * (2.0 * grain - 1.0)[:, None]
                                 + 0.25 * (patches - 0.5)[:, None])
    lane = road.lane_width
    boundary = np.round(l / lane)
    interior = (boundary > -road.lanes_left) & (boundary < road.lanes_right)
    dashed = _lines(l, lane, 0.15, fp) * (_wrap(s, 12.0) < 4.0) * interior
    edge_lines = (_lines(l - road.left_edge - 0.3, 1e6, 0.15, fp)
                  + _lines(l - road.right_edge + 0.3, 1e6, 0.15, fp))
    paint = np.clip(dashed + edge_lines, 0.0, 1.0)[:, None]
    colour = asphalt * (1 - paint) + np.float32(0.75) * paint

    outside = np.where(l < road.left_edge, road.left_edge - l, l - road.right_edge)
    kerb = (outside >= 0) & (outside < 0.25)
    walk = (outside >= 0.25) & (outside < road.sidewalk_width)
    verge = outside >= road.sidewalk_width
    tiles = 1.0 - 0.5 * np.maximum(_lines(s, 0.6, 0.02, fp), _lines(outside, 0.6, 0.02, fp))
    slab = 0.5 + 0.1 * (fbm(s, l, 0.15, seed + 2, fp, 3) - 0.5)
    colour[kerb] = (0.55 + 0.1 * grain[kerb])[:, None]
    colour[walk] = (slab[walk] * tiles[walk])[:, None] * np.array([1.0, 0.98, 0.94], np.float32)
    grass = fbm(s[verge], l[verge], 0.25, seed + 3, fp[verge], octaves=5)
    dirt = fbm(s[verge], l[verge], 5.0, seed + 4, fp[verge], octaves=2)
    mix = np.clip((dirt - 0.35) * 3.0, 0.0, 1.0)[:, None]
    colour[verge] = (mat["colour_b"] * (1 - mix) + np.array([0.35, 0.28, 0.2]) * mix) * (
        0.5 + grass[:, None])
    return colour


def _facade(mat: dict, u: np.ndarray, v: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Plaster (noise of ``contrast``) with a grid of windows: ``scale`` m per floor."""
    seed, floor = mat["seed"], mat["scale"]
    plaster = fbm(u, v, 1.5, seed, fp, octaves=5)
    colour = mat["colour_a"] * (1.0 + mat["contrast"][:, None] * (2.0 * plaster - 1.0)[:, None])
    bay = floor * 1.1
    iu, iv = np.floor(u / bay), np.floor(v / floor)
    fu, fv = u / bay - iu, v / floor - iv
    window = (fu > 0.25) & (fu < 0.75) & (fv > 0.3) & (fv < 0.8) & (iv >= 0)
    coverage = window.astype(np.float32)
    mean = np.float32(0.25)  # window area fraction
    coverage = mean + np.clip(1.5 - 2.0 * fp / (0.5 * bay), 0, 1) * (coverage - mean)
    glass = mat["colour_b"] * (0.6 + 0.8 * _cell_random(iu.astype(np.int64), iv.astype(np.int64), seed))[:, None]
    return colour * (1 - coverage[:, None]) + glass * coverage[:, None]


def _brick(mat: dict, u: np.ndarray, v: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Running-bond bricks ``scale`` m long, a third as high, light mortar joints."""
    seed, length = mat["seed"], mat["scale"]
    height = length / 3.0
    row = np.floor(v / height)
    shifted = u / length + 0.5 * _wrap(row, 2.0)
    column = np.floor(shifted)
    tone = _cell_random(column.astype(np.int64), row.astype(np.int64), seed)
    brick = mat["colour_a"] * (1.0 + mat["contrast"][:, None] * (2.0 * tone - 1.0)[:, None])
    mortar = np.maximum(_lines(v, height, 0.012, fp), _lines(shifted * length, length, 0.012, fp))
    return brick * (1 - mortar[:, None]) + mat["colour_b"] * mortar[:, None]


def _noisy(mat: dict, u: np.ndarray, v: np.ndarray, fp: np.ndarray, stretch: float = 1.0) -> np.ndarray:
    """Base colour modulated by fractal noise of amplitude ``contrast`` (concrete, paint, metal)."""
    noise = fbm(u, v * stretch, mat["scale"], mat["seed"], fp, octaves=5)
    return mat["colour_a"] * (1.0 + mat["contrast"][:, None] * (2.0 * noise - 1.0)[:, None])


def _glass(mat: dict, u: np.ndarray, v: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Dark car windows with soft, large reflections."""
    return _noisy(mat, u, v, fp) * (1.0 + 2.0 * fbm(u, v, 2.0, mat["seed"], fp, 2)[:, None])


def albedo(scene: Scene, prim: np.ndarray, u: np.ndarray, v: np.ndarray,
           footprint: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Linear RGB albedo (n, 3) float32 of surface samples.

    ``prim`` (n,) primitive ids (no misses), ``u, v`` (n,) surface coordinates in metres (see
    :mod:`sdgdepth_cli.synth.shading`), ``footprint`` (n,) metres per pixel, ``points`` (n, 3)
    world hit points (the ground's pattern is laid out in road coordinates).
    """
    m = scene.materials
    kinds = m.kind[prim]
    out = np.zeros((prim.size, 3), np.float32)
    for kind in np.flatnonzero(np.bincount(kinds)):
        sel = kinds == kind
        # The ground is one primitive: its parameters broadcast as scalars (no per-pixel gather).
        p = scene.GROUND if kind == Kind.GROUND else prim[sel]
        mat = {"seed": m.seed[p], "colour_a": m.colour_a[p], "colour_b": m.colour_b[p],
               "contrast": m.contrast[p], "scale": m.scale[p]}
        fp = footprint[sel]
        if kind == Kind.GROUND:
            s, l = scene.road.to_road(points[sel])
            out[sel] = _ground(scene.road, mat, s, l, fp)
        elif kind == Kind.FACADE:
            out[sel] = _facade(mat, u[sel], v[sel], fp)
        elif kind == Kind.BRICK:
            out[sel] = _brick(mat, u[sel], v[sel], fp)
        elif kind == Kind.GLASS:
            out[sel] = _glass(mat, u[sel], v[sel], fp)
        elif kind == Kind.METAL:
            out[sel] = _noisy(mat, u[sel], v[sel], fp, stretch=0.1)
        else:  # concrete walls, car paint
            out[sel] = _noisy(mat, u[sel], v[sel], fp)
    return np.clip(out, 0.0, 1.0)
