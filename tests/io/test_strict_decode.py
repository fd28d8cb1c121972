"""Strict decoding: a decoder's warning or error fails the file it concerns, and never reaches stderr raw."""

from __future__ import annotations

import os
import zlib
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io import strict_decode
from sdgdepth_cli.io.images import read_image, read_rgb
from sdgdepth_cli.io.strict_decode import decode_strictly, split_decoder_lines
from tests.fixtures.handmade_png import chunk, grey_png


@pytest.fixture()
def image() -> np.ndarray:
    """A noisy colour image: its JPEG stream is dense, so inverted bytes break its entropy coding."""
    return np.random.default_rng(0).integers(0, 256, (120, 160, 3), dtype=np.uint8)


def corrupt_mid_file(data: bytes) -> bytes:
    """``data`` with 40 bytes inverted in the middle; the start and the end marker are kept."""
    middle = len(data) // 2
    return data[:middle] + bytes(b ^ 0xFF for b in data[middle:middle + 40]) + data[middle + 40:]


@pytest.fixture()
def corrupt_jpeg(image) -> bytes:
    return corrupt_mid_file(cv2.imencode(".jpg", image)[1].tobytes())


def test_a_jpeg_corrupt_mid_file_is_refused_naming_it_and_nothing_leaks(tmp_path, corrupt_jpeg, capfd):
    (tmp_path / "left.jpg").write_bytes(corrupt_jpeg)
    with pytest.raises(InputError, match=f"^{tmp_path / 'left.jpg'}: the image decoder reports: Corrupt JPEG data"):
        read_rgb(tmp_path / "left.jpg")
    assert capfd.readouterr().err == ""


def test_a_png_with_good_crcs_but_too_much_data_is_refused(tmp_path, capfd):
    (tmp_path / "hint.png").write_bytes(grey_png(4, 4, bytes(5 * 4 + 50)))  # libpng warns and returns pixels
    with pytest.raises(InputError, match="hint.png: the PNG decoder reports: libpng warning: IDAT: Too much image data"):
        read_image(tmp_path / "hint.png", what="PNG")
    assert capfd.readouterr().err == ""


def test_a_png_with_good_crcs_but_no_zlib_stream_is_refused(tmp_path, capfd):
    data = grey_png(4, 4, bytes(20)).replace(chunk(b"IDAT", zlib.compress(bytes(20))), chunk(b"IDAT", b"not zlib"))
    (tmp_path / "a.png").write_bytes(data)
    with pytest.raises(InputError, match=r"a.png: cannot decode this image \(libpng error: IDAT: "):
        read_rgb(tmp_path / "a.png")
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".bmp", ".tiff", ".ppm", ".webp"])
def test_clean_images_decode_without_a_false_alarm(tmp_path, image, suffix, capfd):
    (tmp_path / f"a{suffix}").write_bytes(cv2.imencode(suffix, image)[1].tobytes())
    assert read_rgb(tmp_path / f"a{suffix}").shape == image.shape
    assert capfd.readouterr().err == ""


def test_a_warning_about_an_ancillary_png_chunk_is_dropped(tmp_path, capfd):
    profile = chunk(b"iCCP", b"icc\0\0" + zlib.compress(b"not a profile"))  # "libpng warning: iCCP: too short"
    (tmp_path / "a.png").write_bytes(grey_png(4, 4, bytes(20), profile))
    assert read_image(tmp_path / "a.png").shape == (4, 4)
    assert capfd.readouterr().err == ""


def test_another_threads_output_meanwhile_is_passed_through(monkeypatch, corrupt_jpeg, capfd):
    real_imdecode = cv2.imdecode

    def imdecode_while_another_thread_writes(buffer, flags):
        os.write(2, b"progress: 3/10\n")
        return real_imdecode(buffer, flags)

    monkeypatch.setattr(strict_decode.cv2, "imdecode", imdecode_while_another_thread_writes)
    with pytest.raises(InputError, match="Corrupt JPEG data"):
        decode_strictly("left.jpg", corrupt_jpeg)
    assert capfd.readouterr().err == "progress: 3/10\n"


def test_only_opencv_codec_log_lines_are_the_files():
    captured = (b"[ WARN:0@1.5] global ocl.cpp:42 haveOpenCL no device\n"
                b"[ERROR:0@0.005] global grfmt_tiff.cpp:117 TIFF_Error Using code not yet in table\n\n")
    messages, others = split_decoder_lines(captured)
    assert messages == ["TIFF_Error Using code not yet in table"]
    assert others == b"[ WARN:0@1.5] global ocl.cpp:42 haveOpenCL no device\n"


def test_concurrent_decodes_each_report_their_own_file(tmp_path, image, corrupt_jpeg, capfd):
    (tmp_path / "good.jpg").write_bytes(cv2.imencode(".jpg", image)[1].tobytes())
    (tmp_path / "bad.jpg").write_bytes(corrupt_jpeg)

    def outcome(name: str) -> str:
        try:
            read_rgb(tmp_path / name)
        except InputError as exc:
            return str(exc)
        return "ok"

    names = ["good.jpg", "bad.jpg"] * 150
    with ThreadPoolExecutor(8) as pool:
        outcomes = list(pool.map(outcome, names))
    assert outcomes[0::2] == ["ok"] * 150
    assert all(text.startswith(f"{tmp_path / 'bad.jpg'}: the image decoder reports: Corrupt JPEG")
               for text in outcomes[1::2]), outcomes
    assert capfd.readouterr().err == ""
