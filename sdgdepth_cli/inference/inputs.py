"""What ``infer`` accepts as INPUT: a manifest, a prepared folder, or a dataset folder."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.inference.frames import FrameFailure
from sdgdepth_cli.io.files import check_regular_file
from sdgdepth_cli.io.manifest import MANIFEST_NAME, ManifestEntry, read_manifest

#: Where a dataset folder given to ``infer`` is prepared, inside the output folder.
PREPARED_FOLDER = "prepared"


def find_manifest(source: Path) -> Path | None:
    """The manifest ``source`` names: the file itself, or ``<folder>/manifest.jsonl`` of a
    prepared folder; None for a dataset folder that still has to be prepared."""
    if source.is_file():
        return source
    if source.is_dir():
        candidate = source / MANIFEST_NAME
        return candidate if candidate.is_file() else None
    if source.exists():
        check_regular_file(source, "manifest")  # a FIFO or a device: named as such
    raise InputError(source, "no such file or folder")


@dataclass(frozen=True)
class PreparedInput:
    """The frames of a dataset prepared on the fly, those ``prepare`` had to skip, and its
    warnings (hints left out) as ``"frame <id>: <message>"`` lines."""

    entries: list[ManifestEntry]
    skipped: list[FrameFailure]
    layout: str
    warnings: list[str]


def check_dataset(source: Path, layout: str = "auto", splits: Sequence[str] = (),
                  raw_root: Path | None = None) -> tuple[str, int]:
    """``(layout name, frame count)`` of a dataset folder, without writing anything; raises
    :class:`InputError` when ``prepare`` does not understand the folder. Lets ``infer`` reject
    a bad INPUT before it spends time loading the network."""
    from sdgdepth_cli.datasets import open_layout
    from sdgdepth_cli.datasets.options import LayoutOptions

    opened = open_layout(source, layout, LayoutOptions(tuple(splits), raw_root))
    if not opened.frames:
        raise InputError(source, f"no frames found (read as {opened.name})")
    return opened.name, len(opened.frames)


def prepare_into(source: Path, out_dir: Path, layout: str = "auto", splits: Sequence[str] = (),
                 raw_root: Path | None = None, observer: Observer = SILENT, limit: int | None = None) -> PreparedInput:
    """Prepare the dataset folder ``source`` (its first ``limit`` frames) into ``out_dir/prepared``,
    resuming an earlier preparation there (telling ``observer``), and return those frames. Raises :class:`InputError`
    when ``source`` is no dataset ``prepare`` understands or none of its frames can be prepared."""
    from sdgdepth_cli.core.consistency import CheckPolicy
    from sdgdepth_cli.datasets.options import LayoutOptions
    from sdgdepth_cli.datasets.prepare import prepare_dataset

    summary = prepare_dataset(source, out_dir / PREPARED_FOLDER, layout, LayoutOptions(tuple(splits), raw_root),
                              limit=limit, observer=observer, checks=CheckPolicy(images=False))  # infer checks its frames itself
    wanted = set(summary.written) | set(summary.reused)
    if not wanted and summary.skipped:
        _remove_if_empty(summary.manifest)
        first = summary.skipped[0]
        raise InputError(source, f"none of its {summary.frames} frame(s) could be prepared; "
                                 f"the first, {first.id}: {first.reason}")
    entries = [entry for entry in read_manifest(summary.manifest) if entry.id in wanted]
    skipped = [FrameFailure(s.id, f"not prepared: {s.reason}") for s in summary.skipped]
    warnings = [f"frame {frame_id}: {finding.message}" for frame_id, finding in summary.frame_warnings]
    return PreparedInput(entries, skipped, summary.layout, warnings)


def _remove_if_empty(manifest: Path) -> None:
    """Remove a manifest that lists no frame, and its folder if nothing else is in it: a run whose
    every frame failed to prepare leaves no empty preparation behind for the next one to trip on."""
    if manifest.is_file() and not read_manifest(manifest, allow_empty=True):
        manifest.unlink()
        with contextlib.suppress(OSError):  # not empty (an earlier run's files, the lock): it stays
            manifest.parent.rmdir()
