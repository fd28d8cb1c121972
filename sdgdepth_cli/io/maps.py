"""Depth and disparity maps on disk: 16-bit PNG (KITTI), float32 EXR, NPY, and PFM (read only).

Conventions, everywhere in sdgdepth:
- In memory a map is a float32 ``(H, W)`` array in metres (depth) or pixels (disparity);
  ``0`` means "no value". Readers turn non-finite and negative values into 0.
- PNG: uint16, value = round(x * 256), 0 = no value (KITTI's convention). A valid value never
  rounds down to 0 (it is stored as at least 1); :func:`write_map` refuses a map with values above
  65535/256 (255.99 m or px), which a PNG cannot hold (EXR and NPY can).
- EXR: one float32 channel, ``Z`` for depth and ``D`` for disparity; 0 or non-finite = no value.
- NPY: a 2-D float array, the same values as in memory.
- PFM: read only (the format of synthetic stereo datasets); non-finite = no value.

Every reader checks the size a file's header declares against
:func:`sdgdepth_cli.io.image_size.check_size` before it reads a value: a small file can declare
gigabytes of pixels.
"""

from __future__ import annotations

import errno
import io
import re
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import OpenEXR

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import atomic_path, write_bytes_atomic
from sdgdepth_cli.io.files import check_regular_file
from sdgdepth_cli.io.image_size import check_size
from sdgdepth_cli.io.images import read_image, write_image
from sdgdepth_cli.io.strict_decode import native_output_captured, write_fd

MapKind = Literal["depth", "disparity"]

PNG_SCALE = 256.0
PNG_LARGEST = 65535 / PNG_SCALE
"""The largest value a 16-bit PNG map holds (255.996 m or px)."""
EXR_CHANNEL: dict[str, str] = {"depth": "Z", "disparity": "D"}
MAP_SUFFIXES = (".png", ".exr", ".npy", ".pfm")
NPY_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}


def _clean(values: np.ndarray) -> np.ndarray:
    """Float32 copy with non-finite and negative values set to 0 (= no value)."""
    values = np.asarray(values, dtype=np.float32)
    return np.where(np.isfinite(values) & (values > 0), values, np.float32(0)).astype(np.float32)


def encode_png16(values: np.ndarray) -> np.ndarray:
    """Map values to KITTI uint16 codes: round(x * 256), at least 1 where valid, 0 where not."""
    clean = _clean(values)
    codes = np.clip(np.rint(clean.astype(np.float64) * PNG_SCALE), 1, 65535).astype(np.uint16)
    return np.where(clean > 0, codes, np.uint16(0))


def decode_png16(codes: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_png16`: uint16 codes to float32 values, 0 stays 0."""
    return (codes.astype(np.float32) / np.float32(PNG_SCALE)).astype(np.float32)


def read_png16(path: str | Path) -> np.ndarray:
    """Read a KITTI-convention 16-bit PNG as float32 values; reject 8-bit or colour images."""
    codes = read_image(path, cv2.IMREAD_UNCHANGED, "PNG")
    if codes.ndim != 2:
        raise InputError(path, f"expected a single-channel 16-bit PNG, got {codes.shape[2]} channels")
    if codes.dtype != np.uint16:
        raise InputError(path, f"expected a 16-bit PNG (value = x * 256), got {codes.dtype} pixels")
    return decode_png16(codes)


EXR_LIBRARY_LINE = re.compile(rb"(Warning|Error): |.*\(EXR_ERR_\w+\) ")
"""How OpenEXR starts what it prints about a file it cannot read: its Python binding on stdout
("Warning: Exception raised reading pixel data ..."), its core library on stderr ("<file>:
(EXR_ERR_BAD_CHUNK_LEADER) ...")."""


def _exr_channels(path: str | Path) -> dict[str, Any]:
    """Every channel of the EXR ``path``, pixels read. OpenEXR prints its reading problems on the
    process's stdout and stderr, where they would corrupt ``--json`` output and say nothing of
    which file, so both are captured meanwhile: such a line fails the file with its words, and
    anything else printed is given back."""
    with native_output_captured(1) as out, native_output_captured(2) as err:
        try:
            with OpenEXR.File(str(path)) as exr:
                channels, raised = dict(exr.channels()), None
        except Exception as exc:  # OpenEXR raises bare RuntimeError/OSError subclasses
            channels, raised = {}, exc
        printed = {}
        for fd, capture in ((1, out), (2, err)):
            capture.seek(0)
            printed[fd] = capture.read().splitlines(keepends=True)
    said = []
    for fd, lines in printed.items():
        said += [line.decode("utf-8", "replace").strip() for line in lines if EXR_LIBRARY_LINE.match(line)]
        write_fd(fd, b"".join(line for line in lines if not EXR_LIBRARY_LINE.match(line)))
    if said:
        reason = re.sub(r"^.*\((EXR_ERR_\w+)\) ", "", said[0]).split(" - ")[-1]
        raise InputError(path, f"cannot read this EXR ({reason})")
    if raised is not None:
        raise raised
    return channels


def read_exr(path: str | Path, kind: MapKind) -> np.ndarray:
    """Read the ``Z`` (depth) or ``D`` (disparity) channel of an EXR, in float pixels. Another
    channel is never read as the map: a disparity EXR is not depth (nor the other way round), and
    an ``R`` or ``Y`` channel says nothing of its unit. The header's data window is checked first."""
    wanted = EXR_CHANNEL[kind]
    try:
        with OpenEXR.File(str(path), header_only=True) as exr:
            (x_min, y_min), (x_max, y_max) = exr.header()["dataWindow"]
        check_size(path, int(x_max) - int(x_min) + 1, int(y_max) - int(y_min) + 1, "map")
        channels = _exr_channels(path)
    except InputError:
        raise
    except Exception as exc:  # OpenEXR raises bare RuntimeError/OSError subclasses
        raise InputError(path, f"cannot read this EXR ({exc})") from None
    if wanted not in channels:
        other = {channel: name for name, channel in EXR_CHANNEL.items()}
        found = [f"'{name}' ({other[name]})" if name in other else f"'{name}'" for name in sorted(channels)]
        raise InputError(path, f"no '{wanted}' channel for a {kind} map; channels are {', '.join(found)}")
    pixels = channels[wanted].pixels
    if pixels.ndim != 2:
        raise InputError(path, f"expected a single-channel EXR, got shape {pixels.shape}")
    if not np.issubdtype(pixels.dtype, np.floating):
        raise InputError(path, f"channel '{wanted}' holds {pixels.dtype} pixels; a {kind} map needs float ones")
    return _clean(pixels)


def read_npy(path: str | Path) -> np.ndarray:
    """Read a 2-D ``.npy`` map (no pickles); its header's shape and type are checked first."""
    try:
        with open(path, "rb") as file:
            version = np.lib.format.read_magic(file)
            if version not in NPY_HEADER_READERS:
                raise InputError(path, f"unsupported .npy format version {version[0]}.{version[1]}")
            shape, _, dtype = NPY_HEADER_READERS[version](file)
            if len(shape) != 2 or not np.issubdtype(dtype, np.number):
                raise InputError(path, f"expected a 2-D numeric array, got {dtype} {shape}")
            check_size(path, shape[1], shape[0], "map")
            file.seek(0)
            values = np.load(file, allow_pickle=False)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(path, f"cannot read this .npy ({exc})") from None
    return _clean(values)


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a single-channel PFM through OpenCV (which handles its bottom-up row order)."""
    values = read_image(path, cv2.IMREAD_UNCHANGED, "PFM")
    if values.ndim != 2:
        raise InputError(path, f"expected a single-channel PFM, got shape {values.shape}")
    return _clean(values)


def read_map(path: str | Path, kind: MapKind = "depth") -> np.ndarray:
    """Read a depth or disparity map in any supported format, chosen by the file suffix.

    Returns a float32 ``(H, W)`` array; 0 = no value.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    check_regular_file(path)
    if suffix == ".png":
        return read_png16(path)
    if suffix == ".exr":
        return read_exr(path, kind)
    if suffix == ".npy":
        return read_npy(path)
    if suffix == ".pfm":
        return read_pfm(path)
    raise InputError(path, f"unsupported map format '{suffix}' (use one of {', '.join(MAP_SUFFIXES)})")


def write_map(path: str | Path, values: np.ndarray, kind: MapKind = "depth") -> None:
    """Write a map atomically in the format given by the suffix (.png, .exr or .npy);
    :class:`InputError` naming the file for values a PNG cannot hold (nothing is written)."""
    path = Path(path)
    values = np.asarray(values)
    if values.ndim != 2:
        raise ValueError(f"a map must be 2-D (H, W), got shape {values.shape}")
    suffix = path.suffix.lower()
    if suffix == ".png":
        clean = _clean(values)
        too_large = np.rint(clean.astype(np.float64) * PNG_SCALE) > 65535
        if too_large.any():
            unit = "m" if kind == "depth" else "px"
            raise InputError(path, f"{int(too_large.sum())} value(s) above {PNG_LARGEST:.3f} {unit} (largest "
                                   f"{float(clean.max()):.2f}) do not fit a 16-bit PNG; write EXR or NPY instead")
        write_image(path, encode_png16(clean))
    elif suffix == ".exr":
        write_exr(path, EXR_CHANNEL[kind], _clean(values))
    elif suffix == ".npy":
        buffer = io.BytesIO()
        np.save(buffer, _clean(values))
        write_bytes_atomic(path, buffer.getvalue())
    else:
        raise ValueError(f"{path}: cannot write maps as '{suffix}' (use .png, .exr or .npy)")


def write_exr(path: str | Path, channel: str, values: np.ndarray) -> None:
    """Write float32 ``values`` ``(H, W)`` as the one ZIP-compressed channel ``channel``, atomically
    (OpenEXR writes only to a named file: the temporary is flushed and checked before the rename)."""
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        try:
            with OpenEXR.File(header, {channel: np.asarray(values, np.float32)}) as exr:
                exr.write(str(tmp))
            with OpenEXR.File(str(tmp)) as written:  # a short write would not read back
                complete = channel in written.channels()
        except RuntimeError as exc:  # OpenEXR reports write errors (a full disk) this way
            raise OSError(errno.EIO, str(exc).replace(str(tmp), str(path)), str(path)) from None
        if not complete:
            raise OSError(errno.EIO, "the EXR did not read back", str(path))
