"""Synthetic stereo-LiDAR driving scenes with exact ground truth (``sdgdepth synth``).

Modules: :mod:`rig` (KITTI's camera/LiDAR calibration), :mod:`scene` (primitives and random
scenes), :mod:`raycast` (vectorised ray casting and shadows), :mod:`textures` and
:mod:`shading` (surface appearance), :mod:`camera` (rendering a view), :mod:`lidar` (the
64-beam scan), :mod:`frame` (one complete frame), :mod:`writers` (dataset layouts) and
:mod:`generate` (a resumable run of frames).
"""
