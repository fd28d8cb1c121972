"""tools/fetch_photographs.py: which pictures of the Debian packages become training photographs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from tools import fetch_photographs


def _picture(path: Path, size: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.random.default_rng(size).integers(0, 256, (size, size, 3)).astype(np.uint8))


def test_the_largest_light_wallpaper_and_the_opencv_photographs_but_never_aloe(tmp_path, monkeypatch):
    packages = tmp_path / "packages"
    wallpapers = packages / fetch_photographs.WALLPAPERS / "usr/share/wallpapers"
    _picture(wallpapers / "Autumn/contents/images/1280x1280.png", 64)
    _picture(wallpapers / "Autumn/contents/images/640x640.png", 16)
    _picture(wallpapers / "Autumn/contents/images_dark/1280x1280.png", 80)
    _picture(wallpapers / "Autumn/contents/screenshot.png", 90)
    samples = packages / fetch_photographs.OPENCV_SAMPLES / fetch_photographs.OPENCV_FOLDER
    for name in ("baboon.jpg", "aloeL.jpg", "aloeR.jpg", "chessboard.png"):
        _picture(samples / name, 32)
    monkeypatch.setattr(fetch_photographs, "unpacked_package", lambda package, cache: cache / package)
    counts = fetch_photographs.collect(tmp_path / "photos", packages)
    assert counts == {fetch_photographs.WALLPAPERS: 1, fetch_photographs.OPENCV_SAMPLES: 1}
    written = sorted(p.name for p in (tmp_path / "photos").iterdir())
    assert written == ["opencv-doc-baboon.jpg", "plasma-workspace-wallpapers-Autumn.jpg"]
    assert cv2.imread(str(tmp_path / "photos" / "plasma-workspace-wallpapers-Autumn.jpg")).shape == (64, 64, 3)
    assert not any(name.startswith("aloe") for name in fetch_photographs.OPENCV_PHOTOGRAPHS)
