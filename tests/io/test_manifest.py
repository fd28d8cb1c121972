"""The manifest schema: round trip, relative paths, and rejection of bad lines and ids."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.manifest import ManifestEntry, read_manifest, write_manifest


def _entry(root: Path, frame_id: str = "drive/0001", gt: bool = True) -> ManifestEntry:
    return ManifestEntry(
        id=frame_id,
        left=root / "l.png",
        right=root / "r.png",
        hint_depth=root / "hints/d.png",
        hint_disparity=root / "hints/p.png",
        gt_depth=root / "gt.png" if gt else None,
        focal_px=721.5,
        baseline_m=0.54,
        height=375,
        width=1242,
    )


def test_round_trip_with_relative_and_absolute_paths(tmp_path):
    entries = [_entry(tmp_path), _entry(Path("/elsewhere"), "b", gt=False)]
    write_manifest(tmp_path / "manifest.jsonl", entries)
    lines = [json.loads(s) for s in (tmp_path / "manifest.jsonl").read_text().splitlines()]
    assert lines[0]["left"] == "l.png" and lines[0]["hint_depth"] == "hints/d.png"
    assert lines[1]["left"] == "/elsewhere/l.png" and "gt_depth" not in lines[1]
    back = read_manifest(tmp_path / "manifest.jsonl")
    assert [(e.id, e.left, e.gt_depth) for e in back] == [
        ("drive/0001", tmp_path / "l.png", tmp_path / "gt.png"),
        ("b", Path("/elsewhere/l.png"), None),
    ]
    assert back[0].focal_baseline == pytest.approx(721.5 * 0.54)


def test_bad_lines_name_file_and_line(tmp_path):
    path = tmp_path / "manifest.jsonl"
    path.write_text('{"id": "a"}\n')
    with pytest.raises(InputError, match=r"manifest.jsonl:1: missing field\(s\) left"):
        read_manifest(path)
    path.write_text("\n{not json\n")
    with pytest.raises(InputError, match="manifest.jsonl:2: not valid JSON"):
        read_manifest(path)


def _line(root: Path, **changes) -> str:
    record = json.loads(json.dumps({**{k: str(v) if isinstance(v, Path) else v
                                       for k, v in _entry(root).__dict__.items()}, **changes}))
    return json.dumps(record)


def test_a_repeated_id_names_both_lines(tmp_path):
    path = tmp_path / "manifest.jsonl"
    path.write_text(_line(tmp_path) + "\n" + _line(tmp_path, id="drive/0002") + "\n" + _line(tmp_path) + "\n")
    with pytest.raises(InputError, match=r"manifest.jsonl:3: frame id 'drive/0001' repeats line 1"):
        read_manifest(path)


@pytest.mark.parametrize("content", [b"\xff\xfe{\"id\": 1}\n", bytes(range(256)) * 4])
def test_non_utf8_and_random_bytes_are_one_line_errors(tmp_path, content):
    path = tmp_path / "manifest.jsonl"
    path.write_bytes(content)
    with pytest.raises(InputError, match=r"manifest.jsonl: not a UTF-8 text manifest \(byte 0x"):
        read_manifest(path)


def test_random_ascii_is_not_json(tmp_path):
    path = tmp_path / "manifest.jsonl"
    path.write_bytes(bytes(range(32, 127)) * 3)
    with pytest.raises(InputError, match=r"manifest.jsonl:1: not valid JSON"):
        read_manifest(path)


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"focal_px": True}, "focal_px must be a finite number, got True"),
        ({"focal_px": "721"}, "focal_px must be a finite number"),
        ({"focal_px": 1e308}, "focal_px 1e+308 px is outside the plausible range 1 to 100000 px"),
        ({"baseline_m": 1e-30}, "baseline_m 1e-30 m is outside the plausible range 0.001 to 10 m"),
        ({"height": 0}, "height must be a positive whole number"),
        ({"width": 12.5}, "width must be a positive whole number"),
        ({"id": 7}, "id must be a string"),
        ({"left": None}, "missing field(s) left"),
        ({"right": ""}, "right must be a file path"),
    ],
)
def test_implausible_values_name_line_and_range(tmp_path, change, problem):
    path = tmp_path / "manifest.jsonl"
    record = json.loads(_line(tmp_path))
    record.update(change)
    if change.get("left", "x") is None:
        del record["left"]
    path.write_text(json.dumps(record) + "\n")
    with pytest.raises(InputError) as info:
        read_manifest(path)
    assert str(info.value).startswith(f"{path}:1: ") and problem in str(info.value)


def test_an_empty_manifest_is_an_error_unless_allowed(tmp_path):
    path = tmp_path / "manifest.jsonl"
    path.write_text("\n  \n")
    with pytest.raises(InputError, match="manifest lists no frames"):
        read_manifest(path)
    assert read_manifest(path, allow_empty=True) == []


@pytest.mark.parametrize("field", ["left", "right", "hint_depth", "hint_disparity"])
def test_a_null_file_field_is_refused_naming_the_line(tmp_path, field):
    path = tmp_path / "manifest.jsonl"
    path.write_text(_line(tmp_path, **{field: None}) + "\n")
    with pytest.raises(InputError, match=rf"manifest.jsonl:1: {field} must be a file path, got None"):
        read_manifest(path)
    path.write_text(_line(tmp_path, gt_depth=None) + "\n")
    assert read_manifest(path)[0].gt_depth is None  # the one optional file


def test_the_principal_point_is_optional_and_checked(tmp_path):
    from dataclasses import replace

    entry = replace(_entry(tmp_path), principal_point=(609.5, 172.8))
    write_manifest(tmp_path / "m.jsonl", [entry, _entry(tmp_path, "drive/0002")])
    first, second = read_manifest(tmp_path / "m.jsonl")
    assert first.principal_point == (609.5, 172.8) and second.principal_point is None
    assert "principal_point" not in json.loads((tmp_path / "m.jsonl").read_text().splitlines()[1])
    for bad in ([1.0], [1.0, "x"], [1.0, float("nan")], "609,172"):
        record = json.loads((tmp_path / "m.jsonl").read_text().splitlines()[0])
        record["principal_point"] = bad
        (tmp_path / "bad.jsonl").write_text(json.dumps(record) + "\n")
        with pytest.raises(InputError, match=r"bad.jsonl:1: principal_point must be \[cx, cy\] in pixels"):
            read_manifest(tmp_path / "bad.jsonl")


def test_the_lidar_transform_is_optional_and_checked(tmp_path):
    from dataclasses import replace

    transform = ((0.0, -1.0, 0.0, 0.1), (0.0, 0.0, -1.0, -0.2), (1.0, 0.0, 0.0, -0.3), (0.0, 0.0, 0.0, 1.0))
    write_manifest(tmp_path / "m.jsonl", [replace(_entry(tmp_path), T_cam_lidar=transform), _entry(tmp_path, "drive/0002")])
    first, second = read_manifest(tmp_path / "m.jsonl")
    assert first.T_cam_lidar == transform and second.T_cam_lidar is None
    assert "T_cam_lidar" not in json.loads((tmp_path / "m.jsonl").read_text().splitlines()[1])
    for bad in ([[1.0, 0.0], [0.0, 1.0]], [[1, 0, 0, 0]] * 3 + [[1, 0, 0, 0]], [[True] * 4] * 4, "eye(4)",
                [[float("nan")] * 4] * 4):
        record = json.loads((tmp_path / "m.jsonl").read_text().splitlines()[0])
        record["T_cam_lidar"] = bad
        (tmp_path / "bad.jsonl").write_text(json.dumps(record) + "\n")
        with pytest.raises(InputError, match=r"bad.jsonl:1: T_cam_lidar must be a"):
            read_manifest(tmp_path / "bad.jsonl")
