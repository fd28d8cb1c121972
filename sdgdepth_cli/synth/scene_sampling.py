"""Random scenes from a generator: :func:`sample_scene` draws one of :data:`SCENE_KINDS`, driving
streets or close-range yards (walls, crates, pillars and people 1.8-8 m away: disparities up to
~210 px on KITTI's rig), as a :class:`~sdgdepth_cli.synth.scene.Scene`."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.synth.rig import CAMERA_HEIGHT_M
from sdgdepth_cli.synth.scene import Kind, Materials, Road, Scene

_PLASTER = np.array([[0.55, 0.50, 0.42], [0.60, 0.58, 0.55], [0.45, 0.40, 0.36], [0.62, 0.52, 0.40],
                     [0.40, 0.42, 0.44], [0.55, 0.35, 0.28]])
_BRICK = np.array([[0.42, 0.18, 0.12], [0.50, 0.28, 0.18], [0.35, 0.22, 0.18], [0.55, 0.45, 0.35]])
_PAINT = np.array([[0.80, 0.80, 0.80], [0.05, 0.05, 0.06], [0.45, 0.46, 0.48], [0.50, 0.05, 0.04],
                   [0.06, 0.12, 0.40], [0.20, 0.22, 0.25], [0.60, 0.55, 0.40], [0.10, 0.28, 0.12]])


class _Builder:
    """Accumulates primitives and their materials while a scene is sampled."""

    def __init__(self, rng: np.random.Generator, road: Road, ground_y: float) -> None:
        self.rng, self.road, self.ground_y = rng, road, ground_y
        self.boxes: list[tuple[np.ndarray, np.ndarray, float]] = []
        self.cylinders: list[tuple[np.ndarray, float, float]] = []
        self.box_mats: list[tuple] = []
        self.cyl_mats: list[tuple] = []
        self.box_labels: list[str] = []
        self.cyl_labels: list[str] = []

    def box(self, s: float, l: float, length: float, width: float, height: float, lift: float,
            yaw_jitter: float, material: tuple, label: str) -> None:
        """A box standing ``lift`` m above the ground, centred on road point (s, l)."""
        foot = self.road.to_world(s, l)
        centre = np.array([foot[0], self.ground_y - lift - height / 2, foot[2]])
        half = np.array([width / 2, height / 2, length / 2])
        self.boxes.append((centre, half, self.road.yaw + yaw_jitter))
        self.box_mats.append(material)
        self.box_labels.append(label)

    def pole(self, s: float, l: float, radius: float, height: float, material: tuple,
             label: str = "pole") -> None:
        """A vertical cylinder standing on the ground at road point (s, l)."""
        foot = self.road.to_world(s, l)
        self.cylinders.append((np.array([foot[0], foot[2]]), radius, height))
        self.cyl_mats.append(material)
        self.cyl_labels.append(label)


def _material(kind: int, a, b, contrast: float, scale: float, seed: int) -> tuple:
    return (kind, np.asarray(a, float), np.asarray(b, float), contrast, scale, seed)


def _jitter(rng: np.random.Generator, colour: np.ndarray, amount: float = 0.06) -> np.ndarray:
    return np.clip(colour * (1 + rng.uniform(-amount, amount, 3)), 0.0, 1.0)


def _side_of_street(builder: _Builder, side: int) -> None:
    """Buildings, walls and gaps along one side (``side`` = -1 left, +1 right), s in -40..160 m."""
    rng, road = builder.rng, builder.road
    edge = road.right_edge if side > 0 else road.left_edge
    front = edge + side * (road.sidewalk_width + rng.uniform(0.0, 5.0))
    open_side = rng.random() < 0.15  # fields: long views of ground and sky
    s = rng.uniform(-45.0, -30.0)
    while s < 160.0:
        length = rng.uniform(8.0, 30.0)
        gap = rng.uniform(0.0, 14.0) if rng.random() < 0.6 else 0.0
        setback = rng.uniform(0.0, 3.0)
        if not open_side:
            depth = rng.uniform(8.0, 20.0)
            height = rng.uniform(4.0, 24.0)
            seed = int(rng.integers(1 << 20))
            if rng.random() < 0.35:
                mat = _material(Kind.BRICK, _jitter(rng, _BRICK[rng.integers(len(_BRICK))]),
                                [0.62, 0.60, 0.56], rng.uniform(0.15, 0.35), rng.uniform(0.22, 0.3), seed)
            else:
                weak = rng.random() < 0.3  # weakly textured plaster: hard for stereo
                mat = _material(Kind.FACADE, _jitter(rng, _PLASTER[rng.integers(len(_PLASTER))]),
                                _jitter(rng, np.array([0.06, 0.08, 0.11]), 0.3),
                                rng.uniform(0.01, 0.04) if weak else rng.uniform(0.08, 0.25),
                                rng.uniform(2.8, 3.6), seed)
            l_centre = front + side * (setback + depth / 2)
            builder.box(s + length / 2, l_centre, length, depth, height, 0.0, rng.normal(0, 0.02),
                        mat, "building")
        if gap > 2.0 and rng.random() < 0.5:  # a wall or fence in the gap
            weak = rng.random() < 0.4
            grey = rng.uniform(0.3, 0.6)
            mat = _material(Kind.CONCRETE, _jitter(rng, np.array([grey, grey * 0.98, grey * 0.93])),
                            [0.2, 0.2, 0.2], rng.uniform(0.005, 0.02) if weak else rng.uniform(0.1, 0.3),
                            rng.uniform(1.5, 3.0), int(rng.integers(1 << 20)))
            builder.box(s + length + gap / 2, front + side * 0.3, gap, 0.3, rng.uniform(1.0, 2.6),
                        0.0, 0.0, mat, "wall")
        s += length + gap
    # poles along the kerb
    s = rng.uniform(-40.0, -20.0)
    while s < 120.0:
        s += rng.uniform(10.0, 30.0)
        grey = rng.uniform(0.25, 0.55)
        mat = _material(Kind.METAL, [grey, grey, grey * 1.05], [0.1, 0.1, 0.1], 0.25, 0.5,
                        int(rng.integers(1 << 20)))
        builder.pole(s, edge + side * rng.uniform(0.2, 0.35), rng.uniform(0.06, 0.2),
                     rng.uniform(3.0, 9.0), mat)


def _car(builder: _Builder, s: float, l: float) -> None:
    """A car (body + cabin) or, sometimes, a van/truck, centred on road point (s, l)."""
    rng = builder.rng
    paint = _jitter(rng, _PAINT[rng.integers(len(_PAINT))], 0.1)
    seed = int(rng.integers(1 << 20))
    body = _material(Kind.PAINT, paint, paint * 0.5, rng.uniform(0.01, 0.05), 1.0, seed)
    glass = _material(Kind.GLASS, [0.04, 0.05, 0.06], paint, 0.15, 0.6, seed + 1)
    yaw = rng.normal(0.0, 0.03)
    if rng.random() < 0.15:
        length, width, height = rng.uniform(5.5, 9.0), rng.uniform(2.0, 2.5), rng.uniform(2.4, 3.3)
        builder.box(s, l, length, width, height, 0.3, yaw, body, "van")
        return
    length, width = rng.uniform(3.8, 4.9), rng.uniform(1.6, 1.9)
    body_h, cabin_h = rng.uniform(0.6, 0.8), rng.uniform(0.45, 0.6)
    builder.box(s, l, length, width, body_h, 0.25, yaw, body, "car")
    cabin_len = length * rng.uniform(0.45, 0.6)
    builder.box(s - length * 0.05, l, cabin_len, width * 0.92, cabin_h, 0.25 + body_h, yaw, glass,
                "car cabin")


def _traffic(builder: _Builder) -> None:
    """Cars in every lane and parked along the right kerb; the own car's place stays free."""
    rng, road = builder.rng, builder.road
    for lane in range(-road.lanes_left, road.lanes_right):
        l = (lane + 0.5) * road.lane_width
        own = lane * road.lane_width <= 0.0 < (lane + 1) * road.lane_width
        s = rng.uniform(-40.0, -10.0)
        while s < 90.0:
            s += rng.uniform(7.0, 35.0)
            if own and -8.0 < s < 6.0:
                continue
            _car(builder, s, l + rng.normal(0.0, 0.2))
    if road.sidewalk_width < 3.0:
        return
    s = rng.uniform(-30.0, 0.0)
    while s < 80.0:  # parked cars on a wide pavement, clear of the poles at the kerb
        s += rng.uniform(5.5, 20.0)
        if rng.random() < 0.5:
            _car(builder, s, road.right_edge + 1.6)


SCENE_KINDS = ("driving", "close-range", "mixed")


def _street(rng: np.random.Generator, ground_y: float) -> _Builder:
    """Road, buildings, walls, poles and traffic of a random street."""
    lane_width = rng.uniform(3.0, 3.7)
    lanes_right = int(rng.integers(1, 3))
    lanes_left = int(rng.integers(0, 3))
    own_lane = int(rng.integers(0, lanes_right))
    yaw = rng.uniform(-0.12, 0.12)
    right = np.array([np.cos(yaw), 0.0, -np.sin(yaw)])
    # Road coordinate l = 0 is the left boundary of the camera's own lane; the camera (world
    # origin) sits inside that lane, lanes to its left are other or oncoming lanes.
    origin = np.array([0.0, ground_y, 0.0]) - rng.uniform(0.35, 0.65) * lane_width * right
    road = Road(yaw, origin, lane_width, lanes_left + own_lane, lanes_right - own_lane,
                rng.uniform(2.0, 4.5))
    builder = _Builder(rng, road, ground_y)
    _side_of_street(builder, -1)
    _side_of_street(builder, +1)
    _traffic(builder)
    return builder


# Close-range scenes: (min, max) forward distance in metres of the objects' nearest points and
# perpendicular distance of the walls from the camera.
CLOSE_OBJECT_RANGE_M = (1.8, 8.0)
CLOSE_WALL_RANGE_M = (4.0, 15.0)
_CLOSE_HALF_FOV = 0.6  # radians either side of straight ahead where objects are placed


def _surface(rng: np.random.Generator, colour: np.ndarray, weak: bool) -> tuple:
    """Concrete, metal or painted wood: weakly textured (contrast ~1 %) or finely textured
    (noise cells of 5-20 cm at high contrast)."""
    kind = (Kind.CONCRETE, Kind.METAL, Kind.PAINT)[rng.integers(3)]
    contrast = rng.uniform(0.005, 0.03) if weak else rng.uniform(0.25, 0.5)
    scale = rng.uniform(0.5, 2.0) if weak else rng.uniform(0.05, 0.2)
    return _material(kind, _jitter(rng, colour, 0.1), colour * 0.4, contrast, scale,
                     int(rng.integers(1 << 20)))


def _yard_walls(builder: _Builder) -> tuple[float, float, dict[int, float]]:
    """A back wall across the view and sometimes side walls, as 0.3 m thin boxes. Returns the
    back wall's distance and yaw and the side walls' distances by side (-1 left, +1 right)."""
    rng = builder.rng
    back, yaw = rng.uniform(*CLOSE_WALL_RANGE_M), rng.normal(0.0, 0.03)
    height = rng.uniform(2.5, 7.0)
    if rng.random() < 0.4:
        mat = _material(Kind.BRICK, _jitter(rng, _BRICK[rng.integers(len(_BRICK))]),
                        [0.62, 0.60, 0.56], rng.uniform(0.15, 0.35), rng.uniform(0.22, 0.3),
                        int(rng.integers(1 << 20)))
    else:
        mat = _surface(rng, _PLASTER[rng.integers(len(_PLASTER))], rng.random() < 0.5)
    # Centred 0.15 m behind ``back`` straight ahead, so its face is ``back * cos(yaw)`` away.
    builder.box(back + 0.15, 0.0, 0.3, 60.0, height, 0.0, yaw, mat, "wall")
    sides = {}
    for side in (-1, 1):
        if rng.random() < 0.6:
            sides[side] = rng.uniform(*CLOSE_WALL_RANGE_M)
            mat = _surface(rng, _PLASTER[rng.integers(len(_PLASTER))], rng.random() < 0.5)
            builder.box(back / 2 - 5.0, side * (sides[side] + 0.15), back + 10.0, 0.3, height,
                        0.0, 0.0, mat, "wall")
    return back, yaw, sides


def _yard_objects(builder: _Builder, back: float, back_yaw: float, sides: dict[int, float]) -> None:
    """Crates, pillars and people-sized cylinders on the ground, their nearest points
    ``CLOSE_OBJECT_RANGE_M`` ahead, clear of each other and in front of the walls."""
    rng = builder.rng
    near, far = CLOSE_OBJECT_RANGE_M
    far = min(far, back - 0.5)
    placed: list[tuple[float, float, float]] = []  # footprint circles (z, x, radius)
    for _ in range(int(rng.integers(4, 10))):
        what = str(rng.choice(["crate", "pillar", "person"], p=[0.55, 0.2, 0.25]))
        if what == "crate":
            length, width = rng.uniform(0.5, 2.0), rng.uniform(0.5, 1.6)
            yaw = rng.uniform(-0.6, 0.6)
            reach = (length * abs(np.cos(yaw)) + width * abs(np.sin(yaw))) / 2  # half extent in z
            radius = np.hypot(length, width) / 2
        else:
            radius = rng.uniform(0.15, 0.4) if what == "pillar" else rng.uniform(0.18, 0.3)
            reach = radius
        z = rng.uniform(near, far) + reach
        x = z * np.tan(rng.uniform(-_CLOSE_HALF_FOV, _CLOSE_HALF_FOV))
        to_back = (back - z) * np.cos(back_yaw) - x * np.sin(back_yaw)
        to_side = sides.get(int(np.sign(x)) or 1, np.inf) - abs(x)
        if min(to_back, to_side) < radius or any(
                np.hypot(z - pz, x - px) < radius + pr for pz, px, pr in placed):
            continue
        placed.append((z, x, radius))
        mat = _surface(rng, _PAINT[rng.integers(len(_PAINT))], rng.random() < 0.4)
        if what == "crate":
            builder.box(z, x, length, width, rng.uniform(0.4, 1.8), 0.0, yaw, mat, "crate")
        else:
            height = rng.uniform(2.5, 6.0) if what == "pillar" else rng.uniform(1.5, 1.95)
            builder.pole(z, x, radius, height, mat, what)


def _yard(rng: np.random.Generator, ground_y: float) -> _Builder:
    """A close-range yard: marked bays on the ground (road coordinates s, l = world z, x), walls
    ``CLOSE_WALL_RANGE_M`` away and objects ``CLOSE_OBJECT_RANGE_M`` ahead."""
    road = Road(0.0, np.array([0.0, ground_y, 0.0]), rng.uniform(2.5, 3.5),
                int(rng.integers(1, 4)), int(rng.integers(1, 4)), rng.uniform(1.0, 3.0))
    builder = _Builder(rng, road, ground_y)
    _yard_objects(builder, *_yard_walls(builder))
    return builder


def sample_scene(rng: np.random.Generator, ground_y: float = CAMERA_HEIGHT_M,
                 kind: str = "driving") -> Scene:
    """A random scene of ``kind`` (see :data:`SCENE_KINDS`; ``mixed`` draws driving or
    close-range from ``rng``); everything it draws comes from ``rng`` (so a seed fixes it)."""
    if kind == "mixed":
        kind = SCENE_KINDS[int(rng.integers(2))]
    samplers = {"driving": _street, "close-range": _yard}
    if kind not in samplers:
        raise ValueError(f"unknown scene kind {kind!r}; expected one of {SCENE_KINDS}")
    builder = samplers[kind](rng, ground_y)
    ground = _material(Kind.GROUND, _jitter(rng, np.array([0.16, 0.16, 0.17])),
                       _jitter(rng, np.array([0.30, 0.34, 0.18]), 0.2), rng.uniform(0.15, 0.35),
                       rng.uniform(0.5, 1.0), int(rng.integers(1 << 20)))
    mats = [ground] + builder.box_mats + builder.cyl_mats
    materials = Materials(
        kind=np.array([m[0] for m in mats], np.int32),
        colour_a=np.array([m[1] for m in mats], np.float32),
        colour_b=np.array([m[2] for m in mats], np.float32),
        contrast=np.array([m[3] for m in mats], np.float32),
        scale=np.array([m[4] for m in mats], np.float32),
        seed=np.array([m[5] for m in mats], np.int64),
    )
    elevation, azimuth = rng.uniform(0.35, 1.1), rng.uniform(-np.pi, np.pi)
    sun = np.array([np.cos(elevation) * np.sin(azimuth), -np.sin(elevation),
                    np.cos(elevation) * np.cos(azimuth)])
    boxes, cyls = builder.boxes, builder.cylinders
    return Scene(
        ground_y=ground_y,
        road=builder.road,
        box_centre=np.array([b[0] for b in boxes], float).reshape(-1, 3),
        box_half=np.array([b[1] for b in boxes], float).reshape(-1, 3),
        box_yaw=np.array([b[2] for b in boxes], float),
        cyl_centre_xz=np.array([c[0] for c in cyls], float).reshape(-1, 2),
        cyl_radius=np.array([c[1] for c in cyls], float),
        cyl_y_top=np.array([ground_y - c[2] for c in cyls], float),
        cyl_y_bottom=np.full(len(cyls), ground_y),
        materials=materials,
        sun=sun,
        sky_zenith=_jitter(rng, np.array([0.25, 0.42, 0.75]), 0.15),
        sky_horizon=_jitter(rng, np.array([0.75, 0.80, 0.85]), 0.08),
        haze_m=rng.uniform(250.0, 700.0),
        exposure=rng.uniform(0.85, 1.15),
        labels=["ground"] + builder.box_labels + builder.cyl_labels,
        kind=kind,
    )
