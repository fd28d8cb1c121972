"""Round trips and rejections of the depth/disparity map formats."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.maps import decode_png16, encode_png16, read_map, write_map
from tests.fixtures.cli import run_module


@pytest.fixture()
def depth() -> np.ndarray:
    rng = np.random.default_rng(0)
    values = rng.uniform(0.5, 90.0, size=(6, 7)).astype(np.float32)
    values[rng.random(values.shape) < 0.4] = 0
    return values


def test_png16_round_trip_is_exact_on_representable_values(tmp_path, depth):
    quantised = decode_png16(encode_png16(depth))
    write_map(tmp_path / "d.png", quantised)
    back = read_map(tmp_path / "d.png")
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, quantised)
    assert np.abs(quantised - depth).max() <= 0.5 / 256 + 1e-6
    np.testing.assert_array_equal(quantised == 0, depth == 0)


def test_png16_codes_follow_kitti_convention():
    codes = encode_png16(np.array([[0.0, 1.0, 1e-4, 300.0, np.nan, -2.0]], dtype=np.float32))
    assert codes.tolist() == [[0, 256, 1, 65535, 0, 0]]


@pytest.mark.parametrize("suffix", [".exr", ".npy"])
@pytest.mark.parametrize("kind", ["depth", "disparity"])
def test_float_formats_round_trip_bit_exact(tmp_path, depth, suffix, kind):
    write_map(tmp_path / f"m{suffix}", depth, kind)
    np.testing.assert_array_equal(read_map(tmp_path / f"m{suffix}", kind), depth)


def test_non_finite_values_read_as_no_value(tmp_path):
    values = np.array([[np.inf, np.nan, 2.5]], dtype=np.float32)
    np.save(tmp_path / "m.npy", values)
    assert read_map(tmp_path / "m.npy").tolist() == [[0.0, 0.0, 2.5]]


def test_pfm_is_read_with_rows_in_image_order(tmp_path):
    values = np.arange(12, dtype=np.float32).reshape(3, 4) + 1
    # PFM stores rows bottom to top; a negative scale means little-endian.
    payload = b"Pf\n4 3\n-1.0\n" + values[::-1].astype("<f4").tobytes()
    (tmp_path / "m.pfm").write_bytes(payload)
    np.testing.assert_array_equal(read_map(tmp_path / "m.pfm", "disparity"), values)


def test_eight_bit_png_is_rejected(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="d.png: expected a 16-bit PNG"):
        read_map(tmp_path / "d.png")


def test_colour_png_is_rejected(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), np.zeros((4, 4, 3), np.uint16))
    with pytest.raises(InputError, match="single-channel"):
        read_map(tmp_path / "d.png")


def test_missing_and_unknown_files_name_the_file(tmp_path):
    with pytest.raises(InputError, match="nope.png: file not found"):
        read_map(tmp_path / "nope.png")
    (tmp_path / "m.tif").write_bytes(b"x")
    with pytest.raises(InputError, match="unsupported map format"):
        read_map(tmp_path / "m.tif")


def test_truncated_png_is_an_input_error(tmp_path, depth):
    write_map(tmp_path / "d.png", depth)
    data = (tmp_path / "d.png").read_bytes()
    (tmp_path / "d.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="d.png"):
        read_map(tmp_path / "d.png")


def test_failed_write_leaves_no_file(tmp_path):
    with pytest.raises(ValueError):
        write_map(tmp_path / "d.png", np.zeros((2, 2, 2)))
    with pytest.raises(ValueError):
        write_map(tmp_path / "d.tif", np.zeros((2, 2)))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind, unit", [("depth", "m"), ("disparity", "px")])
def test_values_a_png_cannot_hold_are_refused_and_nothing_is_written(tmp_path, kind, unit):
    values = np.array([[1.0, 300.0, 0.0, 400.0]], np.float32)
    with pytest.raises(InputError, match=rf"2 value\(s\) above 255.996 {unit} \(largest 400.00\) do not fit a 16-bit PNG"):
        write_map(tmp_path / "m.png", values, kind)
    assert not list(tmp_path.iterdir())
    write_map(tmp_path / "m.exr", values, kind)  # EXR holds them
    np.testing.assert_array_equal(read_map(tmp_path / "m.exr", kind), values)
    write_map(tmp_path / "edge.png", np.array([[65535 / 256]], np.float32), kind)  # the largest a PNG holds
    assert read_map(tmp_path / "edge.png", kind)[0, 0] == pytest.approx(65535 / 256)


def _exr(path, channels):
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, channels) as exr:
        exr.write(str(path))


def test_an_exr_is_read_only_from_the_channel_of_its_kind(tmp_path):
    values = np.full((4, 6), 7.0, np.float32)
    write_map(tmp_path / "disp.exr", values, "disparity")
    with pytest.raises(InputError, match=r"disp.exr: no 'Z' channel for a depth map; channels are 'D' \(disparity\)"):
        read_map(tmp_path / "disp.exr", "depth")
    np.testing.assert_array_equal(read_map(tmp_path / "disp.exr", "disparity"), values)
    _exr(tmp_path / "r.exr", {"R": values})
    with pytest.raises(InputError, match="no 'Z' channel for a depth map; channels are 'R'"):
        read_map(tmp_path / "r.exr", "depth")
    _exr(tmp_path / "int.exr", {"Z": np.full((4, 6), 7, np.uint32)})
    with pytest.raises(InputError, match="channel 'Z' holds uint32 pixels; a depth map needs float ones"):
        read_map(tmp_path / "int.exr", "depth")


@pytest.mark.parametrize("keep", [0.5, 0.06])
def test_a_cut_exr_fails_naming_openexr_s_reason_and_prints_nothing_else(tmp_path, keep):
    """In a child process, as a user runs it: OpenEXR's own lines would corrupt ``--json``."""
    depth = np.random.default_rng(0).uniform(1, 50, (40, 60)).astype(np.float32)  # several scanline chunks
    write_map(tmp_path / "d.exr", depth, "depth")
    data = (tmp_path / "d.exr").read_bytes()
    (tmp_path / "cut.exr").write_bytes(data[: int(len(data) * keep)])
    done = run_module("convert", "format", tmp_path / "cut.exr", tmp_path / "out.npy", "--json")
    assert done.returncode == 3
    summary = json.loads(done.stdout)  # nothing but the summary on stdout
    assert summary["failures"][0]["reason"].startswith("cannot read this EXR (")
    assert done.stderr == f"{tmp_path / 'cut.exr'}: {summary['failures'][0]['reason']}\n"
