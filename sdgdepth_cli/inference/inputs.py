"""What ``infer`` accepts as INPUT: a manifest, a prepared folder, or a dataset folder."""

from __future__ import annotations

from pathlib import Path

from sdgdepth_cli.errors import InputError
from sdgdepth_cli.manifest import MANIFEST_NAME, ManifestEntry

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
    raise InputError(source, "no such file or folder")


def prepare_dataset(source: Path, out_dir: Path) -> list[ManifestEntry]:
    """Prepare the dataset folder ``source`` into ``out_dir/prepared`` and return its frames."""
    from sdgdepth_cli.manifest import read_manifest
    from sdgdepth_cli.prepare import prepare_folder

    manifest = prepare_folder(source, out_dir / PREPARED_FOLDER)
    return read_manifest(manifest)
