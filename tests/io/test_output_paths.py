"""Frame ids as output paths: unsafe ids refused, folders inside an id kept."""

from __future__ import annotations

import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.output_paths import check_frame_id, frame_output_path


@pytest.mark.parametrize("bad", ["", "/abs", "../up", "a/../b", "a\\b", "a//b", "a/./b", ".hidden",
                                 "a/.x.deadbeef.tmp", "tab\tbed", "nul\x00", "x" * 201])
def test_unusable_ids_are_rejected(bad):
    with pytest.raises(InputError, match="not a usable file name"):
        check_frame_id(bad)


@pytest.mark.parametrize("name", ["sp ace", "café", "x#1", "it's", "c:d", "e,f", "drive/0001", "a+b-c_d.e", "x" * 200])
def test_ordinary_names_are_frame_ids(name):
    assert check_frame_id(name) == name


def test_output_path_keeps_layout_folders(tmp_path):
    assert frame_output_path(tmp_path, "drive_1/0005", ".png") == tmp_path / "drive_1" / "0005.png"
    assert frame_output_path(tmp_path, "f.v2", ".exr") == tmp_path / "f.v2.exr"
