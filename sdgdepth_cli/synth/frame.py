"""One synthetic frame: scene, both camera views, the LiDAR scan and semi-dense ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdgdepth_cli.synth.camera import Photometry, View, render_view
from sdgdepth_cli.synth.lidar import LidarSpec, coverage, scan
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.scene import Scene, sample_scene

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
    scene: Scene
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


def semidense(view: View, rig: Rig, spec: LidarSpec, rng: np.random.Generator,
              keep: float = SEMIDENSE_KEEP) -> np.ndarray:
    """Semi-dense ground truth in the manner of KITTI's (accumulated scans checked against
    stereo): the exact rendered depth where the LiDAR's field of view and range cover the
    surface, randomly thinned to ``keep``; 0 elsewhere (sky, above the top beam, too far)."""
    covered = view.depth > 0
    covered[covered] = coverage(view.points[covered], rig, spec)
    covered &= rng.random(view.depth.shape) < keep
    return np.where(covered, view.depth, np.float32(0)).astype(np.float32)


def render_frame(seed: int, index: int, rig: Rig, spec: LidarSpec | None = None,
                 scenes: str = "driving") -> SynthFrame:
    """Render frame ``index`` of run ``seed`` with a scene of kind ``scenes`` (see
    :data:`~sdgdepth_cli.synth.scene.SCENE_KINDS`); the same arguments always give the same frame."""
    spec = spec or LidarSpec()
    rng = frame_rng(seed, index)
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
        semidense_left=semidense(left, rig, spec, rng),
        semidense_right=semidense(right, rig, spec, rng),
        points=points,
    )
