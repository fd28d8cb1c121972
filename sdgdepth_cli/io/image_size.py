"""Image dimensions read from file headers, so an oversized image is refused before it is decoded.

A PNG of a few megabytes can declare 30000 x 30000 pixels and take gigabytes once decoded, so
:func:`check_size` is applied to the size a header declares, before any pixel is decoded. The
limit is :data:`MAX_MEGAPIXELS` megapixels and :data:`MAX_SIDE` pixels a side; stereo and LiDAR
cameras are far below (KITTI: 1242 x 375, 0.47 megapixels).
:func:`header_size` reads PNG (IHDR), JPEG (the first SOFn frame header: baseline, progressive,
lossless...), BMP, TIFF (the first image's directory), PNM and PFM headers: every image suffix a
dataset accepts. Other formats OpenCV reads (WebP, JPEG 2000...) are bounded only by OpenCV's
own limit (``OPENCV_IO_MAX_IMAGE_PIXELS``, 2**30 pixels by default), which this library leaves
as it is: it changes no process-wide setting. Maps in NPY and EXR files are checked with
:func:`check_size` too (:mod:`sdgdepth_cli.io.maps`), from their headers.
"""

from __future__ import annotations

import re
from pathlib import Path

from sdgdepth_cli.core.errors import InputError

MAX_MEGAPIXELS = 100
MAX_PIXELS = MAX_MEGAPIXELS * 1_000_000
MAX_SIDE = 32768
"""The largest width or height accepted, in pixels."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOI = b"\xff\xd8"
JPEG_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # not DHT, JPG, DAC
JPEG_BARE_MARKERS = frozenset(range(0xD0, 0xD8)) | {0x01}  # RSTn and TEM carry no length
JPEG_SCAN_OR_END = frozenset({0xDA, 0xD9})  # SOS, EOI: no frame header can follow
TIFF_BYTE_ORDERS = {b"II*\0": "little", b"MM\0*": "big"}
TIFF_WIDTH, TIFF_LENGTH, TIFF_SHORT = 256, 257, 3  # the ImageWidth and ImageLength tags, type SHORT
PNM_HEADER = re.compile(rb"P[1-6Ff](?:\s|#[^\r\n]*)+(\d+)(?:\s|#[^\r\n]*)+(\d+)\s")
"""PBM, PGM, PPM (``P1``..``P6``) and PFM (``Pf``, ``PF``): magic, width, height, ``#`` comments between."""


def png_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from the IHDR chunk that must open a PNG, or None without one."""
    if data[12:16] != b"IHDR" or len(data) < 24:
        return None
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from the first SOFn frame header, reached by skipping every segment
    before it by its length (so the SOF of an EXIF thumbnail inside APP1 is never taken);
    None when the data hold no frame header before the first scan."""
    position = len(JPEG_SOI)
    while position + 4 <= len(data) and data[position] == 0xFF:
        marker = data[position + 1]
        if marker == 0xFF:  # a fill byte before the marker
            position += 1
        elif marker in JPEG_BARE_MARKERS:
            position += 2
        elif marker in JPEG_SCAN_OR_END:
            return None
        elif marker in JPEG_SOF_MARKERS:  # FF Cn, length, precision, height, width
            if position + 9 > len(data):
                return None
            height, width = data[position + 5:position + 7], data[position + 7:position + 9]
            return int.from_bytes(width, "big"), int.from_bytes(height, "big")
        else:
            position += 2 + int.from_bytes(data[position + 2:position + 4], "big")
    return None


def bmp_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from a BMP's DIB header (OS/2 16-bit or Windows 32-bit fields; a
    negative height means top-down rows), or None when the header is cut short."""
    if len(data) < 26:
        return None
    if int.from_bytes(data[14:18], "little") == 12:  # BITMAPCOREHEADER
        return int.from_bytes(data[18:20], "little"), int.from_bytes(data[20:22], "little")
    width, height = (int.from_bytes(data[start:start + 4], "little", signed=True) for start in (18, 22))
    return abs(width), abs(height)


def tiff_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from the ImageWidth and ImageLength tags in the first image file
    directory of a classic TIFF (OpenCV decodes the first image), or None without both."""
    order = TIFF_BYTE_ORDERS[data[:4]]
    directory = int.from_bytes(data[4:8], order)
    entries = range(directory + 2, directory + 2 + 12 * int.from_bytes(data[directory:directory + 2], order), 12)
    if entries.stop > len(data):
        return None
    tags: dict[int, int] = {}
    for entry in entries:  # tag, type, count, then the value, left-justified in 4 bytes
        tag = int.from_bytes(data[entry:entry + 2], order)
        size = 2 if int.from_bytes(data[entry + 2:entry + 4], order) == TIFF_SHORT else 4
        tags[tag] = int.from_bytes(data[entry + 8:entry + 8 + size], order)
    if TIFF_WIDTH not in tags or TIFF_LENGTH not in tags:
        return None
    return tags[TIFF_WIDTH], tags[TIFF_LENGTH]


def pnm_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from a PNM's or a PFM's text header, or None."""
    match = PNM_HEADER.match(data, 0, 1024)
    return None if match is None else (int(match[1]), int(match[2]))


def header_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` that the header of the image ``data`` declares, for PNG, JPEG, BMP, TIFF,
    PNM and PFM; None for another format or a header too damaged to say (the decoder then reports it)."""
    if data.startswith(PNG_SIGNATURE):
        return png_size(data)
    if data.startswith(JPEG_SOI):
        return jpeg_size(data)
    if data.startswith(b"BM"):
        return bmp_size(data)
    if data[:4] in TIFF_BYTE_ORDERS:
        return tiff_size(data)
    if data.startswith(b"P"):
        return pnm_size(data)
    return None


def check_size(path: str | Path, width: int, height: int, what: str = "image") -> None:
    """:class:`InputError` naming ``path`` when ``width`` x ``height`` pixels exceed
    :data:`MAX_PIXELS` or :data:`MAX_SIDE`."""
    megapixels = f"{width}x{height} ({width * height / 1e6:.3g} megapixels)"
    if width * height > MAX_PIXELS:
        raise InputError(path, f"{what} is {megapixels}, more than the {MAX_MEGAPIXELS}-megapixel limit")
    if max(width, height) > MAX_SIDE:
        raise InputError(path, f"{what} is {megapixels}, more than the {MAX_SIDE}-pixel limit a side")
