"""What an inference run did: counts, timings, memory, warnings; the JSON ``infer --json`` prints."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from sdgdepth_cli.core.consistency import Finding
from sdgdepth_cli.inference.frames import FrameFailure


@dataclass
class RunSummary:
    """What a run did; ``to_json`` is the machine-readable form ``--json`` prints."""

    frames: int = 0               # frames in this shard
    written: int = 0              # frames whose outputs were written in this run
    skipped: int = 0              # frames whose outputs already existed, made from the same inputs
    redone: dict[str, str] = field(default_factory=dict)  # id -> why its existing outputs were redone
    failed: int = 0
    failures: list[FrameFailure] = field(default_factory=list)
    wall_s: float = 0.0           # from the first frame decoded to the last file written
    network_s: float = 0.0        # time inside the forward passes
    peak_rss_mib: float = 0.0     # peak resident memory of this process
    peak_gpu_mib: float | None = None
    device: str = "cpu"
    preset: str | None = None
    precision: str = "fp32"       # the one used (what ``auto`` chose)
    precision_choice: str | None = None  # how ``auto`` chose it
    batch_size: int = 1
    shard: str = "0/1"
    out_dir: str = ""
    scales: dict[str, float] = field(default_factory=dict)  # "HxW" input size -> scale it runs at (auto: at most)
    beyond_range: int = 0         # frames run with hinted disparities beyond the network's range
    warnings: list[str] = field(default_factory=list)  # said once per run
    threads: int = 1              # CPU threads torch (or the exported file's engine) computed with
    engine: str = "pytorch"       # what ran the network (infer --engine)
    frame_warnings: list[tuple[str, Finding]] = field(default_factory=list)  # (id, what its inputs disagree on)
    masked: dict[str, float] = field(default_factory=dict)  # id -> share of pixels masked (uncertain, unsupported)
    unsupported_sample: tuple[str, float] | None = None  # (id, share of its pixels nothing supports): the
    # first frame written by a run that does not mask them (what --mask-unsupported would empty)

    @property
    def seconds_per_frame(self) -> float | None:
        """Mean wall time per written frame."""
        return self.wall_s / self.written if self.written else None

    @property
    def frames_per_s(self) -> float | None:
        return self.written / self.wall_s if self.written and self.wall_s > 0 else None

    def to_json(self) -> dict[str, object]:
        record = asdict(self)
        record["failures"] = [asdict(f) for f in self.failures]
        record["frame_warnings"] = [{"id": frame_id, **asdict(finding)} for frame_id, finding in self.frame_warnings]
        record["seconds_per_frame"] = self.seconds_per_frame
        record["frames_per_s"] = self.frames_per_s
        record["network_seconds_per_frame"] = self.network_s / self.written if self.written else None
        return record
