"""Size limits read from headers: an image or map declaring too many pixels is refused before decoding."""

from __future__ import annotations

import re
import struct

import cv2
import numpy as np
import OpenEXR
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io import images
from sdgdepth_cli.io.image_size import header_size, jpeg_size
from sdgdepth_cli.io.images import read_image
from sdgdepth_cli.io.maps import read_map, write_map
from tests.fixtures.handmade_png import grey_png

TOO_MANY = re.escape("30000x30000 (900 megapixels), more than the 100-megapixel limit")


@pytest.fixture()
def no_decoding(monkeypatch):
    """Any image decode fails the test: a refusal must come from the header alone."""
    def decode(*args, **kwargs):
        raise AssertionError("decoded")
    monkeypatch.setattr(images, "decode_strictly", decode)


def test_a_png_declaring_30000_squared_is_refused_before_decoding(tmp_path, no_decoding):
    (tmp_path / "left.png").write_bytes(grey_png(30000, 30000, bytes(30001 * 8)))  # 8 rows of data, 100-odd bytes
    with pytest.raises(InputError, match=f"left.png: image is {TOO_MANY}"):
        read_image(tmp_path / "left.png")


def test_a_png_map_declaring_too_long_a_side_is_refused(tmp_path, no_decoding):
    (tmp_path / "hint.png").write_bytes(grey_png(40000, 2, bytes(40001 * 2)))
    with pytest.raises(InputError, match="hint.png: PNG is 40000x2 .* more than the 32768-pixel limit a side"):
        read_map(tmp_path / "hint.png")


def test_a_jpeg_frame_header_declaring_30000_squared_is_refused(tmp_path, no_decoding):
    data = bytearray(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    frame = data.index(b"\xff\xc0")
    data[frame + 5:frame + 9] = struct.pack(">HH", 30000, 30000)  # height, width
    (tmp_path / "left.jpg").write_bytes(bytes(data))
    with pytest.raises(InputError, match=f"left.jpg: image is {TOO_MANY}"):
        read_image(tmp_path / "left.jpg")


def test_the_jpeg_size_is_the_main_images_not_an_exif_thumbnails():
    thumbnail = cv2.imencode(".jpg", np.zeros((16, 24, 3), np.uint8))[1].tobytes()
    main = cv2.imencode(".jpg", np.zeros((60, 80, 3), np.uint8))[1].tobytes()
    exif = b"Exif\0\0" + thumbnail
    app1 = b"\xff\xe1" + (len(exif) + 2).to_bytes(2, "big") + exif
    assert jpeg_size(main[:2] + app1 + main[2:]) == (80, 60)


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".bmp", ".tiff", ".ppm", ".pgm", ".pfm"])
def test_header_sizes_agree_with_the_decoder(suffix):
    image = np.zeros((30, 50), np.float32 if suffix == ".pfm" else np.uint8)
    data = cv2.imencode(suffix, image if suffix in (".pgm", ".pfm") else np.dstack([image] * 3))[1].tobytes()
    assert header_size(data) == (50, 30)


def test_a_pnm_comment_in_the_header_is_skipped():
    assert header_size(b"P6\n# made by hand\n640 # width\n480\n255\n") == (640, 480)


def test_an_npy_declaring_30000_squared_is_refused_from_its_header(tmp_path):
    with open(tmp_path / "hint.npy", "wb") as file:  # the header alone: 3.6 GB of float32 declared, none written
        np.lib.format.write_array_header_1_0(file, {"descr": "<f4", "fortran_order": False, "shape": (30000, 30000)})
    with pytest.raises(InputError, match=f"hint.npy: map is {TOO_MANY}"):
        read_map(tmp_path / "hint.npy")


def test_an_npy_of_another_shape_is_refused_from_its_header(tmp_path):
    with open(tmp_path / "hint.npy", "wb") as file:
        np.lib.format.write_array_header_2_0(file, {"descr": "<f4", "fortran_order": False, "shape": (3, 4, 5)})
    with pytest.raises(InputError, match=r"hint.npy: expected a 2-D numeric array, got float32 \(3, 4, 5\)"):
        read_map(tmp_path / "hint.npy")


def test_an_exr_declaring_a_30000_squared_data_window_is_refused_from_its_header(tmp_path):
    write_map(tmp_path / "gt.exr", np.ones((6, 7), np.float32))
    data = bytearray((tmp_path / "gt.exr").read_bytes())
    box = data.index(b"dataWindow\0box2i\0") + len(b"dataWindow\0box2i\0") + 4  # after the name, type, size
    data[box + 8:box + 16] = struct.pack("<ii", 29999, 29999)  # x max, y max
    (tmp_path / "gt.exr").write_bytes(bytes(data))
    with OpenEXR.File(str(tmp_path / "gt.exr"), header_only=True) as exr:
        assert [list(corner) for corner in exr.header()["dataWindow"]] == [[0, 0], [29999, 29999]]
    with pytest.raises(InputError, match=f"gt.exr: map is {TOO_MANY}"):
        read_map(tmp_path / "gt.exr")
