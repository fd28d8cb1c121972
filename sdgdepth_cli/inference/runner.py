"""The inference run: resume, batched forward passes, the maps' uncertainty and masks, the summary filled.

Frames are decoded ahead of the network by :class:`~sdgdepth_cli.inference.frames.BatchLoader`
and finished (uncertainty, masks) and written behind it by
:class:`~sdgdepth_cli.inference.outputs.OutputWriter`, so on a steady run the time per frame is the
network's.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any, Protocol

import numpy as np
import torch

from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.inference.auto_precision import CANDIDATES, choose_precision
from sdgdepth_cli.inference.frames import BatchLoader, Frame, FrameFailure, plan_batches
from sdgdepth_cli.inference.memory import available_mib, peak_rss_mib
from sdgdepth_cli.inference.outputs import OutputSpec, OutputWriter, check_other_runs, frame_made_from
from sdgdepth_cli.inference.plan import ScalePlan, check_memory, plan_scales
from sdgdepth_cli.inference.run_options import RunOptions
from sdgdepth_cli.inference.scaling import resample_hint, resize_image, restore_maps, scaled_size
from sdgdepth_cli.inference.summary import RunSummary
from sdgdepth_cli.inference.support import finish_maps
from sdgdepth_cli.io.manifest import ManifestEntry
from sdgdepth_cli.io.provenance import NOT_DONE
from sdgdepth_cli.runtime.precision import AUTO, check_precision, has_native_kernels


class Predictor(Protocol):
    """What the run needs of a model: :class:`sdgdepth_cli.model` models satisfy it."""

    device: torch.device

    def predict(self, left: torch.Tensor, right: torch.Tensor, hint_disparity: torch.Tensor,
                focal_baseline: torch.Tensor, precision: str = "fp32") -> dict[str, torch.Tensor]:
        ...


def stack_frames(frames: Sequence[Frame], device: torch.device, scale: float = 1.0) -> tuple[torch.Tensor, ...]:
    """Network inputs of equal-size frames resized by ``scale`` (see :func:`network_inputs`)."""
    return network_inputs([f.left for f in frames], [f.right for f in frames], [f.hint_disparity for f in frames],
                          [f.entry.focal_baseline for f in frames], device, scale)


def network_inputs(lefts: Sequence[np.ndarray], rights: Sequence[np.ndarray], hints: Sequence[np.ndarray],
                   focal_baselines: Sequence[float], device: torch.device, scale: float = 1.0) -> tuple[torch.Tensor, ...]:
    """Network inputs of equal-size uint8 RGB images ``(H, W, 3)`` and hint disparities ``(H, W)``
    [px] resized by ``scale`` (see :mod:`~sdgdepth_cli.inference.scaling`): images ``(B, 3, h, w)``
    float 0..255, hint ``(B, 1, h, w)`` px, focal x baseline ``(B,)``, the focal length scaled with
    the width."""
    height, width = hints[0].shape
    size = scaled_size(height, width, scale)

    def images(arrays: Sequence[np.ndarray]) -> torch.Tensor:
        batch = torch.from_numpy(np.stack([resize_image(a, size) for a in arrays])).permute(0, 3, 1, 2)
        return batch.to(device).float()

    hint = torch.from_numpy(np.stack([resample_hint(h, size) for h in hints])[:, None]).to(device)
    focal_baseline = torch.tensor([fb * size[1] / width for fb in focal_baselines], dtype=torch.float32, device=device)
    return images(lefts), images(rights), hint, focal_baseline


def predict_maps(model: Predictor, frames: Sequence[Frame], scale: float, names: Sequence[str],
                 precision: str) -> list[dict[str, np.ndarray]]:
    """The ``names`` maps of each of ``frames`` (equal size), predicted at ``scale`` and brought
    back to the frames' own size."""
    outputs = model.predict(*stack_frames(frames, model.device, scale), precision=precision)
    return frame_maps(outputs, frames, names)


def frame_maps(outputs: Mapping[str, Any], frames: Sequence[Frame], names: Sequence[str]) -> list[dict[str, np.ndarray]]:
    """Per frame, the ``names`` maps of a batch's ``predict`` outputs at the frames' own size."""
    maps = {name: outputs[name].float().cpu().numpy() for name in names}
    size = frames[0].hint_disparity.shape
    return [restore_maps({name: values[i] for name, values in maps.items()}, size) for i in range(len(frames))]


def range_warning(plan: ScalePlan, frame: Frame, scale: float, fits: float, preset: str | None) -> str:
    """The one line said when a frame's hints exceed the network's disparity range."""
    reach = float(frame.hint_disparity.max()) * scale
    return (f"frame {frame.entry.id}: hinted disparities reach {reach:.0f} px at scale {scale:g}, beyond the "
            f"{plan.usable_disparity} px range of preset {preset}; --scale {fits:g} (or auto) brings them inside")


def non_finite_output(maps: dict[str, np.ndarray], precision: str) -> str | None:
    """Why a frame's network outputs cannot be written (a NaN or infinite value, which a map
    file would store as "no value"), or None."""
    for name, values in maps.items():
        bad = int(np.count_nonzero(~np.isfinite(values)))
        if bad:
            hint = "; fp16 overflows easily, try --precision bf16 or fp32" if precision == "fp16" else ""
            return (f"network output '{name}' has {bad} non-finite value(s) of {values.size} "
                    f"(NaN or infinity: bad weights or an overflow{hint})")
    return None


def _earlier_choice(spec: OutputSpec, entries: Sequence[ManifestEntry], made_with: Mapping[str, Any]) -> str | None:
    """The candidate of ``auto`` that most of ``entries`` were already made with, or None."""
    done = {precision: sum(spec.verdict(e.id, frame_made_from(e, {**made_with, "precision": precision})) is None
                           for e in entries)
            for precision in CANDIDATES}
    best = max(CANDIDATES, key=done.__getitem__)
    return best if done[best] else None


def run_inference(model: Predictor, entries: Sequence[ManifestEntry], spec: OutputSpec,
                  options: RunOptions = RunOptions(), observer: Observer = SILENT) -> RunSummary:
    """Run the network over ``options.shard`` of ``entries`` and write ``spec``'s files for each frame
    (the names below are the fields of ``options``), telling ``observer`` of the ``infer`` stage
    (``infer shard K/N``), each frame processed, each failure and each warning.

    Frames whose files all exist, made from the same inputs, ``made_with`` (what else the outputs
    depend on, e.g. the weights' :func:`~sdgdepth_cli.io.provenance.stamp`), preset and precision,
    are skipped unless ``overwrite``; frames whose outputs exist but were made otherwise are
    redone and listed in ``summary.redone``; no map of another run stays beside this run's (see
    :mod:`~sdgdepth_cli.inference.outputs`). ``precision`` ``auto`` keeps the precision that this
    shard's finished frames were made with, else measures fp32 and bf16 on the first batch
    (:mod:`~sdgdepth_cli.inference.auto_precision`); the records hold the precision used. A frame that fails to load,
    predict or write, or whose network output is not finite, is recorded in the summary and the run goes on.

    The network runs at ``scale`` (:mod:`~sdgdepth_cli.inference.plan`), its maps brought back to
    each input's size. On the CPU, a run whose estimated peak memory for one batch exceeds
    ``memory_limit_mib`` (default: what the system has available) is refused before the first
    frame with :class:`~sdgdepth_cli.core.errors.InputError`. Hints beyond the network's disparity
    range are said once, to ``observer`` and in ``summary.warnings``, and so is a reduced
    ``precision`` asked for on a CPU without kernels for it. Each frame's inputs are checked to
    agree (:mod:`~sdgdepth_cli.core.consistency`); what disagrees is said to ``observer`` and
    listed in ``summary.frame_warnings``, or with ``strict`` fails the frame. Raises ValueError
    for a bad ``batch_size`` or ``precision``.
    """
    o = options
    on_warning = lambda line: observer.say(f"warning: {line}")  # noqa: E731
    mine = o.shard.select(entries)
    summary = RunSummary(frames=len(mine), device=str(model.device), preset=getattr(model, "preset", None),
                         batch_size=o.batch_size, shard=str(o.shard), out_dir=str(spec.out_dir),
                         threads=getattr(model, "threads", torch.get_num_threads()),
                         engine=getattr(model, "runtime", "pytorch"))
    made_with = {**o.made_with, "preset": summary.preset}
    spec = replace(spec, made_with={**made_with, "precision": o.precision, "scale": asdict(o.scale)})
    chosen = _start_precision(o.precision, o.overwrite, spec, mine, made_with, summary)
    memory_limit_mib = memory_limit(model.device, o.memory_limit_mib)
    plan = plan_scales(o.scale, [(e.height, e.width) for e in mine], summary.preset, o.batch_size, memory_limit_mib,
                       getattr(getattr(model, "config", None), "max_disparity", None))
    summary.scales = {f"{h}x{w}": s for (h, w), s in sorted(plan.by_size.items())}
    todo, made_from = _frames_to_do(mine, spec, made_with, plan, o.overwrite, summary)
    check_memory(plan, [(e.height, e.width) for e in todo], summary.preset, o.batch_size, memory_limit_mib)
    _claim_folder(spec, entries, sorted(set(made_from) - {e.id for e in todo}), made_from, o.overwrite, summary,
                  on_warning)
    batches = plan_batches(todo, o.batch_size)
    if todo and chosen is not None and not has_native_kernels(model.device.type, chosen):
        _warn(summary, on_warning, f"{chosen} has no native kernels on this CPU (oneDNN's need AVX-512): it runs "
                                   f"far slower than fp32; --precision fp32 or auto avoids that")
    observer.stage("infer" if o.shard.count == 1 else f"infer shard {o.shard}", len(todo))
    _Pass(model, spec, plan, summary, made_from, chosen, observer, on_warning, o.strict).run(
        batches, o.io_threads, o.batch_size)
    return summary


def _claim_folder(spec: OutputSpec, entries: Sequence[ManifestEntry], done: Sequence[str],
                  made_from: Mapping[str, Mapping[str, Any]], overwrite: bool, summary: RunSummary,
                  on_warning: Callable[[str], None]) -> None:
    """Leave no maps of another run in the folder: refuse (or, ``overwrite``, remove) the frames
    of other runs that ``entries`` do not cover, and make the frames ``done`` already this run's."""
    removed = check_other_runs(spec, entries, overwrite)
    if removed:
        _warn(summary, on_warning, f"removed the maps of {len(removed)} frame(s) of another run (--overwrite)")
    for frame_id in done:
        spec.keep(frame_id, made_from[frame_id])


def _warn(summary: RunSummary, on_warning: Callable[[str], None], line: str) -> None:
    """Record a run-wide warning in ``summary`` and pass it to ``on_warning``."""
    summary.warnings.append(line)
    on_warning(line)


def _start_precision(precision: str, overwrite: bool, spec: OutputSpec, entries: Sequence[ManifestEntry],
                     made_with: dict[str, Any], summary: RunSummary) -> str | None:
    """The precision to run at, None while ``auto`` has not decided; records it in ``made_with``
    and ``summary`` (``auto`` keeps the one the finished frames were made with)."""
    chosen: str | None = check_precision(precision) if precision != AUTO else None
    if chosen is None and not overwrite:
        chosen = _earlier_choice(spec, entries, made_with)
        summary.precision_choice = None if chosen is None else f"{chosen} (auto: as the finished frames of this shard)"
    made_with["precision"] = chosen or CANDIDATES[0]  # until the first batch decides
    summary.precision = made_with["precision"]
    return chosen


def memory_limit(device: torch.device, limit_mib: float | None = None) -> float | None:
    """The CPU memory a run may use (default: what is available now); None on GPUs, since the
    memory model is of the CPU's resident memory."""
    if device.type != "cpu":
        return None
    return available_mib() if limit_mib is None else limit_mib


def _frames_to_do(entries: Sequence[ManifestEntry], spec: OutputSpec, made_with: Mapping[str, Any], plan: ScalePlan,
                  overwrite: bool, summary: RunSummary) -> tuple[list[ManifestEntry], dict[str, dict[str, Any]]]:
    """The entries to (re)compute, and what each entry's outputs are made from; counts the
    skipped frames and lists the redone ones in ``summary``."""
    todo = []
    made_from: dict[str, dict[str, Any]] = {}
    for entry in entries:
        made_from[entry.id] = frame_made_from(entry, {**made_with, **plan.record((entry.height, entry.width))})
        reason = None if overwrite else spec.verdict(entry.id, made_from[entry.id])
        if not overwrite and reason is None:
            summary.skipped += 1
            continue
        if reason not in (None, NOT_DONE):
            summary.redone[entry.id] = reason
        todo.append(entry)
    return todo, made_from


@dataclass
class _Pass:
    """One pass of the network over a run's batches: what its steps share and the summary they fill."""

    model: Predictor
    spec: OutputSpec
    plan: ScalePlan
    summary: RunSummary
    made_from: dict[str, dict[str, Any]]
    chosen: str | None
    """The precision; None until ``auto`` decides on the first batch."""
    observer: Observer
    on_warning: Callable[[str], None]
    strict: bool = False
    """Fail the frames whose inputs disagree, instead of warning."""
    support_sampled: bool = False
    """Whether a frame was already given to :meth:`finisher` to measure its unsupported share."""

    def run(self, batches: list[list[ManifestEntry]], io_threads: int, batch_size: int) -> None:
        """Load, predict and write every batch; the run's times and peak memory into the summary."""
        device, summary = self.model.device, self.summary
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(device)
        start = time.perf_counter()
        writer = OutputWriter(self.spec, self.frame_done, workers=io_threads, max_pending=2 * batch_size + 2)
        try:
            with BatchLoader(batches, workers=io_threads, prefetch=2, check_inputs=True) as loader:
                for loaded in loader:
                    for failure in loaded.failures:
                        self.frame_done(failure.id, failure)
                    for frame_scale, frames in self.by_scale(self.screened(loaded.frames)).items():
                        self.predict_and_write(frames, frame_scale, writer)
            writer.finish()
        finally:
            writer.close()
            summary.wall_s = time.perf_counter() - start
            summary.peak_rss_mib = peak_rss_mib()
            if device.type == "cuda":
                summary.peak_gpu_mib = torch.cuda.max_memory_allocated(device) / 2**20

    def finisher(self, frame: Frame, scale: float) -> Callable[[dict[str, np.ndarray]], float | None]:
        """What runs on ``frame``'s maps (run at ``scale``) before they are written: the uncertainty
        and the masks of :func:`~sdgdepth_cli.inference.support.finish_maps`; it returns the share
        masked (None when nothing is asked to be)."""
        usable = self.plan.usable_disparity
        searched = None if usable is None else usable / scale
        # A run that does not mask still says, from its first frame, how much of the depth nothing
        # supports: one frame's stereo check, decided here in the loading thread so that one writer runs it.
        sample = not self.spec.mask_unsupported and not self.support_sampled
        self.support_sampled = self.support_sampled or sample

        def finish(maps: dict[str, np.ndarray]) -> float | None:
            share = finish_maps(maps, frame.left, frame.right, frame.hint_disparity, frame.entry.focal_baseline,
                                searched, self.spec.needs_uncertainty, self.spec.max_uncertainty_m,
                                self.spec.mask_unsupported, measure=sample)
            if share is not None:
                self.summary.unsupported_sample = (frame.entry.id, share)
            # the network's depth has a value everywhere: what is 0 now was masked
            return float((maps["depth"] <= 0).mean()) if self.spec.masks else None
        return finish

    def frame_done(self, frame_id: str, failure: FrameFailure | None, masked: float | None = None) -> None:
        """Count a finished frame (written, with the share ``masked``, or failed) and tell the observer."""
        if failure is None:
            self.summary.written += 1
            if masked is not None:
                self.summary.masked[frame_id] = masked
        else:  # a frame that was to be redone and failed counts as failed only, so the counts add up
            self.summary.failed += 1
            self.summary.failures.append(failure)
            self.summary.redone.pop(frame_id, None)
        if failure is not None:
            self.observer.say(f"frame {frame_id} failed: {failure.reason}")
        self.observer.advance()

    def screened(self, frames: list[Frame]) -> list[Frame]:
        """``frames`` less those whose inputs disagree when ``strict`` (failed); every finding
        is said and listed in the summary."""
        kept = []
        for frame in frames:
            frame_id = frame.entry.id
            for finding in frame.findings:
                self.summary.frame_warnings.append((frame_id, finding))
                if not self.strict:
                    self.on_warning(f"frame {frame_id}: inputs disagree: {finding.message}")
            if self.strict and frame.findings:
                reason = "; ".join(finding.message for finding in frame.findings)
                self.frame_done(frame_id, FrameFailure(frame_id, f"inputs disagree (--strict): {reason}"))
            else:
                kept.append(frame)
        return kept

    def by_scale(self, frames: list[Frame]) -> dict[float, list[Frame]]:
        """The frames of a batch by the scale each runs at; says the first range problem of the run."""
        groups: dict[float, list[Frame]] = {}
        for frame in frames:
            chosen, fits = self.plan.frame_scale((frame.entry.height, frame.entry.width), frame.hint_disparity)
            if fits < chosen:
                self.summary.beyond_range += 1
                if self.summary.beyond_range == 1:
                    _warn(self.summary, self.on_warning, range_warning(self.plan, frame, chosen, fits, self.summary.preset))
            groups.setdefault(chosen, []).append(frame)
        return groups

    def predict_and_write(self, frames: list[Frame], scale: float, writer: OutputWriter) -> None:
        """Predict equal-size ``frames`` at ``scale`` and hand their finite maps to ``writer``;
        a network failure or a non-finite output fails the frames it concerns."""
        tick = time.perf_counter()
        try:
            maps = self.predict(frames, scale)
        except (RuntimeError, ValueError) as exc:  # e.g. out of memory on a huge frame
            method = getattr(self.model, "method", "network")  # a classical method's predictor names it
            for frame in frames:
                self.frame_done(frame.entry.id, FrameFailure(frame.entry.id, f"{method} failed: {exc}"))
            return
        finally:
            self.summary.network_s += time.perf_counter() - tick
        for frame, maps_of_frame in zip(frames, maps):
            problem = non_finite_output(maps_of_frame, self.chosen)
            if problem is None:
                writer.submit(frame, maps_of_frame, self.made_from[frame.entry.id], self.finisher(frame, scale))
            else:
                self.frame_done(frame.entry.id, FrameFailure(frame.entry.id, problem))

    def predict(self, frames: list[Frame], scale: float) -> list[dict[str, np.ndarray]]:
        """The maps of ``frames``; under ``auto``, the first call decides the precision by
        measuring both candidates, and records it in the summary and in every frame's record."""
        if self.chosen is not None:
            return predict_maps(self.model, frames, scale, self.spec.network_outputs, self.chosen)
        choice, outputs = choose_precision(self.model, stack_frames(frames, self.model.device, scale))
        self.chosen = self.summary.precision = choice.precision
        self.summary.precision_choice = choice.describe()
        for record in self.made_from.values():
            record["precision"] = choice.precision
        return frame_maps(outputs, frames, self.spec.network_outputs)
