"""Files from Debian packages, for the evaluation frame and the training photographs.

``apt-get download`` fetches a package without installing it (no root needed) and ``dpkg-deb -x``
unpacks it into a folder, once per cache: later calls reuse the unpacked tree. Nothing fetched is
committed to the project.
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path


class PackageError(Exception):
    """A package that cannot be fetched or unpacked; its message is one line naming the command."""


def run_tool(command: list[str], cwd: str | Path) -> None:
    """Run a system tool; :class:`PackageError` with its last line of error when it fails."""
    try:
        done = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    except FileNotFoundError:
        raise PackageError(f"{command[0]}: not found") from None
    if done.returncode:
        reason = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise PackageError(f"{' '.join(command)}: exit {done.returncode} ({reason})")


def unpacked_package(package: str, cache: Path) -> Path:
    """The root of Debian package ``package`` unpacked under ``cache`` (fetched and unpacked on
    the first call; the folder appears complete or not at all)."""
    root = cache / package
    if root.is_dir():
        return root
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as scratch:
        run_tool(["apt-get", "download", package], scratch)
        archives = sorted(Path(scratch).glob(f"{package}_*.deb"))
        if not archives:
            raise PackageError(f"apt-get download {package}: left no {package}_*.deb in {scratch}")
        run_tool(["dpkg-deb", "-x", archives[0].name, "unpacked"], scratch)  # run in scratch: the name, not a relative path
        (Path(scratch) / "unpacked").replace(root)
    return root
