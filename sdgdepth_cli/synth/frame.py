"""One synthetic frame: scene, both camera views, the LiDAR scan and semi-dense ground truth."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdgdepth_cli.synth.camera import Photometry, render_view
from sdgdepth_cli.synth.flying import FlyingScene, flying_scan, render_flying_view, sample_flying_scene
from sdgdepth_cli.synth.lidar import LidarSpec, coverage, scan
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.scene import Scene
from sdgdepth_cli.synth.scene_sampling import SCENE_KINDS, sample_scene

FRAME_KINDS = (*SCENE_KINDS, "flying")
"""What ``render_frame`` renders: the ray-traced scene kinds, and flying objects over photographs."""
SEMIDENSE_KEEP = 0.35  # fraction of LiDAR-covered pixels kept: ~20 % of the image, like KITTI


@dataclass
class SynthFrame:
    """Everything written for one frame.

    ``left``/``right`` (H, W, 3) uint8 RGB; ``depth_left``/``depth_right`` (H, W) float32 dense
    depth of each view in metres (0 = sky or beyond 250 m); ``semidense_left``/``_right`` the
    same masked like KITTI's depth-completion ground truth (see :func:`semidense`);
    ``points`` (N, 4) float32 Velodyne x, y, z, reflectance.
    """

    seed: int
    index: int
    scene: Scene | FlyingScene
    left: np.ndarray
    right: np.ndarray
    depth_left: np.ndarray
    depth_right: np.ndarray
    semidense_left: np.ndarray
    semidense_right: np.ndarray
    points: np.ndarray


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of frame ``index`` of run ``seed``: frames are independent of each other,
    so the first N frames of a run do not depend on how many frames it has."""
    return np.random.default_rng([seed, index])


def semidense(depth: np.ndarray, points: np.ndarray, rig: Rig, spec: LidarSpec, rng: np.random.Generator,
              keep: float = SEMIDENSE_KEEP) -> np.ndarray:
    """Semi-dense ground truth in the manner of KITTI's (accumulated scans checked against
    stereo): a view's exact ``depth`` (H, W) where the LiDAR's field of view and range cover the
    surface at its world ``points`` (H, W, 3), randomly thinned to ``keep``; 0 elsewhere (sky,
    above the top beam, too far)."""
    covered = depth > 0
    covered[covered] = coverage(points[covered], rig, spec)
    covered &= rng.random(depth.shape) < keep
    return np.where(covered, depth, np.float32(0)).astype(np.float32)


def render_frame(seed: int, index: int, rig: Rig, spec: LidarSpec | None = None,
                 scenes: str = "driving", photos: tuple[Path, ...] = ()) -> SynthFrame:
    """Render frame ``index`` of run ``seed`` with a scene of kind ``scenes`` (see
    :data:`~sdgdepth_cli.synth.scene_sampling.SCENE_KINDS`, or ``flying``: objects textured with
    ``photos``, :mod:`~sdgdepth_cli.synth.flying`); the same arguments always give the same frame."""
    spec = spec or LidarSpec()
    rng = frame_rng(seed, index)
    if scenes == "flying":
        if not photos:
            raise ValueError("flying scenes need photographs to texture their objects")
        flying = sample_flying_scene(rng, rig, photos)
        photometry_left, photometry_right = Photometry.sample(rng), Photometry.sample(rng)
        left, depth_left, points_left = render_flying_view(flying, rig, 2, photometry_left, rng)
        right, depth_right, points_right = render_flying_view(flying, rig, 3, photometry_right, rng)
        return SynthFrame(seed=seed, index=index, scene=flying, left=left, right=right, depth_left=depth_left,
                          depth_right=depth_right, semidense_left=semidense(depth_left, points_left, rig, spec, rng),
                          semidense_right=semidense(depth_right, points_right, rig, spec, rng),
                          points=flying_scan(flying, rig, spec, rng))
    scene = sample_scene(rng, kind=scenes)
    photometry_left, photometry_right = Photometry.sample(rng), Photometry.sample(rng)
    left = render_view(scene, rig, 2, photometry_left, rng)
    right = render_view(scene, rig, 3, photometry_right, rng)
    points = scan(scene, rig, spec, rng)
    return SynthFrame(
        seed=seed,
        index=index,
        scene=scene,
        left=left.image,
        right=right.image,
        depth_left=left.depth,
        depth_right=right.depth,
        semidense_left=semidense(left.depth, left.points, rig, spec, rng),
        semidense_right=semidense(right.depth, right.points, rig, spec, rng),
        points=points,
    )
