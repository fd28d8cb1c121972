"""Layout detection and frame enumeration for each supported dataset layout."""

from __future__ import annotations

import json

import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets import LAYOUTS, detect_layout, open_layout
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.record import DepthImageHint, PointCloudHint, SampledHint
from tests.fixtures.datasets import (
    DATE,
    write_generic,
    write_kitti_completion,
    write_kitti_raw_drive,
    write_val_selection_cropped,
    write_vkitti2,
)


@pytest.fixture(scope="module")
def kitti_raw_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitti_raw")
    write_kitti_raw_drive(root, 1, frames=2)
    write_kitti_raw_drive(root, 5, frames=1)
    return root


@pytest.fixture(scope="module")
def completion_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("completion")
    write_kitti_completion(root, frames=2)
    write_val_selection_cropped(root, frames=2)
    return root


@pytest.fixture(scope="module")
def vkitti2_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("vkitti2")
    write_vkitti2(root, scenes=(("Scene01", "clone"), ("Scene01", "fog"), ("Scene06", "clone")), frames=1)
    return root


def test_auto_detection_names_each_layout(kitti_raw_root, completion_root, vkitti2_root, tmp_path):
    write_generic(tmp_path, kinds=("png",))
    assert detect_layout(kitti_raw_root) == "kitti-raw"
    assert detect_layout(kitti_raw_root / DATE) == "kitti-raw"
    assert detect_layout(kitti_raw_root / DATE / f"{DATE}_drive_0001_sync") == "kitti-raw"
    assert detect_layout(completion_root) == "kitti-completion"
    assert detect_layout(vkitti2_root) == "vkitti2"
    assert detect_layout(tmp_path) == "generic"


def test_unknown_folder_is_reported(tmp_path):
    (tmp_path / "photos").mkdir()
    with pytest.raises(InputError, match=f"^{tmp_path}: no known dataset layout here"):
        detect_layout(tmp_path)
    with pytest.raises(InputError, match="folder not found"):
        detect_layout(tmp_path / "nowhere")


def test_kitti_raw_frames(kitti_raw_root):
    opened = open_layout(kitti_raw_root)
    assert (opened.name, opened.detected) == ("kitti-raw", True)
    assert [f.id for f in opened.frames] == [
        f"{DATE}_drive_0001_sync/0000000000",
        f"{DATE}_drive_0001_sync/0000000001",
        f"{DATE}_drive_0005_sync/0000000000",
    ]
    frame = opened.frames[1]
    assert frame.left.parts[-3:] == ("image_02", "data", "0000000001.png")
    assert frame.right.parts[-3:] == ("image_03", "data", "0000000001.png")
    assert isinstance(frame.hint, PointCloudHint) and frame.hint.path.name == "0000000001.bin"
    assert frame.calibration().T_cam_lidar is not None
    drive_only = open_layout(kitti_raw_root, options=LayoutOptions(splits=(f"{DATE}_drive_0005_sync",)))
    assert [f.id for f in drive_only.frames] == [f"{DATE}_drive_0005_sync/0000000000"]
    with pytest.raises(InputError, match="unknown split 'val' for layout kitti-raw"):
        open_layout(kitti_raw_root, options=LayoutOptions(splits=("val",)))


def test_kitti_completion_splits(completion_root):
    everything = open_layout(completion_root).frames
    assert len(everything) == 6
    train = open_layout(completion_root, "kitti-completion", LayoutOptions(splits=("train",))).frames
    assert [f.id for f in train] == [f"{DATE}_drive_0001_sync/0000000005", f"{DATE}_drive_0001_sync/0000000006"]
    assert isinstance(train[0].hint, DepthImageHint)
    assert train[0].hint.path.as_posix().endswith("proj_depth/velodyne_raw/image_02/0000000005.png")
    assert train[0].gt.path.as_posix().endswith("proj_depth/groundtruth/image_02/0000000005.png")
    assert train[0].left == completion_root / DATE / f"{DATE}_drive_0001_sync" / "image_02" / "data" / "0000000005.png"
    cropped = open_layout(completion_root, options=LayoutOptions(splits=("val_selection_cropped",))).frames
    assert [f.id for f in cropped] == [
        f"val_selection_cropped/{DATE}_drive_0002_sync_image_{i:010d}_image_02" for i in range(2)
    ]
    assert cropped[0].unavailable is None and cropped[0].right_crop() == (13, 23)
    assert cropped[0].calibration().K[0, 2] == pytest.approx(596.5593)
    with pytest.raises(InputError, match="unknown split 'test' for layout kitti-completion"):
        open_layout(completion_root, options=LayoutOptions(splits=("test",)))


def test_kitti_completion_val_is_the_val_drives_and_disjoint_from_train(completion_root):
    def ids(*splits):
        return [f.id for f in open_layout(completion_root, options=LayoutOptions(splits=splits)).frames]

    val = ids("val")
    assert val == [f"{DATE}_drive_0002_sync/0000000005", f"{DATE}_drive_0002_sync/0000000006"]
    assert not set(val) & set(ids("train")) and not set(val) & set(ids("val_selection_cropped"))
    assert sorted(ids("train", "val", "val_selection_cropped")) == sorted(ids())


def test_kitti_completion_with_separate_raw_root(tmp_path):
    root, raw = tmp_path / "depth", tmp_path / "raw"
    write_kitti_completion(root, raw_root=raw, frames=1)
    frames = open_layout(root, options=LayoutOptions(splits=("val",))).frames
    assert frames[0].unavailable.endswith("give the raw KITTI folder with --raw-root)")
    frames = open_layout(root, options=LayoutOptions(splits=("val",), raw_root=raw)).frames
    assert frames[0].unavailable is None and frames[0].left.is_relative_to(raw)
    assert frames[0].calibration().focal_px == 721.5377


def test_cropped_selection_without_right_images_says_why(tmp_path):
    write_val_selection_cropped(tmp_path, frames=1, right=False)
    frame = open_layout(tmp_path).frames[0]
    assert "no right image (KITTI's val_selection_cropped has none" in frame.unavailable


def test_vkitti2_frames_and_splits(vkitti2_root):
    frames = open_layout(vkitti2_root).frames
    assert [f.id for f in frames] == ["Scene01/clone/00000", "Scene01/fog/00000", "Scene06/clone/00000"]
    assert isinstance(frames[0].hint, SampledHint) and frames[0].hint.density == 0.05
    assert frames[0].gt.encoding == "vkitti2_cm"
    assert frames[0].right.parts[-2:] == ("Camera_1", "rgb_00000.jpg")
    assert frames[0].calibration().baseline_m == pytest.approx(0.532725)

    def ids(*splits):
        return [f.id for f in open_layout(vkitti2_root, options=LayoutOptions(splits=splits)).frames]

    assert ids("train") == ["Scene01/clone/00000", "Scene01/fog/00000"]
    assert ids("test") == ["Scene06/clone/00000"]
    assert ids("clone") == ["Scene01/clone/00000", "Scene06/clone/00000"]
    assert ids("Scene01/fog") == ["Scene01/fog/00000"]
    with pytest.raises(InputError, match="unknown split 'Scene99'"):
        ids("Scene99")


def test_vkitti2_paper_test_selection_is_one_variation_of_the_test_scenes(tmp_path):
    # The authors evaluate on 15-deg-left of Scene06, Scene18 and Scene20 (docs/guide/reproduce.md).
    scenes = [(scene, variation) for scene in ("Scene01", "Scene06", "Scene18", "Scene20") for variation in ("15-deg-left", "clone")]
    write_vkitti2(tmp_path, scenes=scenes, frames=1)
    splits = ("Scene06/15-deg-left", "Scene18/15-deg-left", "Scene20/15-deg-left")
    frames = open_layout(tmp_path, options=LayoutOptions(splits=splits)).frames
    assert [f.id for f in frames] == [f"{scene}/15-deg-left/00000" for scene in ("Scene06", "Scene18", "Scene20")]
    test = [f.id for f in open_layout(tmp_path, options=LayoutOptions(splits=("test",))).frames]
    assert len(test) == 6 and not any(i.startswith("Scene01") for i in test)


def test_generic_matching_by_stem(tmp_path):
    write_generic(tmp_path, kinds=("bin", "png"))
    (tmp_path / "left" / "lonely.png").write_bytes((tmp_path / "left" / "frame_png.png").read_bytes())
    (tmp_path / "lidar" / "frame_png.npy").write_bytes(b"")
    frames = {f.id: f for f in open_layout(tmp_path).frames}
    assert isinstance(frames["frame_bin"].hint, PointCloudHint) and frames["frame_bin"].unavailable is None
    assert "no right image with this stem" in frames["lonely"].unavailable
    assert "several LiDAR files share this stem (frame_png.npy, frame_png.png)" in frames["frame_png"].unavailable


def test_generic_per_frame_calibration_wins(tmp_path):
    write_generic(tmp_path, kinds=("png",))
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "frame_png.json").write_text(json.dumps({"fx": 410.0, "baseline": 0.25}))
    frame = open_layout(tmp_path).frames[0]
    assert frame.calibration().focal_px == 410.0


def test_every_layout_module_has_the_interface():
    for name, module in LAYOUTS.items():
        assert module.NAME == name and callable(module.detect) and callable(module.list_frames)
        assert isinstance(module.SPLITS_HELP, str)
