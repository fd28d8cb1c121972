"""How an inference run goes over its frames: which of them (a shard), and with what options."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sdgdepth_cli.inference.plan import ScaleRequest
from sdgdepth_cli.io.manifest import ManifestEntry
from sdgdepth_cli.runtime.launch import LaunchContext


@dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count``: frames ``index, index + count, index + 2 count, ...``."""

    index: int = 0
    count: int = 1

    def __post_init__(self) -> None:
        if self.count < 1 or not 0 <= self.index < self.count:
            raise ValueError(f"shard must be K/N with 0 <= K < N, got {self.index}/{self.count}")

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    @classmethod
    def parse(cls, text: str) -> Shard:
        """Parse ``"K/N"``; raises ValueError with a readable message."""
        try:
            index, count = (int(part) for part in text.split("/"))
        except ValueError:
            raise ValueError(f"shard must look like K/N (e.g. 0/4), got {text!r}") from None
        return cls(index, count)

    def within(self, inner: Shard) -> Shard:
        """The shard of the whole set that is shard ``inner`` of this shard's frames."""
        return Shard(self.index + self.count * inner.index, self.count * inner.count)

    def of_process(self, launch: LaunchContext) -> Shard:
        """The part of this shard that process ``launch`` of a ``torchrun`` takes (alone: all of it)."""
        return self.within(Shard(launch.rank, launch.world_size)) if launch.world_size > 1 else self

    def select(self, entries: Sequence[ManifestEntry]) -> list[ManifestEntry]:
        """This shard's entries, in manifest order."""
        return list(entries[self.index::self.count])


@dataclass(frozen=True)
class RunOptions:
    """How a run goes over its frames: everything of ``infer`` but the model, the frames and the files."""

    batch_size: int = 1
    precision: str = "fp32"
    shard: Shard = Shard()
    overwrite: bool = False
    made_with: Mapping[str, Any] = field(default_factory=dict)
    """What else the outputs depend on (the method, the weights' stamp), recorded with each frame."""
    io_threads: int = 2
    """Threads decoding inputs and writing outputs alongside the network."""
    scale: ScaleRequest = ScaleRequest()
    memory_limit_mib: float | None = None
    strict: bool = False
