"""A ``score`` job end to end: pair predictions with ground truth (folders or a manifest), score
them, summarise with the gates' verdicts, and write the reports.

:func:`score_job` is what ``sdgdepth score`` calls once; it reports progress through an
:class:`~sdgdepth_cli.core.observer.Observer`. Nothing here knows about the command line.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.evaluation import scoring
from sdgdepth_cli.evaluation.gates import Gate
from sdgdepth_cli.evaluation.reports import summary_dict, write_reports
from sdgdepth_cli.evaluation.scoring import ScoreOptions, ScoreRun
from sdgdepth_cli.io.atomic import output_folder


@dataclass(frozen=True)
class ScoreRequest:
    """What to score and what to write: predictions in ``pred``, ground truth from the folder
    ``gt`` or from ``manifest`` (exactly one of them)."""

    pred: Path
    gt: Path | None
    manifest: Path | None
    options: ScoreOptions
    focal_baseline: float | None = None
    """For folder input: focal [px] x baseline [m] of every frame (enables EPE and D1)."""
    gates: Sequence[Gate] = ()
    worst: int = 10
    out_dir: Path | None = None
    """Where the reports go; None: none are written."""
    allow_missing: bool = False
    jobs: int | None = None

    def __post_init__(self) -> None:
        if (self.gt is None) == (self.manifest is None):
            raise ValueError("give either a GT folder or a manifest")


def score_job(request: ScoreRequest, observer: Observer = SILENT) -> tuple[ScoreRun, dict[str, Any]]:
    """Score ``request``: the run and its summary (:func:`~sdgdepth_cli.evaluation.reports.summary_dict`),
    the reports written to ``out_dir`` when given; ``observer`` hears of the ``score`` stage and each
    frame scored. Bad input (no ground truth, a missing
    prediction, an unreadable map, ``out_dir`` inside a folder it reads) raises
    :class:`~sdgdepth_cli.core.errors.InputError`."""
    if request.out_dir is not None:
        _check_out_dir(request.out_dir, request.pred, request.gt)
    if request.manifest is not None:
        pairs, without_gt = scoring.pair_manifest(request.pred, request.manifest)
    else:
        pairs, without_gt = scoring.pair_folders(request.pred, request.gt, request.focal_baseline)
    if request.out_dir is not None:
        output_folder(request.out_dir)
    observer.stage("score", sum(p.pred is not None for p in pairs))
    run = scoring.run_scoring(pairs, request.options, allow_missing=request.allow_missing, without_gt=without_gt,
                              jobs=request.jobs, progress=observer.advance)
    summary = summary_dict(run, request.options, request.gates, request.worst)
    if request.out_dir is not None:
        write_reports(run, request.options, summary, request.out_dir, request.worst)
    return run, summary


def _check_out_dir(out_dir: Path, pred: Path, gt: Path | None) -> None:
    """The reports must stay out of the folders a score reads (the predictions, a GT folder): the
    next score would take their error images for frames. :class:`InputError` naming both."""
    for kind, folder in (("prediction", pred), ("ground-truth", gt)):
        if folder is not None and out_dir.resolve().is_relative_to(folder.resolve()):
            raise InputError(out_dir, f"lies inside the {kind} folder {folder}: the next score would read the "
                                      "reports as frames; write them to a folder outside it")
