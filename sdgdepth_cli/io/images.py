"""Colour images: decoding to RGB arrays and atomic writing, through OpenCV."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.errors import InputError
from sdgdepth_cli.io.atomic import atomic_path


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an image as uint8 RGB ``(H, W, 3)``; grey images are expanded, 16-bit ones scaled."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        problem = "file not found" if not Path(path).is_file() else "cannot decode this image"
        raise InputError(path, problem)
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise InputError(path, f"unsupported image pixel type {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def write_rgb(path: str | Path, image: np.ndarray) -> None:
    """Write a uint8 RGB ``(H, W, 3)`` image atomically (format from the suffix)."""
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)):
            raise OSError(f"{path}: OpenCV could not write the image")
