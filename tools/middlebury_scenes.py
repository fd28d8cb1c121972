"""The real Middlebury scenes of ``eval_real --scenes`` and the real-domain training, as scene
folders that ``sdgdepth prepare --layout middlebury`` reads.

    python -m tools.middlebury_scenes --acv ACV --sgm SGM --out runs/middlebury [--check]

``ACV`` and ``SGM`` are checkouts of two public repositories that carry Middlebury scenes (research
data of Scharstein et al.: cite "A taxonomy and evaluation of dense two-frame stereo correspondence
algorithms", IJCV 2002; "High-accuracy stereo depth maps using structured light", CVPR 2003;
"Learning conditional random fields for stereo", CVPR 2007): ``r09921135/acv`` (``hw4/testdata/``:
Tsukuba, Venus, Teddy, Cones) and ``ethan-li-coding/SemiGlobalMatching`` (``Data/``: Cloth3,
Reindeer, Wood2 at half size). Nothing of them is committed to this project.

Each scene folder gets its two views, its ground truth and a ``calib.txt`` with the focal length,
the baseline and the ground truth's scale (:data:`SCENES`). The 2005/2006 scenes' rig is published
(f = 3740 px at full size, B = 160 mm; half size 1870 px); the 2001/2003 scenes publish none, so
they get the 2005/2006 rig at the quarter size of Teddy and Cones (935 px, 160 mm), which sets the
depth's unit, not its shape. ``--check`` warps each right view by its ground truth and prints the
photometric error at the stated scale beside half and twice it: the stated scale must be the least
(a wrong pairing or scale shows here). Prints one JSON line per scene.
"""

from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common.harness import BenchmarkError
from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.io.images import read_image, read_rgb

BASELINE_MM = 160.0


@dataclass(frozen=True)
class Scene:
    """Where a scene's files are in its repository, and its calibration."""

    name: str
    repository: str
    folder: str
    left: str
    right: str
    truth: str
    scale: float
    focal_px: float


SCENES = (
    Scene("tsukuba", "acv", "hw4/testdata/tsukuba", "im3.png", "im4.png", "disp3.pgm", 16, 935.0),
    Scene("venus", "acv", "hw4/testdata/venus", "im2.png", "im6.png", "disp2.pgm", 8, 935.0),
    Scene("teddy", "acv", "hw4/testdata/teddy", "im2.png", "im6.png", "disp2.png", 4, 935.0),
    Scene("cones", "acv", "hw4/testdata/cones", "im2.png", "im6.png", "disp2.png", 4, 935.0),
    Scene("cloth3", "sgm", "Data/Cloth3", "view1.png", "view5.png", "disp1.png", 2, 1870.0),
    Scene("reindeer", "sgm", "Data/Reindeer", "view1.png", "view5.png", "disp1.png", 2, 1870.0),
    Scene("wood2", "sgm", "Data/Wood2", "view1.png", "view5.png", "disp1.png", 2, 1870.0),
)
"""The named scenes (Cones is in both repositories: one copy is enough)."""


def warp_error(left: np.ndarray, right: np.ndarray, disparity: np.ndarray) -> float:
    """Mean absolute grey difference between ``left`` and ``right`` read at ``x - disparity``, over
    the pixels with a disparity whose match lies inside the right view."""
    height, width = disparity.shape
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    source = xs - disparity
    grey = lambda image: cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)  # noqa: E731
    warped = cv2.remap(grey(right), source, ys, cv2.INTER_LINEAR)
    valid = (disparity > 0) & (source >= 0)
    return float(np.abs(grey(left) - warped)[valid].mean())


def write_scene(scene: Scene, source: Path, out: Path, check: bool) -> dict[str, object]:
    """Copy ``scene`` from its repository checkout ``source`` into ``out/<name>`` with a ``calib.txt``;
    with ``check`` its warp errors at half, the stated and twice the scale."""
    folder = source / scene.folder
    missing = [name for name in (scene.left, scene.right, scene.truth) if not (folder / name).is_file()]
    if missing:
        raise BenchmarkError(f"{folder}: missing {', '.join(missing)} (is {source} the {scene.repository} checkout?)")
    target = out / scene.name
    target.mkdir(parents=True, exist_ok=True)
    for name in (scene.left, scene.right, scene.truth):
        shutil.copyfile(folder / name, target / name)
    left, right = read_rgb(target / scene.left), read_rgb(target / scene.right)
    f, cx, cy = scene.focal_px, (left.shape[1] - 1) / 2, (left.shape[0] - 1) / 2  # no principal point published
    write_text_atomic(target / "calib.txt", f"cam0=[{f} 0 {cx}; 0 {f} {cy}; 0 0 1]\n"
                                            f"baseline={BASELINE_MM}\ndoffs=0\ndisp_scale={scene.scale:g}\n")
    line: dict[str, object] = {"scene": scene.name, "folder": str(target)}
    if check:
        values = read_image(target / scene.truth, cv2.IMREAD_GRAYSCALE, "ground truth").astype(np.float32)
        line["warp_error"] = {f"x{factor:g}": round(warp_error(left, right, values / (scene.scale * factor)), 2)
                              for factor in (0.5, 1.0, 2.0)}
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--acv", type=Path, required=True, help="checkout of r09921135/acv")
    parser.add_argument("--sgm", type=Path, required=True, help="checkout of ethan-li-coding/SemiGlobalMatching")
    parser.add_argument("--out", type=Path, required=True, help="folder to write the scene folders into")
    parser.add_argument("--check", action="store_true", help="print each pairing's warp error at three scales")
    args = parser.parse_args()
    sources = {"acv": args.acv, "sgm": args.sgm}
    try:
        for scene in SCENES:
            print(json.dumps(write_scene(scene, sources[scene.repository], args.out, args.check)), flush=True)
    except BenchmarkError as exc:
        raise SystemExit(f"middlebury_scenes: {exc}") from None


if __name__ == "__main__":
    main()
