"""Scene description: primitives as arrays (:mod:`sdgdepth_cli.synth.scene_sampling` draws random ones).

A scene is a textured ground plane with a straight road, boxes (cars, vans, buildings, walls)
yawed about the vertical axis, vertical cylinders (poles) and sky (everything a ray misses).
Coordinates are the world = rectified camera 0 frame of :mod:`sdgdepth_cli.synth.rig`: x right,
y down, z forward, metres; the ground is the plane ``y = ground_y``.

Primitive ids index the per-primitive material arrays: 0 = ground, ``1..B`` = boxes,
``B+1..B+C`` = cylinders.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class Kind:
    """Texture kinds (values of :attr:`Materials.kind`)."""

    GROUND, FACADE, BRICK, CONCRETE, PAINT, GLASS, METAL = range(7)


@dataclass(frozen=True)
class Materials:
    """Per-primitive surface parameters, each indexed by primitive id.

    ``colour_a``/``colour_b`` (P, 3): linear RGB in [0, 1], base and secondary colour (mortar,
    windows, ...); ``contrast`` (P,): noise amplitude (near 0 = weakly textured); ``scale`` (P,):
    size of the pattern's cell in metres (floor height, brick length, noise cell);
    ``seed`` (P,): decorrelates the noise of different primitives.
    """

    kind: np.ndarray
    colour_a: np.ndarray
    colour_b: np.ndarray
    contrast: np.ndarray
    scale: np.ndarray
    seed: np.ndarray


@dataclass(frozen=True)
class Road:
    """A straight road on the ground: frame ``origin + s * forward + l * right`` (metres).

    Lane boundaries lie at ``l = k * lane_width`` for ``-lanes_left <= k <= lanes_right``; the
    camera (world origin) drives in the lane ``0 <= l < lane_width``.
    """

    yaw: float
    origin: np.ndarray  # (3,) world point at s = 0, l = 0 on the ground
    lane_width: float
    lanes_left: int
    lanes_right: int
    sidewalk_width: float

    @property
    def forward(self) -> np.ndarray:
        return np.array([np.sin(self.yaw), 0.0, np.cos(self.yaw)])

    @property
    def right(self) -> np.ndarray:
        return np.array([np.cos(self.yaw), 0.0, -np.sin(self.yaw)])

    @property
    def left_edge(self) -> float:
        return -self.lanes_left * self.lane_width

    @property
    def right_edge(self) -> float:
        return self.lanes_right * self.lane_width

    def to_world(self, s: float, l: float) -> np.ndarray:
        """World ground point (3,) at road coordinates (s, l)."""
        return self.origin + s * self.forward + l * self.right

    def to_road(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Road coordinates (s, l) of world points ``(..., 3)``."""
        x = points[..., 0] - points.dtype.type(self.origin[0])
        z = points[..., 2] - points.dtype.type(self.origin[2])
        c, s = points.dtype.type(np.cos(self.yaw)), points.dtype.type(np.sin(self.yaw))
        return x * s + z * c, x * c - z * s


@dataclass(frozen=True)
class Scene:
    """All primitives of one frame plus lighting; see the module docstring for frames and ids."""

    ground_y: float
    road: Road
    box_centre: np.ndarray  # (B, 3)
    box_half: np.ndarray  # (B, 3) half extents along the box's own axes
    box_yaw: np.ndarray  # (B,) radians about y, see raycast.to_box_frame
    cyl_centre_xz: np.ndarray  # (C, 2)
    cyl_radius: np.ndarray  # (C,)
    cyl_y_top: np.ndarray  # (C,) smaller y = higher
    cyl_y_bottom: np.ndarray  # (C,)
    materials: Materials
    sun: np.ndarray  # (3,) unit vector towards the sun
    sky_zenith: np.ndarray  # (3,) linear RGB
    sky_horizon: np.ndarray  # (3,)
    haze_m: float  # distance over which colours fade 63 % towards the horizon colour
    exposure: float
    labels: list[str] = field(default_factory=list)  # one per primitive, for inspection
    kind: str = "driving"  # the scene kind it was sampled as, see SCENE_KINDS

    GROUND = 0

    @property
    def n_boxes(self) -> int:
        return len(self.box_yaw)

    @property
    def n_cylinders(self) -> int:
        return len(self.cyl_radius)

    def box_id(self, b: int) -> int:
        return 1 + b

    def cylinder_id(self, c: int) -> int:
        return 1 + self.n_boxes + c

    def box_corners(self, b: int) -> np.ndarray:
        """The 8 world corners (8, 3) of box ``b``."""
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        local = signs * self.box_half[b]
        c, s = np.cos(self.box_yaw[b]), np.sin(self.box_yaw[b])
        rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return self.box_centre[b] + local @ rot.T

    def cylinder_corners(self, c: int) -> np.ndarray:
        """The 8 world corners (8, 3) of the axis-aligned box around cylinder ``c``."""
        (x, z), r = self.cyl_centre_xz[c], self.cyl_radius[c]
        ys = (self.cyl_y_top[c], self.cyl_y_bottom[c])
        return np.array([[x + i * r, y, z + k * r] for i in (-1, 1) for y in ys for k in (-1, 1)])


# --- random scenes ---------------------------------------------------------------------------
