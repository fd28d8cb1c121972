"""Atomic writes on a full disk, and clean-up after a killed writer."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import atomic_path, output_folder, remove_stale_temporaries, write_bytes_atomic
from sdgdepth_cli.io.images import write_rgb
from sdgdepth_cli.io.maps import read_map, write_map
from tests.fixtures.disk import fill


def _noise(shape=(200, 300)):
    return np.random.default_rng(0).uniform(1, 80, size=shape).astype(np.float32)


# A disk with room for all but the last 2 KB of the file: cv2.imwrite then returns True and
# leaves the PNG cut short, since the last buffer's write error is never reported.
SHORT_BY = 2000


@pytest.mark.parametrize("suffix", [".png", ".exr", ".npy"])
def test_a_map_that_does_not_fit_raises_and_leaves_no_file(tmp_path, tiny_disk, suffix):
    write_map(tmp_path / f"full{suffix}", _noise())
    fill(tiny_disk, leave=(tmp_path / f"full{suffix}").stat().st_size - SHORT_BY)
    with pytest.raises(OSError):
        write_map(tiny_disk / f"depth{suffix}", _noise())
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler"]


def test_an_image_that_does_not_fit_raises_and_leaves_no_file(tmp_path, tiny_disk):
    image = np.random.default_rng(1).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    write_rgb(tmp_path / "full.png", image)
    fill(tiny_disk, leave=(tmp_path / "full.png").stat().st_size - SHORT_BY)
    with pytest.raises(OSError):
        write_rgb(tiny_disk / "left.png", image)
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler"]


def test_a_file_that_fits_is_written_whole(tiny_disk):
    write_map(tiny_disk / "small.png", _noise((20, 30)))
    assert read_map(tiny_disk / "small.png").shape == (20, 30)
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["small.png"]


def test_a_folder_in_the_way_is_an_os_error(tmp_path):
    (tmp_path / "x.png").mkdir()
    with pytest.raises(IsADirectoryError):
        write_bytes_atomic(tmp_path / "x.png", b"data")


def test_temporaries_of_a_killed_writer_are_removed_and_live_ones_kept(tmp_path):
    # A writer killed with SIGKILL while it holds its temporary.
    code = ("import os, signal, sys; from sdgdepth_cli.io.atomic import atomic_path\n"
            "with atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_bytes(b'half')\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "sub" / "a.png")])
    assert done.returncode == -9
    [stale] = list((tmp_path / "sub").iterdir())
    assert stale.name.startswith(".a.") and ".tmp" in stale.name
    with atomic_path(tmp_path / "b.png") as live:  # one being written now, by this process
        live.write_bytes(b"busy")
        assert remove_stale_temporaries(tmp_path) == 1
        assert live.exists() and not stale.exists()
    assert (tmp_path / "b.png").read_bytes() == b"busy"


def test_other_hidden_files_are_not_temporaries(tmp_path):
    (tmp_path / ".notes.tmp").write_text("mine")
    (tmp_path / ".a.zzzzzzzz.tmp.png").write_text("not hex")
    assert remove_stale_temporaries(tmp_path) == 0


def test_output_folder_names_the_folder(tmp_path):
    locked = tmp_path / "ro"
    locked.mkdir()
    os.chmod(locked, 0o500)
    try:
        if os.access(locked, os.W_OK):  # root ignores permissions: use a file in the way instead
            locked = tmp_path / "file"
            locked.write_text("x")
        with pytest.raises(InputError, match=str(locked)):
            output_folder(locked / "out")
    finally:
        os.chmod(tmp_path / "ro", 0o700)
    assert output_folder(tmp_path / "new" / "out").is_dir()
