"""Strict image decoding: a warning or an error from OpenCV's decoders fails the file it concerns.

libjpeg decodes a JPEG whose compressed data are corrupt into a mostly grey image and only
prints "Corrupt JPEG data: ..." on the process's native stderr; libpng prints its warnings and
errors there too ("libpng warning: IDAT: Too much image data", and an image is still returned),
and OpenCV logs its codec errors there ("[ERROR:0@...] ... TIFF_Error ..."). Neither OpenCV nor
its Python binding has a strict mode or a hook for these messages, so :func:`decode_strictly`
points file descriptor 2 at a temporary file around ``cv2.imdecode``, under a lock because the
descriptor is process-wide and frames are decoded in several threads. The decoder's lines become
one :class:`InputError` naming the file; libpng's warnings about ancillary chunks are dropped;
every other captured byte (another thread's output meanwhile) is written back to stderr unchanged.
"""

from __future__ import annotations

import ctypes
import functools
import os
import re
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import cv2
import numpy as np

from sdgdepth_cli.core.errors import InputError

DECODER_LINE = re.compile(
    r"Corrupt JPEG data|Premature end of JPEG file|Invalid SOS parameters for sequential JPEG"
    r"|Inconsistent progression sequence|Unknown Adobe color transform|Warning: unknown JFIF revision"
    r"|Application transferred too many scanlines"  # libjpeg's warnings (jerror.h, JWRN_*)
    r"|libpng (warning|error):"
    r"|\[ ?(WARN|ERROR|FATAL) ?:[^\]]*\] .*\b(grfmt_\w+|loadsave|bitstrm|exif|rgbe)\.cpp"  # OpenCV's codecs
    r"|OpenCV TIFF:|TIFF\w*:")  # libtiff's messages, through OpenCV's handler or libtiff's own
"""The start of a line that a decoder prints on stderr about the data it decodes. OpenCV's log
lines count only from its image codecs' sources: another thread's OpenCV warning is not the file's."""
IGNORED_LINE = re.compile(r"libpng warning: [a-z][A-Za-z]{3}: ")
"""libpng's warnings about an ancillary chunk (lowercase initial: colour profile, text...), which
OpenCV ignores; "iCCP: known incorrect sRGB profile" is common in good files. Dropped."""
OPENCV_NOISE = re.compile(r"^\[[^\]]*\] (global )?\S+:\d+ |OpenCV\([^)]*\) \S+: error: ")
"""Parts of OpenCV's log and exception lines that say where in OpenCV, not what in the file."""
MAX_MESSAGES = 3

_CAPTURE_LOCKS = {1: threading.Lock(), 2: threading.Lock()}


@contextmanager
def native_output_captured(fd: int = 2) -> Iterator[IO[bytes]]:
    """File descriptor ``fd`` (2: stderr, 1: stdout) pointed at a fresh temporary file (yielded)
    for the block, then back; one block at a time per descriptor, since it is process-wide."""
    with _CAPTURE_LOCKS[fd], tempfile.TemporaryFile() as capture:
        _flush_buffers()  # what was printed before the block stays out of it
        saved = os.dup(fd)
        os.dup2(capture.fileno(), fd)
        try:
            yield capture
        finally:
            _flush_buffers()  # C and C++ libraries' buffered lines (OpenEXR's std::cout) land here
            os.dup2(saved, fd)
            os.close(saved)


def _flush_buffers() -> None:
    """Flush Python's and the C library's buffered stdout and stderr to their descriptors."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    fflush = _c_fflush()
    if fflush is not None:
        fflush(None)


@functools.cache
def _c_fflush() -> Callable[[None], int] | None:
    """The C library's ``fflush`` (``fflush(NULL)`` flushes every stream), None where there is none."""
    try:
        return getattr(ctypes.CDLL(None), "fflush", None)
    except (OSError, TypeError):  # no handle for the process itself (Windows)
        return None


def split_decoder_lines(captured: bytes) -> tuple[list[str], bytes]:
    """The decoder's messages in ``captured`` stderr output (one tidy line each; an ignored line
    and a blank line after a message are dropped), and every other byte, unchanged."""
    messages: list[str] = []
    others: list[bytes] = []
    after_message = False
    for line in captured.splitlines(keepends=True):
        text = line.decode("utf-8", "replace").strip()
        if IGNORED_LINE.match(text) or (after_message and not text):
            after_message = True
        elif DECODER_LINE.match(text):
            messages.append(OPENCV_NOISE.sub("", text))
            after_message = True
        else:
            others.append(line)
            after_message = False
    return messages, b"".join(others)


def write_fd(fd: int, data: bytes) -> None:
    """Write ``data`` whole to file descriptor ``fd`` (output captured meanwhile, given back)."""
    while data:
        data = data[os.write(fd, data):]


def decode_strictly(path: str | Path, data: bytes, flags: int = cv2.IMREAD_UNCHANGED,
                    what: str = "image") -> np.ndarray:
    """``cv2.imdecode(data, flags)``; :class:`InputError` naming ``path``, with the decoder's own
    message, when the decoder fails, warns, or logs an error."""
    with native_output_captured(2) as capture:
        try:
            image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
            raised: list[str] = []
        except cv2.error as exc:  # e.g. OpenCV's own pixel limit, asserted before decoding
            image, raised = None, [OPENCV_NOISE.sub("", " ".join(str(exc).split()))]
        capture.seek(0)
        messages, others = split_decoder_lines(capture.read())
    write_fd(2, others)
    reported = _summary(messages + raised)
    if image is None:
        raise InputError(path, f"cannot decode this {what}" + (f" ({reported})" if reported else ""))
    if reported:
        raise InputError(path, f"the {what} decoder reports: {reported}")
    return image


def _summary(messages: list[str]) -> str:
    """The first :data:`MAX_MESSAGES` ``messages`` on one line, and how many more there are."""
    more = f" (and {len(messages) - MAX_MESSAGES} more)" if len(messages) > MAX_MESSAGES else ""
    return "; ".join(messages[:MAX_MESSAGES]) + more
