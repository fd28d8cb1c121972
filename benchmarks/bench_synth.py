"""Generation speed of ``sdgdepth synth``: seconds per 375x1242 frame, split by stage.

Run: ``python -m benchmarks.bench_synth [--frames 10] [--size 375x1242]``. Renders frames
1..N of seed 0 in one process (single-threaded numpy/OpenCV; frame 0 warms up) and writes each
in the kitti-raw and kitti-completion layouts to a temporary folder; prints the mean CPU time
per stage (process time: on a shared machine it is the single-core cost, where wall time also
counts other programs) and the wall time per frame.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common.harness import add_results_option, write_results
from sdgdepth_cli.synth.camera import Photometry, render_view
from sdgdepth_cli.synth.frame import SynthFrame, frame_rng, semidense
from sdgdepth_cli.synth.lidar import LidarSpec, scan
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.scene_sampling import sample_scene
from sdgdepth_cli.synth.writers import write_calibration, write_frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--size", default="375x1242")
    add_results_option(parser)
    args = parser.parse_args()
    height, width = (int(v) for v in args.size.lower().split("x"))
    cv2.setNumThreads(1)
    rig, spec = Rig(width=width, height=height), LidarSpec()
    stages = {"scene": [], "left view": [], "right view": [], "lidar": [], "semi-dense gt": [],
              "write kitti-raw": [], "write kitti-completion": []}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for layout in ("kitti-raw", "kitti-completion"):
            write_calibration(root, layout, rig)
        for index in range(args.frames + 1):  # frame 0 warms caches up and is not counted
            times = []
            clock = time.process_time()
            if index == 1:
                wall_start = time.perf_counter()

            def lap() -> None:
                nonlocal clock
                now = time.process_time()
                times.append(now - clock)
                clock = now

            rng = frame_rng(0, index)
            scene = sample_scene(rng)
            pl, pr = Photometry.sample(rng), Photometry.sample(rng)
            lap()
            left = render_view(scene, rig, 2, pl, rng)
            lap()
            right = render_view(scene, rig, 3, pr, rng)
            lap()
            points = scan(scene, rig, spec, rng)
            lap()
            frame = SynthFrame(0, index, scene, left.image, right.image, left.depth, right.depth,
                               semidense(left.depth, left.points, rig, spec, rng),
                               semidense(right.depth, right.points, rig, spec, rng), points)
            lap()
            write_frame(root, "kitti-raw", frame, rig)
            lap()
            write_frame(root, "kitti-completion", frame, rig)
            lap()
            if index > 0:
                for name, seconds in zip(stages, times):
                    stages[name].append(seconds)
    wall = (time.perf_counter() - wall_start) / args.frames
    print(f"{args.frames} frames of {height}x{width}, one thread, CPU time per frame:")
    for name, values in stages.items():
        print(f"  {name:24s} {np.mean(values) * 1000:7.1f} ms")
    render = sum(np.mean(stages[n]) for n in ("scene", "left view", "right view", "lidar", "semi-dense gt"))
    print(f"  {'render (all but writing)':24s} {render * 1000:7.1f} ms")
    print(f"  {'+ write kitti-raw':24s} {(render + np.mean(stages['write kitti-raw'])) * 1000:7.1f} ms")
    print(f"wall time per frame (render + both layouts): {wall * 1000:.1f} ms")
    write_results("bench_synth", {"frames": args.frames, "size": [height, width], "wall_ms_per_frame": round(wall * 1000, 1),
                                  "stage_ms": {name: round(float(np.mean(values)) * 1000, 1)
                                               for name, values in stages.items()}}, sys.argv[1:], args.results, threads=1)


if __name__ == "__main__":
    main()
