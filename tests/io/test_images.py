"""Reading images: only whole PNG/JPEG files of regular files are decoded."""

from __future__ import annotations

import os
import threading

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.images import read_rgb, write_rgb
from sdgdepth_cli.io.maps import read_map, write_map


@pytest.fixture()
def image():
    return np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8)


@pytest.mark.parametrize("suffix", [".png", ".jpg"])
def test_whole_images_read_back(tmp_path, image, suffix):
    write_rgb(tmp_path / f"a{suffix}", image)
    assert read_rgb(tmp_path / f"a{suffix}").shape == image.shape


@pytest.mark.parametrize("suffix, problem", [(".jpg", "truncated JPEG"), (".png", "truncated PNG")])
def test_an_image_cut_in_half_is_an_error_naming_the_file(tmp_path, image, suffix, problem, capfd):
    write_rgb(tmp_path / f"a{suffix}", image)
    data = (tmp_path / f"a{suffix}").read_bytes()
    (tmp_path / f"a{suffix}").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=f"a{suffix}: {problem}"):
        read_rgb(tmp_path / f"a{suffix}")
    assert capfd.readouterr().err == ""  # libjpeg / libpng never got to print their warnings


def test_a_png_missing_only_its_end_is_truncated(tmp_path):
    write_map(tmp_path / "d.png", np.ones((10, 10), np.float32))
    data = (tmp_path / "d.png").read_bytes()
    (tmp_path / "d.png").write_bytes(data[:-12])  # without the IEND chunk
    with pytest.raises(InputError, match="truncated PNG"):
        read_map(tmp_path / "d.png")


def test_a_flipped_byte_in_a_png_fails_its_crc(tmp_path, image):
    write_rgb(tmp_path / "a.png", image)
    data = bytearray((tmp_path / "a.png").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (tmp_path / "a.png").write_bytes(bytes(data))
    with pytest.raises(InputError, match="IDAT chunk at byte .* fails its CRC"):
        read_rgb(tmp_path / "a.png")


def test_a_jpeg_with_a_thumbnail_but_no_main_end_is_truncated(tmp_path, image):
    ok, thumb = cv2.imencode(".jpg", image[:8, :8])
    ok, main = cv2.imencode(".jpg", image)
    main = main.tobytes()
    app1 = b"\xff\xe1" + (len(thumb) + 2).to_bytes(2, "big") + thumb.tobytes()  # an EXIF-like thumbnail
    (tmp_path / "a.jpg").write_bytes(main[:2] + app1 + main[2: len(main) // 2])
    with pytest.raises(InputError, match="truncated JPEG"):
        read_rgb(tmp_path / "a.jpg")


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "left.png"
    os.mkfifo(fifo)
    result: list[BaseException] = []
    reader = threading.Thread(target=lambda: result.append(pytest.raises(InputError, read_rgb, fifo).value))
    reader.start()
    reader.join(timeout=5)
    if reader.is_alive():  # unblock the reader before failing
        with open(fifo, "wb"):
            pass
        pytest.fail("reading a FIFO blocked")
    assert "not a regular file" in str(result[0])


def test_a_fifo_map_is_refused(tmp_path):
    os.mkfifo(tmp_path / "hint.png")
    with pytest.raises(InputError, match="not a regular file"):
        read_map(tmp_path / "hint.png")
