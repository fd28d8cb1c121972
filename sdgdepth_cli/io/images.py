"""Image files through OpenCV, decoded from and encoded to bytes in memory.

Reading goes through :func:`read_image`: only regular files are opened (a FIFO or a device
would block); PNG and JPEG data are checked to be complete before decoding, since libjpeg
decodes a truncated JPEG with a grey lower half and only a warning on stderr; the size the
header declares is checked against :mod:`sdgdepth_cli.io.image_size`'s limit before any pixel is
decoded; and decoding is strict (:mod:`sdgdepth_cli.io.strict_decode`): any decoder warning fails
the file. Writing encodes in memory with ``cv2.imencode`` and writes the bytes through
:mod:`sdgdepth_cli.io.atomic`, because ``cv2.imwrite`` does not report every write error.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import write_bytes_atomic
from sdgdepth_cli.io.files import read_bytes
from sdgdepth_cli.io.image_size import JPEG_SOI, PNG_SIGNATURE, check_size, header_size
from sdgdepth_cli.io.strict_decode import decode_strictly

JPEG_SOS, JPEG_EOI = b"\xff\xda", b"\xff\xd9"


def png_problem(data: bytes) -> str | None:
    """Why PNG ``data`` is incomplete or corrupt (chunk lengths and CRCs, ending IEND), or None."""
    position = len(PNG_SIGNATURE)
    while position + 12 <= len(data):
        length = int.from_bytes(data[position:position + 4], "big")
        kind = data[position + 4:position + 8]
        end = position + 12 + length
        if end > len(data):
            break
        crc = int.from_bytes(data[end - 4:end], "big")
        if zlib.crc32(data[position + 4:end - 4]) != crc:
            return f"corrupt PNG: {kind.decode('latin-1')} chunk at byte {position} fails its CRC"
        if kind == b"IEND":
            return None
        position = end
    return f"truncated PNG: the data end at byte {len(data)} before the IEND chunk"


def jpeg_problem(data: bytes) -> str | None:
    """Why JPEG ``data`` is incomplete (no end-of-image marker after the last scan), or None."""
    last_scan = data.rfind(JPEG_SOS)
    if last_scan < 0 or data.rfind(JPEG_EOI) < last_scan:
        return f"truncated JPEG: no end-of-image marker after the image data ({len(data)} bytes)"
    return None


def container_problem(data: bytes) -> str | None:
    """Why PNG or JPEG ``data`` cannot be a whole image, or None (other formats: not checked)."""
    if data.startswith(PNG_SIGNATURE):
        return png_problem(data)
    if data.startswith(JPEG_SOI):
        return jpeg_problem(data)
    return None


def read_image(path: str | Path, flags: int = cv2.IMREAD_UNCHANGED, what: str = "image") -> np.ndarray:
    """Decode the image file ``path`` with OpenCV ``flags``; :class:`InputError` naming the file
    for anything that is not a complete image within the size limit that decodes without a
    decoder warning."""
    data = read_bytes(path, what)
    if not data:
        raise InputError(path, f"cannot decode this {what} (the file is empty)")
    problem = container_problem(data)
    if problem is not None:
        raise InputError(path, problem)
    size = header_size(data)
    if size is not None:
        check_size(path, *size, what)
    return decode_strictly(path, data, flags, what)


def encode_image(path: str | Path, image: np.ndarray) -> bytes:
    """``image`` (OpenCV channel order) encoded in the format of ``path``'s suffix."""
    suffix = Path(path).suffix.lower()
    ok, encoded = cv2.imencode(suffix, image)
    if not ok:
        raise ValueError(f"{path}: OpenCV cannot encode a {image.dtype} {image.shape} image as {suffix}")
    return encoded.tobytes()


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Encode ``image`` (OpenCV channel order) by the suffix of ``path`` and write it atomically."""
    write_bytes_atomic(path, encode_image(path, image))


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an image as uint8 RGB ``(H, W, 3)``; grey images are expanded, 16-bit ones scaled."""
    image = read_image(path)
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
    write_image(path, cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
