"""Scene sampling by kind: driving scenes as before, close-range scenes within their ranges."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from sdgdepth_cli.cli.synth import SCENE_CHOICES
from sdgdepth_cli.synth.frame import FRAME_KINDS, frame_rng, render_frame
from sdgdepth_cli.synth.rig import KITTI_WIDTH, Rig
from sdgdepth_cli.synth.scene import Scene
from sdgdepth_cli.synth.scene_sampling import CLOSE_OBJECT_RANGE_M, CLOSE_WALL_RANGE_M, sample_scene

# Fingerprints of frames (seed, index)'s driving scenes, recorded before close-range scenes were
# added: driving runs must stay the same scenes.
DRIVING_FINGERPRINTS = {(0, 0): "c8a4ae683e08e13a", (7, 3): "fd2796695d894351", (123, 41): "3946322bb8ec8d02"}
OBJECTS = ("crate", "pillar", "person")


def _fingerprint(scene: Scene) -> str:
    """A digest of every number and label of a scene (rounded to 1e-9 against libm ulps)."""
    digest = hashlib.sha256()
    for part in (scene, scene.materials, scene.road):
        for f in dataclasses.fields(part):
            value = getattr(part, f.name)
            if isinstance(value, (np.ndarray, float, int)) and not isinstance(value, bool):
                digest.update(f.name.encode())
                digest.update(np.round(np.asarray(value, np.float64), 9).tobytes())
    digest.update("|".join(scene.labels).encode())
    return digest.hexdigest()[:16]


def _box_distance(scene: Scene, b: int) -> float:
    """Distance from the camera (world origin) to box ``b``."""
    c, s = np.cos(scene.box_yaw[b]), np.sin(scene.box_yaw[b])
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    local = rot.T @ -scene.box_centre[b]
    return float(np.linalg.norm(np.maximum(np.abs(local) - scene.box_half[b], 0.0)))


@pytest.mark.parametrize(("seed", "index"), sorted(DRIVING_FINGERPRINTS))
def test_driving_scenes_are_unchanged(seed: int, index: int) -> None:
    default = sample_scene(frame_rng(seed, index))
    assert default.kind == "driving"
    assert _fingerprint(default) == DRIVING_FINGERPRINTS[seed, index]
    assert _fingerprint(sample_scene(frame_rng(seed, index), kind="driving")) == DRIVING_FINGERPRINTS[seed, index]


def test_close_range_objects_and_walls_lie_within_their_ranges() -> None:
    near, far = CLOSE_OBJECT_RANGE_M
    weak = fine = 0
    for index in range(40):
        scene = sample_scene(frame_rng(5, index), kind="close-range")
        assert scene.kind == "close-range"
        labels = scene.labels[1:]
        assert sum(label in OBJECTS for label in labels) >= 2 and "wall" in labels
        for b in range(scene.n_boxes):
            corners = scene.box_corners(b)
            assert np.isclose(corners[:, 1].max(), scene.ground_y)  # standing on the ground
            if labels[b] == "wall":
                assert CLOSE_WALL_RANGE_M[0] - 0.01 <= _box_distance(scene, b) <= CLOSE_WALL_RANGE_M[1]
            else:
                assert near - 1e-9 <= corners[:, 2].min() <= far
        for c in range(scene.n_cylinders):
            (x, z), r = scene.cyl_centre_xz[c], scene.cyl_radius[c]
            assert near - 1e-9 <= z - r <= far and abs(x) < z  # ahead, within the field of view
            assert scene.cyl_y_bottom[c] == scene.ground_y
        objects = [scene.box_id(b) for b in range(scene.n_boxes) if labels[b] != "wall"] + [
            scene.cylinder_id(c) for c in range(scene.n_cylinders)]
        contrast, cell = scene.materials.contrast[objects], scene.materials.scale[objects]
        weak += int(np.sum(contrast < 0.05))
        fine += int(np.sum((contrast >= 0.25) & (cell <= 0.2)))
    assert weak >= 20 and fine >= 20  # both weakly and finely textured objects are common


def test_mixed_draws_both_kinds_from_the_frame_seed() -> None:
    kinds = [sample_scene(frame_rng(1, index), kind="mixed").kind for index in range(16)]
    assert set(kinds) == {"driving", "close-range"}
    assert kinds == [sample_scene(frame_rng(1, index), kind="mixed").kind for index in range(16)]


def test_unknown_kind_is_refused_and_the_cli_offers_every_kind() -> None:
    with pytest.raises(ValueError, match="unknown scene kind"):
        sample_scene(frame_rng(0, 0), kind="indoor")
    assert SCENE_CHOICES == FRAME_KINDS


def test_a_close_range_frame_has_large_disparities_and_is_deterministic() -> None:
    rig = Rig(width=320, height=96)
    frame = render_frame(2, 0, rig, scenes="close-range")
    depth = frame.depth_left[frame.depth_left > 0]
    disparity_1242 = rig.fx * rig.baseline / depth * KITTI_WIDTH / rig.width
    assert disparity_1242.max() > 100
    again = render_frame(2, 0, rig, scenes="close-range")
    assert np.array_equal(frame.depth_left, again.depth_left) and np.array_equal(frame.left, again.left)
    assert np.array_equal(frame.points, again.points)
    assert not np.array_equal(frame.depth_left, render_frame(2, 0, rig).depth_left)
