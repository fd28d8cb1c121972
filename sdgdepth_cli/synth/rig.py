"""The simulated sensor rig: KITTI 2011_09_26's stereo cameras and Velodyne, as calibration.

World frame = rectified camera 0 frame (x right, y down, z forward, metres), exactly the frame
KITTI's ``calib_velo_to_cam.txt`` maps into. The rectified cameras 02 (left colour) and 03
(right colour) differ from it by a translation along x only (KITTI's small y/z offsets and the
rectifying rotation ``R_rect_00`` are set to zero/identity, so the pair is perfectly rectified
and the written ``P_rect_0X`` are the rendering cameras themselves). The ground plane is
``CAMERA_HEIGHT_M`` below the cameras.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KITTI_WIDTH, KITTI_HEIGHT = 1242, 375
KITTI_FX = 721.5377
KITTI_CX = 609.5593
KITTI_CY = 172.854
# x translation of each rectified camera relative to camera 0 (P_rect_0X[0,3] / fx), metres.
KITTI_CAMERA_TX = {0: 0.0, 1: -0.5371506, 2: 0.0621688, 3: -0.4705498}
VELO_TO_CAM_R = np.array(
    [
        [7.533745e-03, -9.999714e-01, -6.166020e-04],
        [1.480249e-02, 7.280733e-04, -9.998902e-01],
        [9.998621e-01, 7.523790e-03, 1.480755e-02],
    ]
)
VELO_TO_CAM_T = np.array([-4.069766e-03, -7.631618e-02, -2.717806e-01])
CAMERA_HEIGHT_M = 1.65
DATE = "2011_09_26"


@dataclass(frozen=True)
class Rig:
    """Intrinsics for one image size plus the fixed KITTI extrinsics.

    For sizes other than 1242x375 the focal length scales with the width and the principal
    point keeps KITTI's relative position, so the field of view stays KITTI's.
    """

    width: int = KITTI_WIDTH
    height: int = KITTI_HEIGHT

    @property
    def fx(self) -> float:
        return KITTI_FX * self.width / KITTI_WIDTH

    @property
    def cx(self) -> float:
        return KITTI_CX * self.width / KITTI_WIDTH

    @property
    def cy(self) -> float:
        return KITTI_CY * self.height / KITTI_HEIGHT

    @property
    def K(self) -> np.ndarray:
        """3x3 rectified intrinsics (square pixels)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fx, self.cy], [0.0, 0.0, 1.0]])

    def P_rect(self, camera: int) -> np.ndarray:
        """3x4 rectified projection of camera 0..3: ``K [I | (tx, 0, 0)]``."""
        P = np.zeros((3, 4))
        P[:, :3] = self.K
        P[0, 3] = self.fx * KITTI_CAMERA_TX[camera]
        return P

    def camera_centre(self, camera: int) -> np.ndarray:
        """Centre of camera 0..3 in the world (camera 0) frame, metres, shape (3,)."""
        return np.array([-KITTI_CAMERA_TX[camera], 0.0, 0.0])

    @property
    def baseline(self) -> float:
        """Distance between the left (02) and right (03) colour cameras, metres."""
        return KITTI_CAMERA_TX[2] - KITTI_CAMERA_TX[3]

    @property
    def T_velo_to_cam(self) -> np.ndarray:
        """4x4 Velodyne -> camera 0 transform (KITTI's calib_velo_to_cam.txt)."""
        T = np.eye(4)
        T[:3, :3] = VELO_TO_CAM_R
        T[:3, 3] = VELO_TO_CAM_T
        return T

    def T_cam_velo(self, camera: int) -> np.ndarray:
        """4x4 Velodyne -> rectified camera 0..3 transform (z = that camera's depth)."""
        shift = np.eye(4)
        shift[0, 3] = KITTI_CAMERA_TX[camera]
        return shift @ self.T_velo_to_cam

    @property
    def lidar_origin(self) -> np.ndarray:
        """LiDAR centre in the world frame, shape (3,): ~0.27 m behind, ~0.08 m above camera 0."""
        return VELO_TO_CAM_T.copy()
