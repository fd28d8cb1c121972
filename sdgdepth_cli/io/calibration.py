"""Stereo (and LiDAR-to-camera) calibration, read from each dataset's own files.

Everything becomes one :class:`StereoCalibration` of the *rectified left camera*:
focal length and intrinsics in pixels, stereo baseline in metres and, where a LiDAR is
involved, the rigid transform from LiDAR coordinates to left-camera coordinates.

Supported sources:
- KITTI raw: ``calib_cam_to_cam.txt`` (``P_rect_02``, ``P_rect_03``, ``R_rect_00``) and
  ``calib_velo_to_cam.txt`` (``R``, ``T``); see :func:`read_kitti_calibration`.
- KITTI depth completion ``val_selection_cropped/intrinsics/*.txt``: 9 floats, K row-major.
- Virtual KITTI 2 ``intrinsic.txt`` / ``extrinsic.txt``; see :func:`read_vkitti2_calibration`.
- MS2 ``calib.npy`` (a dict saved with ``np.save``); see :func:`read_ms2_calibration`.
- A generic ``calib.json``; see :func:`read_calib_json`.
- Middlebury ``calib.txt`` (``cam0``, ``baseline`` [mm], ``doffs``); see :func:`read_middlebury_calib`.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.files import read_text
from sdgdepth_cli.io.plausibility import BASELINE_RANGE_M, FOCAL_RANGE_PX, number, plausible
from sdgdepth_cli.io.safe_pickle import load_npy_dict


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """Calibration of a rectified stereo pair, seen from the left camera.

    Attributes:
        focal_px: horizontal focal length of the rectified left camera [px].
        baseline_m: distance between the left and right camera centres [m] (> 0).
        K: ``(3, 3)`` rectified left-camera intrinsics [px], or None where the source gives only a
            focal length (enough for depth <-> disparity, not for projecting point clouds).
        T_cam_lidar: ``(4, 4)`` rigid transform taking LiDAR points [m] to left-camera
            coordinates (x right, y down, z forward), or None when there is no LiDAR.
        source: the file(s) this came from, for messages.
    """

    focal_px: float
    baseline_m: float
    K: np.ndarray | None
    T_cam_lidar: np.ndarray | None = None
    source: str = ""

    def __post_init__(self) -> None:
        where = self.source or None
        if not (np.isfinite(self.focal_px) and self.focal_px > 0):
            raise InputError(where, f"focal length must be positive, got {self.focal_px}")
        if not (np.isfinite(self.baseline_m) and self.baseline_m > 0):
            raise InputError(where, f"baseline must be positive (right camera to the right), got {self.baseline_m}")
        plausible(self.focal_px, "focal length", "px", FOCAL_RANGE_PX, where)
        plausible(self.baseline_m, "baseline", "m", BASELINE_RANGE_M, where)
        if self.K is not None:
            K = np.array(self.K, dtype=np.float64)
            if K.shape != (3, 3) or not np.all(np.isfinite(K)):
                raise InputError(where, f"K must be a finite 3x3 matrix, got shape {K.shape}")
            K.setflags(write=False)
            object.__setattr__(self, "K", K)
        if self.T_cam_lidar is not None:
            object.__setattr__(self, "T_cam_lidar", checked_transform(self.T_cam_lidar, where))
        object.__setattr__(self, "focal_px", float(self.focal_px))
        object.__setattr__(self, "baseline_m", float(self.baseline_m))

    @property
    def focal_baseline(self) -> float:
        """focal [px] x baseline [m]: depth = focal_baseline / disparity."""
        return self.focal_px * self.baseline_m

    @property
    def lidar_offset_m(self) -> float:
        """Distance between the LiDAR origin and the left camera centre [m] (0 without LiDAR)."""
        if self.T_cam_lidar is None:
            return 0.0
        return float(np.linalg.norm(self.T_cam_lidar[:3, 3]))

    def with_intrinsics(self, K: np.ndarray, source: str) -> StereoCalibration:
        """The same rig with other left intrinsics (e.g. of a cropped image); focal from ``K``."""
        K = np.asarray(K, dtype=np.float64)
        return dataclasses.replace(self, K=K, focal_px=float(K[0, 0]), source=source)


def checked_transform(value: object, where: str | Path | None) -> np.ndarray:
    """``value`` as a read-only float64 4x4 ``T_cam_lidar``; :class:`InputError` naming ``where`` for
    anything but a finite 4x4 matrix whose last row is 0 0 0 1."""
    try:
        T = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise InputError(where, "T_cam_lidar must be a finite 4x4 matrix with last row 0 0 0 1")
    T.setflags(write=False)
    return T


# --- KITTI ---------------------------------------------------------------------------------


def read_kitti_calib_file(path: str | Path) -> dict[str, str]:
    """Parse a KITTI calibration text file (``key: values`` per line) into raw value strings."""
    path = Path(path)
    if not path.exists():  # a folder or FIFO by that name is named by read_text
        raise InputError(path, "calibration file not found")
    text = read_text(path, "calibration file")
    entries: dict[str, str] = {}
    for line in text.splitlines():
        if ":" not in line:
            continue
        key, _, values = line.partition(":")
        entries[key.strip()] = values.strip()
    return entries


def kitti_matrix(entries: dict[str, str], key: str, shape: tuple[int, ...], path: str | Path) -> np.ndarray:
    """The values of ``key`` as a float64 array of ``shape`` (row-major), or :class:`InputError`."""
    if key not in entries:
        raise InputError(path, f"no '{key}' entry")
    try:
        values = np.array([float(v) for v in entries[key].split()], dtype=np.float64)
    except ValueError:
        raise InputError(path, f"'{key}' has non-numeric values") from None
    if values.size != int(np.prod(shape)):
        raise InputError(path, f"'{key}' needs {int(np.prod(shape))} finite numbers, got {values.size}")
    if not np.all(np.isfinite(values)):
        position = int(np.flatnonzero(~np.isfinite(values))[0])
        raise InputError(path, f"'{key}' needs {values.size} finite numbers, but number {position + 1} is "
                               f"{entries[key].split()[position]}")
    return values.reshape(shape)


def _homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def read_kitti_calibration(cam_to_cam: str | Path, velo_to_cam: str | Path | None = None) -> StereoCalibration:
    """Calibration of KITTI's rectified colour pair (camera 2 left, camera 3 right).

    Focal = ``P_rect_02[0, 0]``; baseline = ``(P_rect_02[0, 3] - P_rect_03[0, 3]) / focal`` since
    ``P_rect_0X[0, 3] = -fx * b_X``. With ``velo_to_cam``, ``T_cam_lidar`` is
    ``[I | K^-1 P_rect_02[:, 3]] @ R_rect_00 @ [R | T]``, so that
    ``K @ (T_cam_lidar @ X)[:3] == P_rect_02 @ R_rect_00 @ [R | T] @ X`` (KITTI's devkit formula)
    and its z is the depth seen from camera 2.
    """
    entries = read_kitti_calib_file(cam_to_cam)
    P2 = kitti_matrix(entries, "P_rect_02", (3, 4), cam_to_cam)
    P3 = kitti_matrix(entries, "P_rect_03", (3, 4), cam_to_cam)
    K = P2[:, :3]
    focal = float(K[0, 0])
    if focal <= 0:
        raise InputError(cam_to_cam, f"P_rect_02 has a non-positive focal length {focal}")
    baseline = float((P2[0, 3] - P3[0, 3]) / focal)
    source = str(cam_to_cam)
    T_cam_lidar = None
    if velo_to_cam is not None:
        R_rect = np.eye(4)
        R_rect[:3, :3] = kitti_matrix(entries, "R_rect_00", (3, 3), cam_to_cam)
        velo = read_kitti_calib_file(velo_to_cam)
        T_velo = _homogeneous(kitti_matrix(velo, "R", (3, 3), velo_to_cam), kitti_matrix(velo, "T", (3,), velo_to_cam))
        T_cam2 = _homogeneous(np.eye(3), np.linalg.solve(K, P2[:, 3]))
        T_cam_lidar = T_cam2 @ R_rect @ T_velo
        source = f"{cam_to_cam} + {velo_to_cam}"
    return StereoCalibration(focal, baseline, K, T_cam_lidar, source)


def read_intrinsics_txt(path: str | Path) -> np.ndarray:
    """A ``(3, 3)`` K from a text file of 9 whitespace-separated floats, row-major (KITTI cropped val)."""
    path = Path(path)
    if not path.exists():  # a folder or FIFO by that name is named by read_text
        raise InputError(path, "intrinsics file not found")
    text = read_text(path, "intrinsics file")
    try:
        values = np.array([float(v) for v in text.split()], dtype=np.float64)
    except ValueError:
        raise InputError(path, "intrinsics must be 9 numbers (K row-major)") from None
    if values.size != 9 or not np.all(np.isfinite(values)) or values[0] <= 0:
        raise InputError(path, f"intrinsics must be 9 finite numbers (K row-major, fx > 0), got {values.size}")
    return values.reshape(3, 3)


# --- Virtual KITTI 2 -------------------------------------------------------------------------


def _read_table(path: Path, columns: int) -> np.ndarray:
    """Rows of a whitespace table with a one-line header, as float64 ``(N, columns)``."""
    if not path.exists():  # a folder or FIFO by that name is named by read_text
        raise InputError(path, "calibration file not found")
    rows = []
    lines = read_text(path, "calibration file").splitlines()
    for line_number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise InputError(f"{path}:{line_number}", "non-numeric value") from None
        if len(values) != columns:
            raise InputError(f"{path}:{line_number}", f"expected {columns} columns, got {len(values)}")
        rows.append(values)
    if not rows:
        raise InputError(path, "no calibration rows")
    return np.array(rows, dtype=np.float64)


def read_vkitti2_calibration(intrinsic: str | Path, extrinsic: str | Path) -> dict[int, StereoCalibration]:
    """Per-frame calibration of Virtual KITTI 2's ``Camera_0`` (left) / ``Camera_1`` (right).

    ``intrinsic.txt``: ``frame cameraID fx fy cx cy``. ``extrinsic.txt``: ``frame cameraID`` and a
    row-major 4x4 world-to-camera matrix. Baseline = distance between the two camera centres
    ``-R^T t`` (0.532725 m in the released scenes).
    """
    intrinsic, extrinsic = Path(intrinsic), Path(extrinsic)
    intr = _read_table(intrinsic, 6)
    extr = _read_table(extrinsic, 18)
    K_by_key = {(int(r[0]), int(r[1])): r[2:] for r in intr}
    centre_by_key = {}
    for r in extr:
        M = r[2:].reshape(4, 4)
        centre_by_key[(int(r[0]), int(r[1]))] = -M[:3, :3].T @ M[:3, 3]
    calibrations: dict[int, StereoCalibration] = {}
    for (frame, camera), (fx, fy, cx, cy) in sorted(K_by_key.items()):
        if camera != 0:
            continue
        if (frame, 0) not in centre_by_key or (frame, 1) not in centre_by_key:
            raise InputError(extrinsic, f"no Camera_0 and Camera_1 rows for frame {frame}")
        baseline = float(np.linalg.norm(centre_by_key[(frame, 1)] - centre_by_key[(frame, 0)]))
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64)
        calibrations[frame] = StereoCalibration(float(fx), baseline, K, None, f"{intrinsic} + {extrinsic}")
    return calibrations


# --- MS2 ---------------------------------------------------------------------------------------

MS2_TRANSLATION_UNIT_M = 0.001  # MS2 stores camera translations in millimetres


def read_ms2_calibration(path: str | Path) -> StereoCalibration:
    """Calibration of MS2's rectified RGB pair from a sequence's ``calib.npy``.

    The file is a dict saved with ``np.save``, read without running code from it (see
    :mod:`sdgdepth_cli.io.safe_pickle`). ``K_rgbL`` is the ``(3, 3)`` left RGB intrinsics [px],
    focal = ``K_rgbL[0, 0]``; ``T_rgbR`` the right RGB camera's translation [mm] (3 values, any
    shape), baseline = ``|T_rgbR[0]| * 0.001`` m. Other keys (the other cameras) are ignored.
    """
    path = Path(path)
    entries = load_npy_dict(path)
    for key in ("K_rgbL", "T_rgbR"):
        if key not in entries:
            raise InputError(path, f"no '{key}' entry (keys: {', '.join(sorted(map(str, entries)))})")
    try:
        K = np.asarray(entries["K_rgbL"], dtype=np.float64)
        T = np.asarray(entries["T_rgbR"], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(path, "'K_rgbL' and 'T_rgbR' must be numeric arrays") from None
    if K.shape != (3, 3):
        raise InputError(path, f"'K_rgbL' must be 3x3, got shape {K.shape}")
    if T.size != 3:
        raise InputError(path, f"'T_rgbR' must hold 3 values (a translation in mm), got shape {T.shape}")
    baseline = abs(float(T.ravel()[0])) * MS2_TRANSLATION_UNIT_M
    return StereoCalibration(float(K[0, 0]), baseline, K, None, str(path))


# --- Middlebury calib.txt -------------------------------------------------------------------

MIDDLEBURY_BASELINE_UNIT_M = 0.001
"""Middlebury's ``baseline`` is in millimetres."""
MIDDLEBURY_DISPARITY_SCALE_KEY = "disp_scale"
"""Not Middlebury's: sdgdepth also reads this key, the number a PNG/PGM ground truth of the
2001-2006 scenes is divided by to give pixels (16 for Tsukuba, 8 for Venus, 4 for 2003's quarter
size, 2 for 2005/2006's half size), so a folder of scenes of several years prepares in one run."""


@dataclass(frozen=True)
class MiddleburyCalibration:
    """What a Middlebury scene's ``calib.txt`` gives: any of its values may be absent (None)."""

    focal_px: float | None
    baseline_m: float | None
    doffs_px: float
    disparity_scale: float | None
    K: np.ndarray | None


def _middlebury_matrix(text: str, path: Path) -> np.ndarray:
    """``[a b c; d e f; g h i]`` as a 3x3 float array."""
    rows = [row.split() for row in text.strip().strip("[]").split(";")]
    try:
        values = np.array([[float(v) for v in row] for row in rows], dtype=np.float64)
    except ValueError:
        raise InputError(path, f"'cam0' must be a 3x3 matrix [f 0 cx; 0 f cy; 0 0 1], got {text.strip()!r}") from None
    if values.shape != (3, 3) or not np.all(np.isfinite(values)):
        raise InputError(path, f"'cam0' must be a 3x3 matrix of finite numbers, got {text.strip()!r}")
    return values


def read_middlebury_calib(path: str | Path) -> MiddleburyCalibration:
    """A Middlebury 2014/2021 ``calib.txt`` (``key=value`` lines): ``cam0`` gives the focal length
    and K, ``baseline`` [mm] the baseline, ``doffs`` [px] the principal points' difference (0 when
    absent); also :data:`MIDDLEBURY_DISPARITY_SCALE_KEY`. Other keys (``cam1``, ``ndisp``, ...) are
    ignored."""
    path = Path(path)
    entries: dict[str, str] = {}
    for line in read_text(path, "calibration file").splitlines():
        key, equals, value = line.partition("=")
        if equals:
            entries[key.strip()] = value.strip()
    K = _middlebury_matrix(entries["cam0"], path) if "cam0" in entries else None

    def scalar(key: str) -> float | None:
        if key not in entries:
            return None
        try:
            value = float(entries[key])
        except ValueError:
            raise InputError(path, f"'{key}' must be a number, got {entries[key]!r}") from None
        if not np.isfinite(value):
            raise InputError(path, f"'{key}' must be finite, got {entries[key]!r}")
        return value

    baseline_mm, doffs, scale = scalar("baseline"), scalar("doffs"), scalar(MIDDLEBURY_DISPARITY_SCALE_KEY)
    if scale is not None and scale <= 0:
        raise InputError(path, f"'{MIDDLEBURY_DISPARITY_SCALE_KEY}' must be positive, got {scale:g}")
    return MiddleburyCalibration(None if K is None else float(K[0, 0]),
                                 None if baseline_mm is None else baseline_mm * MIDDLEBURY_BASELINE_UNIT_M,
                                 doffs or 0.0, scale, K)


# --- generic calib.json ----------------------------------------------------------------------


def _json_matrix(data: dict, key: str, path: Path) -> np.ndarray | None:
    """``data[key]`` as a float64 array if present: nested lists of numbers (``true`` is not one)."""
    if key not in data:
        return None
    rows = data[key]
    if not isinstance(rows, list) or not all(isinstance(row, list) for row in rows):
        raise InputError(path, f"'{key}' must be a list of rows of numbers")
    values = [[number(v, f"'{key}' entries", path) for v in row] for row in rows]
    if len({len(row) for row in values}) > 1:
        raise InputError(path, f"'{key}' rows differ in length")
    return np.array(values, dtype=np.float64)


def read_calib_json(path: str | Path) -> StereoCalibration:
    """A custom rig's ``calib.json``.

    Keys: ``fx`` [px] and ``baseline`` [m] (required; ``fx`` may be left out when ``K`` is given),
    ``K`` (3x3 list of lists) and ``T_cam_lidar`` (4x4, LiDAR to left camera); the last two are
    needed only to project point clouds.
    """
    path = Path(path)
    if not path.exists():  # a folder or FIFO by that name is named by read_text
        raise InputError(path, "calibration file not found")
    text = read_text(path, "calibration file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(path, "expected a JSON object with 'fx' and 'baseline'")
    unknown = sorted(set(data) - {"fx", "baseline", "K", "T_cam_lidar"})
    if unknown:
        raise InputError(path, f"unknown key(s) {', '.join(unknown)} (known: fx, baseline, K, T_cam_lidar)")
    K = _json_matrix(data, "K", path)
    T = _json_matrix(data, "T_cam_lidar", path)
    if "baseline" not in data:
        raise InputError(path, "missing 'baseline' (metres)")
    baseline = number(data["baseline"], "'baseline'", path)
    if "fx" in data:
        fx = number(data["fx"], "'fx'", path)
    elif K is not None and K.shape == (3, 3):
        fx = float(K[0, 0])
    else:
        raise InputError(path, "missing 'fx' (pixels)")
    if K is not None and K.shape == (3, 3) and not np.isclose(K[0, 0], fx, rtol=1e-6):
        raise InputError(path, f"'fx' ({fx}) and K[0][0] ({K[0, 0]}) disagree")
    return StereoCalibration(fx, baseline, K, T, str(path))
