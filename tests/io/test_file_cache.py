"""The file-identity cache: a file is read once while it stays the same, again once it changes."""

from __future__ import annotations

import os

import pytest

from sdgdepth_cli.io.file_cache import cached_by_file_identity, file_identity


def test_reads_once_until_the_file_changes_or_is_replaced(tmp_path):
    path, reads = tmp_path / "calib.txt", []

    @cached_by_file_identity(maxsize=4)
    def read(p):
        reads.append(p)
        return p.read_text()

    path.write_text("a")
    assert read(path) == read(path) == "a" and len(reads) == 1
    before = path.stat()
    path.write_text("b")  # in place, same size
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns + 1))
    assert read(path) == "b" and len(reads) == 2
    (tmp_path / "new.txt").write_text("cc")
    os.replace(tmp_path / "new.txt", path)  # an editor's atomic save
    assert read(path) == "cc" and len(reads) == 3


def test_errors_are_not_cached(tmp_path):
    path = tmp_path / "late.txt"
    read = cached_by_file_identity(maxsize=4)(lambda p: p.read_text())
    with pytest.raises(FileNotFoundError):
        read(path)
    path.write_text("here now")
    assert read(path) == "here now"


def test_identity_is_the_resolved_file(tmp_path):
    (tmp_path / "f").write_text("x")
    (tmp_path / "link").symlink_to(tmp_path / "f")
    assert file_identity(tmp_path / "link") == file_identity(tmp_path / "f")
    assert file_identity(None) is None
    assert file_identity(tmp_path / "missing")[1:] == (-1, -1, -1)
