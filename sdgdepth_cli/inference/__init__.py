"""Batch inference over prepared frames: decode ahead, predict in batches, write behind."""

from sdgdepth_cli.inference.frames import FrameFailure, plan_batches
from sdgdepth_cli.inference.outputs import FORMATS, OutputSpec
from sdgdepth_cli.inference.run_options import RunOptions, Shard
from sdgdepth_cli.inference.runner import run_inference
from sdgdepth_cli.inference.summary import RunSummary
from sdgdepth_cli.io.output_paths import EXTRAS
from sdgdepth_cli.runtime.launch import LaunchContext

__all__ = ["EXTRAS", "FORMATS", "FrameFailure", "LaunchContext", "OutputSpec", "RunOptions",
           "RunSummary", "Shard", "plan_batches", "run_inference"]
