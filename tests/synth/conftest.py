"""Hand-built scenes with known geometry for the synth tests."""

from __future__ import annotations

import numpy as np
import pytest

from sdgdepth_cli.synth.camera import Photometry
from sdgdepth_cli.synth.rig import CAMERA_HEIGHT_M
from sdgdepth_cli.synth.scene import Kind, Materials, Road, Scene


def make_scene(boxes=(), cylinders=(), kind: int = Kind.CONCRETE, contrast: float = 0.3) -> Scene:
    """A scene of the ground plus ``boxes`` ``(centre, half, yaw)`` and vertical ``cylinders``
    ``(x, z, radius, height)``, all with one textured material."""
    n = 1 + len(boxes) + len(cylinders)
    kinds = np.full(n, kind, np.int32)
    kinds[0] = Kind.GROUND
    materials = Materials(
        kind=kinds,
        colour_a=np.full((n, 3), 0.5, np.float32),
        colour_b=np.full((n, 3), 0.2, np.float32),
        contrast=np.full(n, contrast, np.float32),
        scale=np.full(n, 0.5, np.float32),
        seed=np.arange(n, dtype=np.int64) * 101,
    )
    return Scene(
        ground_y=CAMERA_HEIGHT_M,
        road=Road(0.0, np.array([-1.8, CAMERA_HEIGHT_M, 0.0]), 3.5, 1, 1, 3.0),
        box_centre=np.array([b[0] for b in boxes], float).reshape(-1, 3),
        box_half=np.array([b[1] for b in boxes], float).reshape(-1, 3),
        box_yaw=np.array([b[2] for b in boxes], float),
        cyl_centre_xz=np.array([[c[0], c[1]] for c in cylinders], float).reshape(-1, 2),
        cyl_radius=np.array([c[2] for c in cylinders], float),
        cyl_y_top=np.array([CAMERA_HEIGHT_M - c[3] for c in cylinders], float),
        cyl_y_bottom=np.full(len(cylinders), CAMERA_HEIGHT_M),
        materials=materials,
        sun=np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5]),
        sky_zenith=np.array([0.25, 0.42, 0.75]),
        sky_horizon=np.array([0.75, 0.8, 0.85]),
        haze_m=400.0,
        exposure=1.0,
    )


@pytest.fixture
def neutral() -> Photometry:
    """A camera response without gain, bias or noise: both views identical where they agree."""
    return Photometry(gain=np.ones(3), bias=0.0, noise=0.0)


@pytest.fixture
def scene_of():
    """:func:`make_scene`, as a fixture (test modules here are not a package)."""
    return make_scene
