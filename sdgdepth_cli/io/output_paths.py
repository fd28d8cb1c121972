"""Where a frame's output files go: frame ids as safe relative paths under an output folder.

Frame ids become output file names (``prepare``'s hints, ``infer``'s maps, the provenance
records), so every writer builds its paths with :func:`frame_output_path`, which refuses an id
that could escape the folder. ``infer`` also keeps extra maps in sub-folders of its output
folder (:data:`EXTRAS`); ``convert`` skips those when it converts an ``infer`` folder.
"""

from __future__ import annotations

import re
from pathlib import Path, PurePosixPath

from sdgdepth_cli.errors import InputError

_ID_PART = re.compile(r"^[A-Za-z0-9._+-]+$")
EXTRAS = ("disparity", "confidence", "hint", "preview")
"""The extra maps ``infer --save`` writes, each in the sub-folder of its name."""
RESERVED_FOLDERS = (*EXTRAS, "prepared")
"""Sub-folders of the output folder that ``infer`` itself uses (``prepared`` holds a dataset
prepared on the fly); a frame id may not start with one of them."""


def check_frame_id(frame_id: str, max_depth: int = 4) -> str:
    """Return ``frame_id`` if it is safe as a relative output path, else raise :class:`InputError`.

    Safe: non-empty parts of letters, digits, ``. _ + -`` joined by ``/`` (at most ``max_depth``
    parts), no absolute path, no ``.``/``..`` part, no backslash.
    """
    parts = frame_id.split("/")
    if (
        not frame_id
        or frame_id.startswith("/")
        or "\\" in frame_id
        or len(parts) > max_depth
        or any(part in ("", ".", "..") or not _ID_PART.match(part) for part in parts)
    ):
        raise InputError(None, f"frame id {frame_id!r} is not a safe relative file name")
    return frame_id


def frame_output_path(out_dir: Path, frame_id: str, suffix: str) -> Path:
    """``out_dir / <frame_id><suffix>``, after checking that the id cannot escape ``out_dir``."""
    return Path(out_dir, *PurePosixPath(check_frame_id(frame_id)).parts).with_name(
        PurePosixPath(frame_id).name + suffix
    )
