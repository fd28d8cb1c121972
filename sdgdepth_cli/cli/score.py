"""``sdgdepth score``: KITTI depth-completion metrics of depth maps against ground truth."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import ExitCode, GateFailed, exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import FiniteFloat, jobs_option, json_option, out_field, threads_option
from sdgdepth_cli.io.plausibility import FOCAL_BASELINE_RANGE

if TYPE_CHECKING:
    from sdgdepth_cli.evaluation.gates import Gate
    from sdgdepth_cli.evaluation.metrics import DepthRange
    from sdgdepth_cli.evaluation.score_job import ScoreRequest
    from sdgdepth_cli.evaluation.scoring import ScoreRun


def _parse_ranges(_ctx: click.Context, _param: click.Parameter, text: str) -> tuple[tuple[float, float], ...]:
    """``--ranges``: ``(lo, hi)`` of each depth range named, in metres."""
    from sdgdepth_cli.evaluation.metrics import DepthRange

    if text.strip().lower() in ("", "none"):
        return ()
    try:
        ranges = tuple(DepthRange.parse(part) for part in text.split(",") if part.strip())
    except ValueError as exc:
        raise click.BadParameter(f"{exc} (e.g. --ranges 0-20,20-100, or --ranges none)") from None
    if len({r.name for r in ranges}) != len(ranges):
        raise click.BadParameter("a range is given twice")
    return tuple((r.lo, r.hi) for r in ranges)


def _ranges_text(ranges: tuple[tuple[float, float], ...]) -> str:
    return ",".join(f"{lo:g}-{hi:g}" for lo, hi in ranges) or "none"


@dataclass(frozen=True, kw_only=True)
class ScoreScope:
    """What is scored, and how: the ground-truth depths and ranges, the protocol, the calibration
    of folder input, and whether frames without a prediction are left out."""

    min_depth: float | None = option("min-depth", type=FiniteFloat(min=0), default=None, metavar="M",
                                     help="Ignore ground-truth pixels nearer than M metres (default: none, as the devkit).")
    max_depth: float | None = option("max-depth", type=FiniteFloat(min=0, min_open=True), default=None, metavar="M",
                                     help="Ignore ground-truth pixels farther than M metres (default: none, as the devkit).")
    ranges: tuple[tuple[float, float], ...] = option(
        "ranges", default=((0.0, 20.0), (20.0, 100.0)), text=_ranges_text, callback=_parse_ranges,
        help="Ground-truth depth ranges [lo, hi) in metres to score separately; 'none' for none.")
    """``(lo, hi)`` in metres of each range scored apart."""
    focal_baseline: float | None = option(
        "focal-baseline", type=FiniteFloat(*FOCAL_BASELINE_RANGE), default=None, metavar="PX_M",
        help="focal [px] x baseline [m] for all frames of folder input, enabling EPE and D1 (a manifest gives it "
             "per frame).")
    protocol: str = option(
        "protocol", type=click.Choice(["devkit", "paper", "held"]), default="devkit",
        help="devkit: fill prediction holes and score every GT pixel (the KITTI benchmark). paper: the SDG-Depth "
             "authors' evaluation: no filling; only GT in the depth limits (default 0-100 m) with disparity below "
             "192 px and a positive prediction below 100 m (needs calibration: --manifest or --focal-baseline). "
             "held: only the GT pixels where the prediction holds a value, no filling (a masked prediction, e.g. "
             "infer --mask-unsupported); the report gives its density beside the metrics.")
    allow_missing: bool = option("allow-missing", default=False,
                                 help="Score the frames that have a prediction instead of failing on missing ones.")

    def __post_init__(self) -> None:
        if self.min_depth is not None and self.max_depth is not None and self.min_depth >= self.max_depth:
            raise click.BadParameter("--min-depth must be below --max-depth")


@dataclass(frozen=True, kw_only=True)
class ScoreReports:
    """What is written, and what fails the command: the report folder, the worst frames shown, the
    conditions of exit status 4."""

    out_dir: Path | None = out_field(
        "Write stats_depth.txt (devkit format), per_frame.csv, summary.json, report.md, error images of the worst "
        "frames and rmse_by_depth.png here (a folder outside PRED and GT).", required=False)
    worst: int = option("worst", type=click.IntRange(min=0), default=10,
                        help="Number of worst frames (by RMSE) listed and given error images.")
    fail_if: tuple[str, ...] = option(
        "fail-if", default=(), multiple=True, metavar="COND",
        help="Exit 4 if the condition holds, e.g. 'rmse>700' (mm) or 'irmse@20-100>3' (1/km). Repeatable.")


def score_request(pred: Path, gt: Path | None, manifest: Path | None, scope: ScoreScope, reports: ScoreReports,
                  jobs: int | None) -> ScoreRequest:
    """The request of ``sdgdepth score``, made of its parts; a ``--fail-if`` condition it cannot
    read, or the paper's protocol without calibration, is a command-line error."""
    from sdgdepth_cli.evaluation.metrics import DepthRange
    from sdgdepth_cli.evaluation.score_job import ScoreRequest
    from sdgdepth_cli.evaluation.scoring import ScoreOptions

    limits = ScoreOptions(ranges=tuple(DepthRange(lo, hi) for lo, hi in scope.ranges), min_depth=scope.min_depth,
                          max_depth=scope.max_depth, protocol=scope.protocol)
    gates = _parse_gates(reports.fail_if, limits.ranges)
    if scope.protocol == "paper" and manifest is None and scope.focal_baseline is None:
        raise click.UsageError("--protocol paper needs calibration: give --manifest or --focal-baseline")
    return ScoreRequest(pred, gt, manifest, limits, focal_baseline=scope.focal_baseline, gates=gates,
                        worst=reports.worst, out_dir=reports.out_dir, allow_missing=scope.allow_missing, jobs=jobs)


def _print_table(summary: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    from sdgdepth_cli.evaluation.metrics import METRIC_BY_KEY
    from sdgdepth_cli.evaluation.reports import format_value

    regions = list(summary["metrics"])
    table = Table(title=f"KITTI depth metrics, {summary['frames']} frames (mean over frames)")
    table.add_column("metric")
    table.add_column("unit")
    for region in regions:
        table.add_column("all pixels" if region == "all" else f"{region} m", justify="right")
    for key, unit in summary["units"].items():
        table.add_row(METRIC_BY_KEY[key].label, unit, *(format_value(summary["metrics"][r][key], key) for r in regions))
    Console().print(table)


@click.command("score", epilog=exit_status_help(ExitCode.GATE))
@click.argument("pred", type=click.Path(path_type=Path))
@click.argument("gt", required=False, type=click.Path(path_type=Path))
@click.option("--manifest", "manifest", type=click.Path(path_type=Path),
              help="Manifest (manifest.jsonl) giving gt_depth and calibration per frame; predictions are "
                   "looked up as PRED/<id>.png|.exr|.npy. A GT argument ending in .jsonl is read the same way.")
@option_group(ScoreScope, "scope")
@option_group(ScoreReports, "reports")
@jobs_option("Worker processes (default: all cores).")
@threads_option()
@json_option("Print the summary as JSON on stdout (no table, no progress).")
def score(pred: Path, gt: Path | None, manifest: Path | None, scope: ScoreScope, reports: ScoreReports,
          jobs: int | None, as_json: bool) -> None:
    """Score depth maps in PRED against ground truth GT with the KITTI devkit's metrics.

    PRED and GT are folders of depth maps (16-bit PNG as KITTI, EXR or NPY, in metres) matched
    by file name without suffix (relative path in nested folders). Holes (0) in predictions are
    filled as the devkit does. A folder `sdgdepth infer --format both` wrote (<id>.png and
    <id>.exr) is scored from its EXR maps. In a folder `sdgdepth infer` wrote, only the depth
    maps its records (PRED/.sdgdepth/infer) vouch for are predictions: not prepared/, not the
    extras, not files another program left there; a folder holding the maps of runs with other
    settings (method, weights, formats, ...) is refused.

    \b
    Examples:
      sdgdepth score out/depth data/val_selection_cropped/groundtruth_depth --out report/
      sdgdepth score out/depth --manifest prepared/manifest.jsonl --fail-if "rmse>700"
    """
    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.evaluation.score_job import score_job

    manifest, gt = _ground_truth(pred, gt, manifest)
    request = score_request(pred, gt, manifest, scope, reports, jobs)
    with DeferredProgress("frames", enabled=not as_json) as display:
        run, summary = score_job(request, ProgressObserver(display))
    _report(run, summary, request.gates, request.out_dir, as_json)


def _ground_truth(pred: Path, gt: Path | None, manifest: Path | None) -> tuple[Path | None, Path | None]:
    """``(manifest, gt folder)``, exactly one of them: a GT argument ending in .jsonl is the manifest."""
    if gt is not None and gt.suffix == ".jsonl" and gt.is_file():
        if manifest is not None:
            raise click.UsageError("give the manifest either as GT or as --manifest, not both")
        manifest, gt = gt, None
    if manifest is None and gt is None:
        raise click.UsageError("give a GT folder or --manifest")
    if manifest is not None and gt is not None:
        raise click.UsageError("give either a GT folder or --manifest, not both")
    if pred.suffix == ".jsonl" and pred.is_file():
        raise click.BadParameter("PRED is the folder of predictions; pass the manifest as --manifest", param_hint="PRED")
    return manifest, gt


def _parse_gates(fail_if: tuple[str, ...], ranges: tuple[DepthRange, ...]) -> list[Gate]:
    """``--fail-if`` conditions, over all pixels or one of ``ranges``."""
    from sdgdepth_cli.evaluation.gates import parse_gate
    from sdgdepth_cli.evaluation.metrics import ALL_PIXELS

    regions = (ALL_PIXELS, *(r.name for r in ranges))
    try:
        return [parse_gate(text, regions) for text in fail_if]
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--fail-if") from None


def _report(run: ScoreRun, summary: dict, gates: Sequence[Gate], out_dir: Path | None, as_json: bool) -> None:
    """The summary (JSON or a table), the warnings, and the conditions that fail (exit status 4)."""
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        _print_table(summary)
        from sdgdepth_cli.evaluation.reports import coverage_line

        click.echo(coverage_line(summary))
        if out_dir is not None:
            click.echo(f"Reports written to {out_dir}")
    if run.missing:
        click.echo(f"warning: {len(run.missing)} frame(s) without prediction not scored", err=True)
    if run.without_gt:
        click.echo(f"warning: {run.without_gt} frame(s) of the manifest have no gt_depth and are not scored", err=True)
    if summary["frames_without_gt_pixels"]:
        click.echo(f"warning: {len(summary['frames_without_gt_pixels'])} frame(s) have no ground-truth pixel "
                   "inside the depth limits and are left out of the means", err=True)
    means = run.result.mean
    failed = [g for g in gates if g.fails(means)]
    for gate in failed:
        click.echo(f"FAILED {gate.explain(means)}", err=True)
    if failed:
        raise GateFailed()
