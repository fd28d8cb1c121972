"""prepare_dataset end to end on generated datasets: values against the scene, resume, bad input."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.prepare import prepare_dataset, representable_hint
from sdgdepth_cli.datasets.record import sample_hints_as_authors
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.calibration import KITTI_BASELINE_M
from tests.fixtures.datasets import (
    CROP_H,
    CROP_W,
    CROP_X,
    CROP_Y,
    DATE,
    GENERIC_K,
    GENERIC_SHAPE,
    analytic_depth,
    write_generic,
    write_kitti_completion,
    write_kitti_raw_drive,
    write_val_selection_cropped,
    write_vkitti2,
)

DRIVE = f"{DATE}_drive_0001_sync"


def _check_disparity_matches_depth(entry):
    """Same valid pixels, and disparity = f*b/depth up to the two PNGs' 1/512 rounding."""
    depth = read_map(entry.hint_depth, "depth")
    disparity = read_map(entry.hint_disparity, "disparity")
    np.testing.assert_array_equal(depth > 0, disparity > 0)
    valid = depth > 0
    expected = entry.focal_baseline / depth[valid]
    # depth rounding (<= 1/512 m) propagates as fb/d^2 * 1/512; the disparity PNG adds 1/512 px.
    tolerance = entry.focal_baseline / depth[valid] ** 2 / 512 + 1 / 512 + 1e-4
    assert np.all(np.abs(disparity[valid] - expected) <= tolerance)
    return depth


def test_kitti_raw_hints_match_the_scene(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=2)
    summary = prepare_dataset(tmp_path / "raw", tmp_path / "out")
    assert (summary.layout, summary.layout_detected, len(summary.written), summary.skipped) == ("kitti-raw", True, 2, [])
    entries = read_manifest(tmp_path / "out" / "manifest.jsonl")
    assert [e.id for e in entries] == [f"{DRIVE}/0000000000", f"{DRIVE}/0000000001"]
    entry = entries[0]
    assert (entry.focal_px, entry.height, entry.width) == (721.5377, 375, 1242)
    assert entry.baseline_m == pytest.approx(KITTI_BASELINE_M, rel=1e-12)
    assert entry.hint_depth == tmp_path / "out" / "hints" / DRIVE / "0000000000_depth.png"
    assert entry.left == tmp_path / "raw" / DATE / DRIVE / "image_02" / "data" / "0000000000.png"
    depth = _check_disparity_matches_depth(entry)
    truth = analytic_depth()
    valid = depth > 0
    assert 0.05 < summary.hint_density < 0.09 and valid.sum() > 25000
    relative = np.abs(depth[valid] - truth[valid]) / truth[valid]
    assert np.mean(relative < 0.01) > 0.99
    assert not np.any(depth[valid] > 1.05 * truth[valid])  # no see-through point survives


def test_keep_see_through_leaves_hidden_points(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=1)
    prepare_dataset(tmp_path / "raw", tmp_path / "out", options=LayoutOptions(remove_see_through=False))
    depth = read_map(read_manifest(tmp_path / "out" / "manifest.jsonl")[0].hint_depth)
    truth = analytic_depth()
    assert np.sum(depth > 1.05 * truth + (truth == 0) * 1e9) > 200


def test_kitti_completion_passes_hints_through_and_crops_the_right_view(tmp_path):
    write_kitti_completion(tmp_path, frames=1)
    write_val_selection_cropped(tmp_path, frames=1)
    summary = prepare_dataset(tmp_path, tmp_path / "out")
    assert (summary.layout, len(summary.written), summary.skipped) == ("kitti-completion", 3, [])
    entries = {e.id: e for e in read_manifest(tmp_path / "out" / "manifest.jsonl")}
    train = entries[f"{DRIVE}/0000000005"]
    source = tmp_path / "train" / DRIVE / "proj_depth" / "velodyne_raw" / "image_02" / "0000000005.png"
    codes = cv2.imread(str(source), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(cv2.imread(str(train.hint_depth), cv2.IMREAD_UNCHANGED), codes)  # bit-exact
    _check_disparity_matches_depth(train)
    assert train.gt_depth == tmp_path / "train" / DRIVE / "proj_depth" / "groundtruth" / "image_02" / "0000000005.png"

    stem = f"{DATE}_drive_0002_sync_image_0000000000_image_02"
    cropped = entries[f"val_selection_cropped/{stem}"]
    assert (cropped.height, cropped.width) == (CROP_H, CROP_W)
    assert cropped.focal_px == 721.5377 and cropped.baseline_m == pytest.approx(KITTI_BASELINE_M)
    assert cropped.right == tmp_path / "out" / "images" / "val_selection_cropped" / f"{stem}_right.png"
    raw_right = read_rgb(tmp_path / DATE / f"{DATE}_drive_0002_sync" / "image_03" / "data" / "0000000000.png")
    np.testing.assert_array_equal(read_rgb(cropped.right), raw_right[CROP_Y:, CROP_X : CROP_X + CROP_W])
    assert cropped.gt_depth.parent.name == "groundtruth_depth"


def test_vkitti2_hints_are_sampled_from_ground_truth(tmp_path):
    write_vkitti2(tmp_path / "vk", scenes=(("Scene01", "clone"),), frames=2)
    prepare_dataset(tmp_path / "vk", tmp_path / "a")
    prepare_dataset(tmp_path / "vk", tmp_path / "b", options=LayoutOptions(hint_density=0.05, seed=0))
    prepare_dataset(tmp_path / "vk", tmp_path / "c", options=LayoutOptions(hint_density=0.01, seed=7))
    a, b, c = (read_manifest(tmp_path / name / "manifest.jsonl") for name in "abc")
    codes = cv2.imread(str(tmp_path / "vk/Scene01/clone/frames/depth/Camera_0/depth_00000.png"), cv2.IMREAD_UNCHANGED)
    truth = np.where(codes == 65535, 0, codes / 100).astype(np.float32)
    gt = read_map(a[0].gt_depth)
    np.testing.assert_array_equal(gt, truth)  # EXR keeps centimetres exactly, sky = no value
    hint = _check_disparity_matches_depth(a[0])
    assert np.count_nonzero(hint) == round(0.05 * hint.size)
    np.testing.assert_allclose(hint[hint > 0], truth[hint > 0], atol=1 / 512)
    np.testing.assert_array_equal(read_map(b[0].hint_depth), hint)  # same seed, same hints
    other_frame = read_map(a[1].hint_depth)
    assert np.any((other_frame > 0) != (hint > 0))  # each frame draws its own pixels
    sparse = read_map(c[0].hint_depth)
    assert np.count_nonzero(sparse) == round(0.01 * hint.size)
    assert a[0].baseline_m == pytest.approx(0.532725)


def test_generic_point_clouds_and_depth_images(tmp_path):
    truth = write_generic(tmp_path / "rig")
    summary = prepare_dataset(tmp_path / "rig", tmp_path / "out")
    assert summary.layout == "generic" and len(summary.written) == 3 and not summary.skipped
    entries = {e.id: e for e in read_manifest(tmp_path / "out" / "manifest.jsonl")}
    from_bin = _check_disparity_matches_depth(entries["frame_bin"])
    from_npy = read_map(entries["frame_npy"].hint_depth)
    np.testing.assert_allclose(from_npy, from_bin, atol=1 / 256)
    scene = truth["frame_bin"]
    valid = from_bin > 0
    # A point is at most half a pixel from the pixel centre it lands on: allow the scene's depth
    # change over that distance (steepest slope around the pixel, plus PNG rounding), except
    # across the scene's depth edges.
    slope = sum(cv2.dilate(np.abs(g), np.ones((3, 3))) for g in np.gradient(scene))
    tolerance = 0.5 * slope + 1 / 256
    edge = cv2.dilate(scene, np.ones((3, 3))) > 1.05 * cv2.erode(scene, np.ones((3, 3)))
    assert valid.sum() > 3000
    assert np.all(np.abs(from_bin - scene)[valid & ~edge] <= tolerance[valid & ~edge])
    png_hint = read_map(entries["frame_png"].hint_depth)
    np.testing.assert_array_equal(png_hint, read_map(tmp_path / "rig" / "lidar" / "frame_png.png"))
    assert (entries["frame_png"].height, entries["frame_png"].width) == GENERIC_SHAPE
    assert entries["frame_png"].focal_px == GENERIC_K[0, 0]


def test_rerun_resumes_and_overwrite_redoes(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=2)
    prepare_dataset(tmp_path / "raw", tmp_path / "out", limit=1)
    first = tmp_path / "out" / "hints" / DRIVE / "0000000000_depth.png"
    os.utime(first, (1, 1))
    summary = prepare_dataset(tmp_path / "raw", tmp_path / "out")
    assert summary.reused == [f"{DRIVE}/0000000000"] and summary.written == [f"{DRIVE}/0000000001"]
    assert first.stat().st_mtime == 1
    assert len(read_manifest(tmp_path / "out" / "manifest.jsonl")) == 2
    first.unlink()  # a lost output file is redone
    assert prepare_dataset(tmp_path / "raw", tmp_path / "out").written == [f"{DRIVE}/0000000000"]
    summary = prepare_dataset(tmp_path / "raw", tmp_path / "out", overwrite=True)
    assert len(summary.written) == 2 and first.stat().st_mtime > 1


def test_manifest_merges_entries_of_earlier_runs(tmp_path):
    write_kitti_completion(tmp_path, frames=1)
    prepare_dataset(tmp_path, tmp_path / "out", options=LayoutOptions(splits=("train",)))
    prepare_dataset(tmp_path, tmp_path / "out", options=LayoutOptions(splits=("val",)))
    ids = [e.id for e in read_manifest(tmp_path / "out" / "manifest.jsonl")]
    assert ids == [f"{DATE}_drive_0001_sync/0000000005", f"{DATE}_drive_0002_sync/0000000005"]


def test_manifest_is_kept_when_a_run_is_interrupted(tmp_path, monkeypatch):
    import sdgdepth_cli.datasets.prepare as module

    write_kitti_raw_drive(tmp_path / "raw", 1, frames=3)
    real = module.prepare_frame
    calls = []

    def interrupted(record, out_dir, checks):
        calls.append(record.id)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(record, out_dir, checks)

    monkeypatch.setattr(module, "prepare_frame", interrupted)
    with pytest.raises(KeyboardInterrupt):
        prepare_dataset(tmp_path / "raw", tmp_path / "out")
    assert [e.id for e in read_manifest(tmp_path / "out" / "manifest.jsonl")] == [f"{DRIVE}/0000000000"]


def test_broken_existing_manifest_stops_the_run_untouched(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=1)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "manifest.jsonl").write_text("{not json\n")
    with pytest.raises(InputError, match=r"manifest.jsonl:1: not valid JSON"):
        prepare_dataset(tmp_path / "raw", tmp_path / "out")
    assert (tmp_path / "out" / "manifest.jsonl").read_text() == "{not json\n"


# --- bad input: each frame's problem is one line naming the file; the other frames are written ---


def _prepare_with_one_bad_frame(tmp_path, spoil):
    drive = write_kitti_raw_drive(tmp_path / "raw", 1, frames=2)
    spoil(drive)
    summary = prepare_dataset(tmp_path / "raw", tmp_path / "out")
    return summary, drive


def test_missing_calibration_file(tmp_path):
    summary, drive = _prepare_with_one_bad_frame(tmp_path, lambda d: (d.parent / "calib_velo_to_cam.txt").unlink())
    assert summary.written == [] and len(summary.skipped) == 2
    assert summary.skipped[0].reason == f"{drive.parent / 'calib_velo_to_cam.txt'}: calibration file not found"


def test_point_file_of_wrong_size(tmp_path):
    def spoil(drive):
        path = drive / "velodyne_points" / "data" / "0000000001.bin"
        path.write_bytes(path.read_bytes()[:-4])

    summary, drive = _prepare_with_one_bad_frame(tmp_path, spoil)
    assert summary.written == [f"{DRIVE}/0000000000"]
    [skipped] = summary.skipped
    assert skipped.id == f"{DRIVE}/0000000001"
    assert skipped.reason.startswith(f"{drive / 'velodyne_points' / 'data' / '0000000001.bin'}: size ")
    assert "not a multiple of 16" in skipped.reason and "\n" not in skipped.reason
    assert [e.id for e in read_manifest(tmp_path / "out" / "manifest.jsonl")] == [f"{DRIVE}/0000000000"]


def test_left_right_size_mismatch(tmp_path):
    def spoil(drive):
        path = drive / "image_03" / "data" / "0000000001.png"
        cv2.imwrite(str(path), cv2.imread(str(path))[:-10])

    summary, drive = _prepare_with_one_bad_frame(tmp_path, spoil)
    [skipped] = summary.skipped
    assert skipped.reason == f"{drive / 'image_03' / 'data' / '0000000001.png'}: right image is 1242x365 but the left image is 1242x375"


def test_unreadable_image(tmp_path):
    summary, drive = _prepare_with_one_bad_frame(
        tmp_path, lambda d: (d / "image_02" / "data" / "0000000000.png").write_bytes(b"\x89PNG broken")
    )
    [skipped] = summary.skipped
    assert skipped.reason == f"{drive / 'image_02' / 'data' / '0000000000.png'}: cannot decode this image"
    assert summary.written == [f"{DRIVE}/0000000001"]


def test_missing_right_image_and_scan(tmp_path):
    def spoil(drive):
        (drive / "image_03" / "data" / "0000000000.png").unlink()
        (drive / "velodyne_points" / "data" / "0000000001.bin").unlink()

    summary, drive = _prepare_with_one_bad_frame(tmp_path, spoil)
    reasons = [s.reason for s in summary.skipped]
    assert reasons == [
        f"{drive / 'image_03' / 'data' / '0000000000.png'}: file not found",
        f"{drive / 'velodyne_points' / 'data' / '0000000001.bin'}: point file not found",
    ]


def test_hint_of_other_size_and_eight_bit_hint(tmp_path):
    write_kitti_completion(tmp_path, frames=2)
    hints = tmp_path / "train" / DRIVE / "proj_depth" / "velodyne_raw" / "image_02"
    cv2.imwrite(str(hints / "0000000005.png"), np.zeros((370, 1242), np.uint16))
    cv2.imwrite(str(hints / "0000000006.png"), np.zeros((375, 1242), np.uint8))
    summary = prepare_dataset(tmp_path, tmp_path / "out", options=LayoutOptions(splits=("train",)))
    assert [s.reason for s in summary.skipped] == [
        f"{hints / '0000000005.png'}: sparse depth is 1242x370 but the left image is 1242x375",
        f"{hints / '0000000006.png'}: expected a 16-bit PNG (value = x * 256), got uint8 pixels",
    ]


def test_cropped_frames_without_right_view_are_listed(tmp_path):
    write_val_selection_cropped(tmp_path, frames=2, right=False)
    summary = prepare_dataset(tmp_path, tmp_path / "out")
    assert summary.written == [] and len(summary.skipped) == 2
    assert "no right image (KITTI's val_selection_cropped has none" in summary.skipped[0].reason
    assert read_manifest(tmp_path / "out" / "manifest.jsonl", allow_empty=True) == []


def test_hints_beyond_png_range_are_dropped_in_both_maps():
    fb = 721.5377 * 0.5327
    depth = np.array([[300.0, 100.0, fb / 300, 0.0]], dtype=np.float32)
    assert representable_hint(depth, fb).tolist() == [[0.0, 100.0, 0.0, 0.0]]


def test_summary_json_shape(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=1)
    summary = prepare_dataset(tmp_path / "raw", tmp_path / "out")
    record = json.loads(json.dumps(summary.to_json()))
    assert set(record) == {"layout", "layout_detected", "manifest", "frames", "written", "reused", "redone", "skipped", "hint_density", "frame_warnings"}


def test_ground_truth_of_other_size(tmp_path):
    write_kitti_completion(tmp_path, frames=1)
    gt = tmp_path / "val" / f"{DATE}_drive_0002_sync" / "proj_depth" / "groundtruth" / "image_02" / "0000000005.png"
    cv2.imwrite(str(gt), np.zeros((375, 1000), np.uint16))
    summary = prepare_dataset(tmp_path, tmp_path / "out")
    assert [s.reason for s in summary.skipped] == [f"{gt}: ground truth is 1000x375 but the left image is 1242x375"]
    assert summary.written == [f"{DATE}_drive_0001_sync/0000000005"]


def test_generic_rig_without_calibration(tmp_path):
    write_generic(tmp_path, kinds=("bin", "png"))
    (tmp_path / "calib.json").unlink()
    summary = prepare_dataset(tmp_path, tmp_path / "out")
    assert [s.reason for s in summary.skipped] == [
        f"{tmp_path / 'calib.json'}: calibration file not found (nor {tmp_path / 'calib' / f'frame_{k}.json'})"
        for k in ("bin", "png")
    ]


def test_generic_point_cloud_needs_K_and_T(tmp_path):
    write_generic(tmp_path, kinds=("bin",))
    (tmp_path / "calib.json").write_text(json.dumps({"fx": 400.0, "baseline": 0.3}))
    [skipped] = prepare_dataset(tmp_path, tmp_path / "out").skipped
    assert skipped.reason == (
        f"{tmp_path / 'lidar' / 'frame_bin.bin'}: cannot project: {tmp_path / 'calib.json'}: "
        "no camera matrix K: needed to project LiDAR points into the image"
    )


def _authors_draw(codes: np.ndarray, density: float) -> np.ndarray:
    """The authors' procedure as written in their dataset code: global generator reseeded with
    1000, choice over np.nonzero of their validity mask, int(H * W * density) pixels."""
    depth = (codes / 100).astype(np.float32)
    valid = (depth > 0) & (depth < 655)
    state = np.random.get_state()
    np.random.seed(1000)
    rows, cols = np.nonzero(valid)
    picked = np.random.choice(rows.size, size=int(valid.shape[-2] * valid.shape[-1] * density), replace=False)
    np.random.set_state(state)
    mask = np.zeros(valid.shape, bool)
    mask[rows[picked], cols[picked]] = True
    return mask


def test_vkitti2_authors_hint_sampling_picks_their_pixels(tmp_path):
    write_vkitti2(tmp_path / "vk", scenes=(("Scene01", "clone"),), frames=2)
    options = LayoutOptions(hint_density=0.05, seed=5, hint_sampling="authors")
    prepare_dataset(tmp_path / "vk", tmp_path / "out", options=options)
    entries = read_manifest(tmp_path / "out" / "manifest.jsonl")
    for entry, number in zip(entries, ("00000", "00001")):
        codes = cv2.imread(str(tmp_path / f"vk/Scene01/clone/frames/depth/Camera_0/depth_{number}.png"), cv2.IMREAD_UNCHANGED)
        hint = read_map(entry.hint_depth)
        np.testing.assert_array_equal(hint > 0, _authors_draw(codes, 0.05))


def test_authors_hint_sampling_keeps_every_pixel_when_too_few_are_valid():
    depth = np.zeros((4, 5), np.float32)
    depth[0, :3] = (1.0, 2.0, 655.2)  # 655.2 m counts as no value for the authors' reader
    hints = sample_hints_as_authors(depth, 0.5)
    np.testing.assert_array_equal(hints[0, :3], [1.0, 2.0, 0.0])
    assert np.count_nonzero(hints) == 2


def test_an_unknown_hint_sampling_is_an_input_error(tmp_path):
    write_vkitti2(tmp_path / "vk", scenes=(("Scene01", "clone"),), frames=1)
    with pytest.raises(InputError, match="unknown hint sampling 'paper' \\(use per-frame, authors\\)"):
        prepare_dataset(tmp_path / "vk", tmp_path / "out", options=LayoutOptions(hint_sampling="paper"))
