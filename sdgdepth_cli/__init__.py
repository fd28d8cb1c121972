"""sdgdepth: dense metric depth from rectified stereo images and sparse LiDAR (SDG-Depth)."""

__version__ = "0.1.0"
