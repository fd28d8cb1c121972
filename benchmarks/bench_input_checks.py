"""What reading a frame strictly and checking its inputs cost: strict decoding against plain OpenCV
decoding, side by side, and the input consistency checks, per frame.

    python -m benchmarks.bench_input_checks [--repeats 30] [--manifest M]

Frames: the bundled ``sample_data/`` (prepared on the fly into a temporary folder) or ``--manifest``.
Each frame's left image is decoded as stored (PNG) and re-encoded as JPEG (quality 95); the plain
and the strict decode alternate call by call, so both see the same machine load. The checks
(:func:`sdgdepth_cli.core.consistency.check_frame`) are timed on the decoded frames. Prints one JSON line
with the CPU, the median times and their ratio, also saved as ``benchmarks/results/bench_input_checks.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common.harness import add_results_option, alternating_medians, cpu_info, seconds, write_results
from sdgdepth_cli.core.consistency import check_frame
from sdgdepth_cli.datasets.prepare import prepare_dataset
from sdgdepth_cli.inference.frames import load_frame
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.strict_decode import decode_strictly

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "kitti"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--manifest", type=Path)
    add_results_option(parser)
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        manifest = options.manifest or prepare_dataset(SAMPLE, Path(scratch), "kitti-completion").manifest
        entries = read_manifest(manifest)
        frames = [load_frame(entry) for entry in entries]
    result = {"load_average": os.getloadavg()[0], "frames": len(frames), "size": list(frames[0].left.shape[:2])}
    for codec in ("png", "jpg"):
        plain, strict = [], []
        for entry, frame in zip(entries, frames):
            data = (Path(entry.left).read_bytes() if codec == "png" else
                    cv2.imencode(".jpg", frame.left[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes())
            array = np.frombuffer(data, np.uint8)
            times = alternating_medians({"plain": lambda: cv2.imdecode(array, cv2.IMREAD_UNCHANGED),
                                         "strict": lambda: decode_strictly(entry.left, data)}, options.repeats)
            plain.append(times["plain"])
            strict.append(times["strict"])
        result[f"{codec}_plain_ms"] = round(1000 * float(np.median(plain)), 3)
        result[f"{codec}_strict_ms"] = round(1000 * float(np.median(strict)), 3)
        result[f"{codec}_strict_over_plain"] = round(float(np.median(strict) / np.median(plain)), 3)
    check = lambda f: check_frame(f.left, f.right, f.hint_disparity)  # noqa: E731
    checks = [statistics.median(seconds(lambda: check(f)) for _ in range(options.repeats)) for f in frames]
    result["check_frame_ms"] = round(1000 * float(np.median(checks)), 1)
    result["load_average_after"] = os.getloadavg()[0]
    print(json.dumps({**cpu_info(), **result}))
    write_results("bench_input_checks", result, sys.argv[1:], options.results)


if __name__ == "__main__":
    main()
