"""Real photographs for ``sdgdepth synth --scenes flying``: Debian's wallpapers and OpenCV's samples.

    python -m tools.fetch_photographs --out photos [--cache runs/packages]

Takes every wallpaper of ``plasma-workspace-wallpapers`` (its largest picture, the light variant)
and the photographs among the ``opencv-doc`` sample images (:data:`OPENCV_PHOTOGRAPHS`; never the
Aloe pair, which is kept for evaluation), and writes them as JPEG (quality 95) into ``--out``,
named ``<package>-<name>.jpg``. The packages are fetched with ``apt-get download`` and unpacked
once into ``--cache``. Prints one JSON line: the photographs written and their packages.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2

from benchmarks.common.debian_packages import PackageError, unpacked_package
from sdgdepth_cli.io.images import read_rgb, write_rgb

WALLPAPERS = "plasma-workspace-wallpapers"
OPENCV_SAMPLES = "opencv-doc"
OPENCV_FOLDER = "usr/share/doc/opencv-doc/examples/data"
OPENCV_PHOTOGRAPHS = (
    "aero1.jpg", "apple.jpg", "baboon.jpg", "basketball1.png", "board.jpg", "box_in_scene.png", "building.jpg",
    "butterfly.jpg", "cards.png", "ela_original.jpg", "fruits.jpg", "graf1.png", "home.jpg", "leuvenA.jpg",
    "licenseplate_motion.jpg", "messi5.jpg", "orange.jpg", "pca_test1.jpg", "rubberwhale1.png", "squirrel_cls.jpg",
    "starry_night.jpg", "stuff.jpg",
)
"""OpenCV's sample images that are photographs (one of each pair), without charts, text, logos
and calibration boards; ``aloe*`` is left out on purpose: it is the evaluation frame."""


def wallpaper_pictures(root: Path) -> list[tuple[str, Path]]:
    """Each wallpaper's largest picture (``contents/images/``, not the dark variant) by name."""
    chosen = []
    for folder in sorted((root / "usr/share/wallpapers").glob("*/contents/images")):
        pictures = [p for p in folder.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png")]
        if pictures:
            chosen.append((folder.parent.parent.name, max(pictures, key=lambda p: p.stat().st_size)))
    return chosen


def collect(out: Path, cache: Path) -> dict[str, int]:
    """Write the photographs into ``out``; how many came from each package."""
    out.mkdir(parents=True, exist_ok=True)
    sources = {WALLPAPERS: wallpaper_pictures(unpacked_package(WALLPAPERS, cache))}
    samples = unpacked_package(OPENCV_SAMPLES, cache) / OPENCV_FOLDER
    sources[OPENCV_SAMPLES] = [(Path(name).stem, samples / name) for name in OPENCV_PHOTOGRAPHS if (samples / name).is_file()]
    counts = {}
    for package, pictures in sources.items():
        for name, path in pictures:
            target = out / f"{package}-{name}.jpg"
            if not target.is_file():
                write_rgb(target, read_rgb(path))
        counts[package] = len(pictures)
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder to write the photographs into")
    parser.add_argument("--cache", type=Path, default=Path("runs/packages"), help="where packages are unpacked")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    try:
        counts = collect(args.out, args.cache)
    except PackageError as exc:
        sys.exit(f"fetch_photographs: {exc}")
    print(json.dumps({"out": str(args.out), "photographs": sum(counts.values()), "by_package": counts}))


if __name__ == "__main__":
    main()
