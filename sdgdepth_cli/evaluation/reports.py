"""Score reports: the summary dict, and the files ``sdgdepth score --out DIR`` writes.

- ``stats_depth.txt``: the KITTI devkit's format (``mean``/``min``/``max`` lines per metric,
  the devkit's names, order and units: metres and 1/m).
- ``per_frame.csv``, ``summary.json``, ``report.md``.
- ``errors/<frame>.png``: error images of the worst frames in the devkit's log-colour scheme,
  one file per frame (:func:`report_names`).
- ``rmse_by_depth.png``: RMSE (pooled over pixels) per 5 m ground-truth depth bin.

All files are written atomically.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.evaluation.gates import Gate
from sdgdepth_cli.evaluation.hole_filling import fill_holes_like_devkit
from sdgdepth_cli.evaluation.metrics import (
    ALL_PIXELS,
    METRIC_BY_KEY,
    METRICS,
    PAPER_MAX_DEPTH_M,
    PAPER_MIN_DEPTH_M,
)
from sdgdepth_cli.evaluation.scoring import FramePair, ScoreOptions, ScoreRun, load_pair
from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.io.images import write_image, write_rgb

# The devkit's log colour map (log_colormap.h): normalised error [lo, hi) -> RGB.
LOG_COLORS: tuple[tuple[float, float, tuple[int, int, int]], ...] = (
    (0.0, 0.0625, (49, 54, 149)),
    (0.0625, 0.125, (69, 117, 180)),
    (0.125, 0.25, (116, 173, 209)),
    (0.25, 0.5, (171, 217, 233)),
    (0.5, 1.0, (224, 243, 248)),
    (1.0, 2.0, (254, 224, 144)),
    (2.0, 4.0, (253, 174, 97)),
    (4.0, 8.0, (244, 109, 67)),
    (8.0, 16.0, (215, 48, 39)),
    (16.0, 1e9, (165, 0, 38)),
)


_SAFE_NAME = re.compile(r"[^A-Za-z0-9._+-]")
READABLE_CHARS = 100
"""At most this much of an id shows in its report file name (file systems allow 255 bytes)."""


def report_names(frame_ids: Iterable[str]) -> dict[str, str]:
    """A file name stem for each of ``frame_ids``, distinct for distinct ids, on file systems that
    ignore case too: the id's safe form (letters, digits, ``._+-``; ``/`` as ``__``), and where
    other ids share it but for case, ``~`` and a hash of the id, unless it is the id itself (``~``
    is no safe character, so a hashed name never meets another)."""
    readable = {i: _SAFE_NAME.sub("_", i.replace("/", "__"))[:READABLE_CHARS] for i in frame_ids}
    shared = Counter(name.casefold() for name in readable.values())
    own = Counter(i.casefold() for i, name in readable.items() if name == i)
    return {i: name if shared[name.casefold()] == 1 or (name == i and own[i.casefold()] == 1)
            else f"{name}~{_digest(i)}" for i, name in readable.items()}


def _digest(frame_id: str) -> str:
    return hashlib.sha256(frame_id.encode("utf-8", "surrogateescape")).hexdigest()[:10]


def _finite(value: float) -> float | None:
    return None if value is None or math.isnan(value) else value


def _worst(run: ScoreRun, count: int) -> list[int]:
    """Indices of the ``count`` frames with the highest RMSE (frames without GT pixels last)."""
    rmse = [f.metrics[ALL_PIXELS]["rmse"] for f in run.result.per_frame]
    order = sorted(range(len(rmse)), key=lambda i: -rmse[i] if not math.isnan(rmse[i]) else math.inf)
    return order[:count]


def summary_dict(run: ScoreRun, options: ScoreOptions, gates: Sequence[Gate] = (), worst: int = 10) -> dict:
    """Everything a CI job or a person needs, JSON-ready (NaN -> null)."""
    means = run.result.mean
    calibrated = any(p.focal_baseline is not None for p in run.pairs)
    shown = [m for m in METRICS if calibrated or not m.needs_calibration]
    paper = options.protocol == "paper"
    return {
        "protocol": options.protocol,
        "frames": len(run.pairs),
        "frames_missing": len(run.missing),
        "missing_ids": [p.id for p in run.missing],
        "frames_without_gt_pixels": run.frames_without_gt_pixels,
        "without_gt": run.without_gt,
        "min_depth_m": options.min_depth if options.min_depth is not None or not paper else PAPER_MIN_DEPTH_M,
        "max_depth_m": options.max_depth if options.max_depth is not None or not paper else PAPER_MAX_DEPTH_M,
        "ranges_m": [r.name for r in options.ranges],
        "units": {m.key: m.unit for m in shown},
        "metrics": {
            region: {m.key: _finite(values[m.key]) for m in shown} for region, values in means.items()
        },
        "gt_pixels": {
            region: int(sum(f.pixels[region] for f in run.result.per_frame)) for region in means
        },
        **prediction_coverage(run),
        "rmse_by_depth": [
            {"lo_m": lo, "hi_m": hi, "rmse_mm": rmse, "pixels": n} for lo, hi, rmse, n in run.result.rmse_by_depth
        ],
        "worst_frames": [
            {"id": run.pairs[i].id, "rmse_mm": _finite(run.result.per_frame[i].metrics[ALL_PIXELS]["rmse"])}
            for i in _worst(run, worst)
        ],
        "fail_if": [
            {"condition": g.text, "value": _finite(g.value_in(means)), "failed": g.fails(means)} for g in gates
        ],
    }


def prediction_coverage(run: ScoreRun) -> dict[str, float | None]:
    """How much of the frames the prediction covers: ``prediction_density``, the mean over frames
    of the share of pixels holding a value, and ``gt_pixels_filled``, the share of the scored GT
    pixels that had none and were filled (devkit protocol; 0 under the others). None: no frame."""
    frames = run.result.per_frame
    scored = sum(f.pixels[ALL_PIXELS] for f in frames)
    return {"prediction_density": float(np.mean([f.density for f in frames])) if frames else None,
            "gt_pixels_filled": sum(f.filled for f in frames) / scored if scored else None}


def coverage_line(summary: dict) -> str:
    """The one line that says how dense the prediction is and how much of the score is filled."""
    if summary["prediction_density"] is None:
        return "Prediction density: no frame scored."
    line = f"Prediction density: {100 * summary['prediction_density']:.1f} % of the pixels hold a value"
    if summary["protocol"] == "devkit" and summary["gt_pixels_filled"]:
        line += (f"; {100 * summary['gt_pixels_filled']:.1f} % of the scored GT pixels had none and were filled "
                 f"(--protocol held scores only the pixels the prediction holds)")
    return line + "."


def stats_depth_text(run: ScoreRun) -> str:
    """``stats_depth.txt`` exactly as the devkit lays it out (``"%s %s: %f \\n"``), devkit units.

    min/max are the true extremes over frames (the devkit's own statMin starts from 1 and
    statMax from 0, so its min never exceeds 1 and its max is never below 0).
    """
    lines = []
    for metric in METRICS:
        if metric.devkit_name is None:
            continue
        values = np.array([f.metrics[ALL_PIXELS][metric.key] for f in run.result.per_frame], dtype=np.float64)
        values = values[~np.isnan(values)] * metric.devkit_scale
        mean = run.result.mean[ALL_PIXELS][metric.key] * metric.devkit_scale
        low, high = (values.min(), values.max()) if values.size else (math.nan, math.nan)
        lines.append(f"mean {metric.devkit_name}: {mean:f} \n")
        lines.append(f"min  {metric.devkit_name}: {low:f} \n")
        lines.append(f"max  {metric.devkit_name}: {high:f} \n")
    return "".join(lines)


def per_frame_csv(run: ScoreRun) -> str:
    """One row per scored frame: id, files, GT pixel counts and every metric per region."""
    calibrated = any(p.focal_baseline is not None for p in run.pairs)
    keys = [m.key for m in METRICS if calibrated or not m.needs_calibration]
    regions = list(run.result.mean)
    header = ["id", "pred", "gt"]
    for region in regions:
        tag = "" if region == ALL_PIXELS else f"[{region}]"
        header += [f"gt_pixels{tag}"] + [f"{key}{tag}" for key in keys]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for pair, frame in zip(run.pairs, run.result.per_frame):
        row: list[object] = [pair.id, str(pair.pred), str(pair.gt)]
        for region in regions:
            row.append(frame.pixels[region])
            row += ["" if math.isnan(frame.metrics[region][k]) else f"{frame.metrics[region][k]:.9g}" for k in keys]
        writer.writerow(row)
    return buffer.getvalue()


def error_image(pred_filled: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """The devkit's log-colour error image, ``(H, W, 3)`` uint8 RGB; black where there is no GT.

    Per GT pixel (the 1-pixel image border excluded, as in the devkit) the normalised error
    ``min(|p - g| / 3, 20 |p - g| / g)`` picks a colour, painted over the pixel's 3x3
    neighbourhood; where neighbourhoods overlap the later pixel in row-major order wins.
    """
    gt = np.asarray(gt, dtype=np.float32)
    pred_filled = np.asarray(pred_filled, dtype=np.float32)
    height, width = gt.shape
    image = np.zeros((height, width, 3), dtype=np.uint8)
    if height < 3 or width < 3:
        return image
    valid = gt > 0
    valid[0, :] = valid[-1, :] = valid[:, 0] = valid[:, -1] = False
    err = np.abs(pred_filled.astype(np.float64) - gt)
    with np.errstate(divide="ignore", invalid="ignore"):
        normalised = np.minimum(err / 3.0, 20.0 * err / np.abs(gt))
    colours = np.zeros((height, width, 3), dtype=np.uint8)
    for lo, hi, rgb in LOG_COLORS:
        colours[(normalised >= lo) & (normalised < hi)] = rgb
    # Source (v, u) paints target (v + dv, u + du), so a target's source is (y - dv, x - du):
    # visiting offsets from (+1, +1) down to (-1, -1) visits each target's sources in row-major
    # order, and the last one in row-major order wins, as in the devkit's loop.
    for dv in (1, 0, -1):
        for du in (1, 0, -1):
            src_valid = valid[1:-1, 1:-1]
            target = image[1 + dv : height - 1 + dv, 1 + du : width - 1 + du]
            target[src_valid] = colours[1:-1, 1:-1][src_valid]
    return image


def _draw_rmse_by_depth(curve: Sequence[tuple[float, float, float, int]], path: Path) -> None:
    """Bar chart with OpenCV (no plotting dependency): RMSE [mm] per GT depth bin."""
    width, height = 900, 480
    left, right, top, bottom = 80, 20, 60, 70
    canvas = np.full((height, width, 3), 255, dtype=np.uint8)
    font, black, grey = cv2.FONT_HERSHEY_SIMPLEX, (0, 0, 0), (200, 200, 200)
    cv2.putText(canvas, "RMSE by ground-truth depth (pooled over pixels)", (left, 25), font, 0.6, black, 1, cv2.LINE_AA)
    plot_w, plot_h = width - left - right, height - top - bottom
    peak = max((rmse for _, _, rmse, _ in curve), default=1.0) or 1.0
    step = 10 ** math.floor(math.log10(peak)) if peak > 0 else 1.0
    while peak / step > 8:
        step *= 2
    y_max = math.ceil(peak / step) * step
    for i in range(int(round(y_max / step)) + 1):
        value = i * step
        y = top + plot_h - int(plot_h * value / y_max)
        cv2.line(canvas, (left, y), (left + plot_w, y), grey, 1)
        cv2.putText(canvas, f"{value:g}", (5, y + 5), font, 0.45, black, 1, cv2.LINE_AA)
    n = max(len(curve), 1)
    bar = plot_w / n
    for i, (lo, hi, rmse, _) in enumerate(curve):
        x0, x1 = left + int(i * bar + 0.15 * bar), left + int((i + 1) * bar - 0.15 * bar)
        y0 = top + plot_h - int(plot_h * rmse / y_max)
        cv2.rectangle(canvas, (x0, y0), (x1, top + plot_h), (180, 119, 31), -1)
        if n <= 20 or i % 2 == 0:
            cv2.putText(canvas, f"{lo:g}", (x0, top + plot_h + 18), font, 0.4, black, 1, cv2.LINE_AA)
    cv2.line(canvas, (left, top + plot_h), (left + plot_w, top + plot_h), black, 1)
    cv2.line(canvas, (left, top), (left, top + plot_h), black, 1)
    cv2.putText(canvas, "ground-truth depth bin start [m] (5 m bins)", (left + plot_w // 2 - 170, height - 20),
                font, 0.5, black, 1, cv2.LINE_AA)
    cv2.putText(canvas, "RMSE [mm]", (5, top - 15), font, 0.5, black, 1, cv2.LINE_AA)
    write_image(path, canvas)


def format_value(value: float | None, key: str) -> str:
    """A summary value as shown in tables: 2 decimals for mm, 1/km, px and %, else 4; '–' if undefined."""
    if value is None:
        return "–"
    return f"{value:.2f}" if METRIC_BY_KEY[key].unit in ("mm", "1/km", "px", "%") else f"{value:.4f}"


def report_markdown(summary: dict, error_images: dict[str, str]) -> str:
    """A short human-readable report (Markdown) of a summary dict."""
    regions = list(summary["metrics"])
    lines = [
        "# Depth scoring report",
        "",
        f"Protocol: {summary['protocol']}. Frames scored: {summary['frames']}"
        f", missing predictions: {summary['frames_missing']}"
        f", frames without GT pixels: {len(summary['frames_without_gt_pixels'])}.",
        "",
        coverage_line(summary),
        "",
        "| metric | unit | " + " | ".join(regions) + " |",
        "|---|---|" + "---|" * len(regions),
    ]
    for key, unit in summary["units"].items():
        cells = " | ".join(format_value(summary["metrics"][r][key], key) for r in regions)
        lines.append(f"| {METRIC_BY_KEY[key].label} | {unit} | {cells} |")
    lines += ["", "Values are per-frame metrics averaged over frames (the KITTI benchmark figure).", ""]
    if summary["fail_if"]:
        lines += ["## Gates", ""]
        for gate in summary["fail_if"]:
            state = "FAILED" if gate["failed"] else "passed"
            lines.append(f"- `{gate['condition']}`: {state} (value {gate['value']})")
        lines.append("")
    lines += ["## Worst frames (by RMSE)", ""]
    for frame in summary["worst_frames"]:
        link = error_images.get(frame["id"])
        shown = f"[{frame['id']}]({link})" if link else frame["id"]
        lines.append(f"- {shown}: {format_value(frame['rmse_mm'], 'rmse')} mm")
    lines += ["", "## RMSE by depth", "", "![RMSE by depth](rmse_by_depth.png)", ""]
    return "\n".join(lines)


def write_reports(run: ScoreRun, options: ScoreOptions, summary: dict, out_dir: Path, worst: int = 10) -> list[Path]:
    """Write every report file into ``out_dir``; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def text(name: str, content: str) -> None:
        write_text_atomic(out_dir / name, content)
        written.append(out_dir / name)

    text("stats_depth.txt", stats_depth_text(run))
    text("per_frame.csv", per_frame_csv(run))
    text("summary.json", json.dumps(summary, indent=2) + "\n")
    error_images: dict[str, str] = {}
    shown = [i for i in _worst(run, worst) if run.result.per_frame[i].pixels[ALL_PIXELS] > 0]
    names = report_names(run.pairs[i].id for i in shown)
    for index in shown:
        pair: FramePair = run.pairs[index]
        pred, gt = load_pair(pair)
        filled = fill_holes_like_devkit(pred) if options.protocol == "devkit" else pred  # paper, held: as it is
        path = out_dir / "errors" / f"{names[pair.id]}.png"
        write_rgb(path, error_image(filled, gt))
        error_images[pair.id] = path.relative_to(out_dir).as_posix()
        written.append(path)
    _draw_rmse_by_depth(run.result.rmse_by_depth, out_dir / "rmse_by_depth.png")
    written.append(out_dir / "rmse_by_depth.png")
    text("report.md", report_markdown(summary, error_images))
    return written
