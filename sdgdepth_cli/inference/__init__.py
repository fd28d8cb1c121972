"""Batch inference over prepared frames: decode ahead, predict in batches, write behind."""

from sdgdepth_cli.inference.frames import FrameFailure, plan_batches
from sdgdepth_cli.inference.outputs import FORMATS, OutputSpec
from sdgdepth_cli.io.output_paths import EXTRAS
from sdgdepth_cli.launch import LaunchContext
from sdgdepth_cli.inference.runner import (
    RunCallbacks,
    RunOptions,
    RunSummary,
    Shard,
    run_inference,
)

__all__ = ["EXTRAS", "FORMATS", "FrameFailure", "LaunchContext", "OutputSpec", "RunCallbacks", "RunOptions",
           "RunSummary", "Shard", "plan_batches", "run_inference"]
