"""Where a frame's output files go: frame ids as safe relative paths under an output folder.

Frame ids become output file names (``prepare``'s hints, ``infer``'s maps, the provenance
records), so every writer builds its paths with :func:`frame_output_path`, which refuses an id
that could escape the folder. ``infer`` also keeps extra maps in sub-folders of its output
folder (:data:`EXTRAS`); ``convert`` skips those when it converts an ``infer`` folder.
"""

from __future__ import annotations

import re
from pathlib import Path, PurePosixPath

from sdgdepth_cli.core.errors import InputError

_UNUSABLE = re.compile(r"[/\\\x00-\x1f\x7f]")
"""Characters no id part may hold: path separators (``/``, and ``\\`` for other systems), NUL and
the other control characters. Spaces, accents, commas, ``#``, quotes and colons are fine."""
MAX_PART_BYTES = 200
"""A part becomes a file name with a suffix (``_disparity.png``); file systems allow 255 bytes."""
EXTRAS = ("disparity", "confidence", "uncertainty", "hint", "preview", "points", "lidar-points")
"""The extra maps ``infer --save`` writes, each in the sub-folder of its name."""
RESERVED_FOLDERS = (*EXTRAS, "prepared")
"""Sub-folders of the output folder that ``infer`` itself uses (``prepared`` holds a dataset
prepared on the fly); a frame id may not start with one of them."""


def check_frame_id(frame_id: str, max_depth: int = 4) -> str:
    """Return ``frame_id`` if it is safe as a relative output path, else raise :class:`InputError`.

    Safe: at most ``max_depth`` non-empty parts joined by ``/``, none starting with a dot (``.``,
    ``..``, and names that hidden files and the temporaries of interrupted writes use), none
    holding a backslash or a control character, none longer than :data:`MAX_PART_BYTES` bytes.
    Any other name a file system allows is a frame id.
    """
    parts = frame_id.split("/")
    problem = None
    if not frame_id or frame_id.startswith("/") or any(not part for part in parts):
        problem = "has an empty part"
    elif len(parts) > max_depth:
        problem = f"has more than {max_depth} parts"
    elif any(part.startswith(".") for part in parts):
        problem = "has a part that starts with a dot (hidden and temporary files do)"
    elif any(_UNUSABLE.search(part) for part in parts):
        problem = "holds a backslash or a control character"
    elif any(len(part.encode("utf-8", "surrogateescape")) > MAX_PART_BYTES for part in parts):
        problem = f"has a part longer than {MAX_PART_BYTES} bytes"
    if problem:
        raise InputError(None, f"frame id {frame_id!r} is not a usable file name: it {problem}")
    return frame_id


def frame_output_path(out_dir: Path, frame_id: str, suffix: str) -> Path:
    """``out_dir / <frame_id><suffix>``, after checking that the id cannot escape ``out_dir``."""
    return Path(out_dir, *PurePosixPath(check_frame_id(frame_id)).parts).with_name(
        PurePosixPath(frame_id).name + suffix
    )
