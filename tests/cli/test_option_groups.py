"""The option groups of the commands: with every option left out they make the request the library
makes with its own defaults (so the literal defaults of cli/ match the torch-backed request types),
each group refuses its bad combinations in one place, and a group's option defaults to its field."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from sdgdepth_cli.cli.adapt import DEFAULT_STEPS, AdaptNetwork, AdaptRun, AdaptSchedule, adapt_options
from sdgdepth_cli.cli.export import ExportFile
from sdgdepth_cli.cli.groups import FieldOption, option, option_group
from sdgdepth_cli.cli.infer import InferDataset, InferNetwork, InferOutputs, InferRun, infer_request
from sdgdepth_cli.cli.prepare import HintMaking, MiddleburyCalibration, PrepareSource, layout_options
from sdgdepth_cli.cli.score import ScoreReports, ScoreScope, score_request
from sdgdepth_cli.cli.synth import Scenes, SynthLayout, synth_request
from sdgdepth_cli.cli.train import Schedule, TrainData, TrainFolder, TrainNetwork, TrainRun, train_options
from sdgdepth_cli.model.ablation import Ablation
from sdgdepth_cli.model.config import PAPER_PRESET, get_preset

IN, OUT = Path("in"), Path("out")


def test_infer_defaults_are_the_requests():
    from sdgdepth_cli.inference.job import InferRequest

    made = infer_request(IN, InferNetwork(), InferDataset(), InferOutputs(out_dir=OUT), InferRun())
    assert made == InferRequest(IN, OUT)


def test_train_defaults_are_the_training_options():
    from sdgdepth_cli.training.options import TrainOptions

    made = train_options(TrainData(data=(IN,)), TrainNetwork(), Ablation(), Schedule(), TrainRun(), TrainFolder(out=OUT))
    assert made == TrainOptions(data=(IN,), out=OUT, config=get_preset(PAPER_PRESET), preset=PAPER_PRESET)


def test_adapt_defaults_are_the_adaptation_options_and_minutes_alone_set_no_steps():
    from sdgdepth_cli.training.adapt import AdaptOptions

    assert adapt_options(IN, OUT, AdaptNetwork(), AdaptSchedule(), AdaptRun()) == AdaptOptions(IN, OUT)
    assert AdaptOptions.steps == DEFAULT_STEPS
    timed = adapt_options(IN, OUT, AdaptNetwork(), AdaptSchedule(minutes=3.0), AdaptRun())
    assert (timed.steps, timed.minutes) == (None, 3.0)


def test_prepare_defaults_are_the_layout_options():
    from sdgdepth_cli.datasets.options import LayoutOptions

    assert layout_options(PrepareSource(), HintMaking(), MiddleburyCalibration()) == LayoutOptions()


def test_score_defaults_are_the_requests_with_the_two_ranges():
    from sdgdepth_cli.evaluation.metrics import DepthRange
    from sdgdepth_cli.evaluation.score_job import ScoreRequest
    from sdgdepth_cli.evaluation.scoring import ScoreOptions

    made = score_request(IN, OUT, None, ScoreScope(), ScoreReports(), None)
    assert made == ScoreRequest(IN, OUT, None, ScoreOptions(ranges=(DepthRange(0, 20), DepthRange(20, 100))), gates=[])


def test_synth_defaults_are_the_requests_with_a_lidar_and_a_process_per_core():
    from sdgdepth_cli.synth.generate import SynthRequest
    from sdgdepth_cli.synth.lidar import LidarSpec
    from sdgdepth_cli.synth.rig import Rig

    made = synth_request(OUT, Scenes(frames=2), SynthLayout(), None)
    assert made == SynthRequest(OUT, 2, 0, Rig(), "kitti-raw", spec=LidarSpec(), jobs=os.cpu_count() or 1)


@pytest.mark.parametrize("make, message", [
    (lambda: SynthLayout(layout="generic", split="val"), "only the kitti-completion layout has splits, not generic"),
    (lambda: Scenes(frames=1, kind="flying"), "flying scenes need --photos, and only they take it"),
    (lambda: ScoreScope(min_depth=5.0, max_depth=5.0), "--min-depth must be below --max-depth"),
    (lambda: TrainNetwork(preset="lite", selection_loss=1.0), "needs a preset with a prior fusion (guided), not lite"),
    (lambda: ExportFile(fmt="onnx", out_path=Path("model.pt")), "onnx files end in .onnx, not .pt"),
])
def test_each_group_refuses_its_bad_combinations(make, message):
    with pytest.raises(click.BadParameter, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        make()


@dataclass(frozen=True, kw_only=True)
class _Sizes:
    size: tuple[int, int] = option("size", default=(2, 3), text=lambda size: f"{size[0]}x{size[1]}",
                                   callback=lambda _c, _p, text: tuple(int(v) for v in text.split("x")), help="A size.")
    fast: bool = option("fast", default=False, help="Go fast.")
    on: bool = option("no-on", default=True, help="Turn it off.")


@click.command()
@option_group(_Sizes, "sizes")
def _show(sizes: _Sizes) -> None:
    click.echo(repr(sizes))


def test_a_group_reaches_its_command_whole_with_its_fields_defaults():
    assert CliRunner().invoke(_show, []).output.strip() == repr(_Sizes())
    given = CliRunner().invoke(_show, ["--size", "4x5", "--fast", "--no-on"]).output.strip()
    assert given == repr(_Sizes(size=(4, 5), fast=True, on=False))
    size = next(param for param in _show.params if param.opts == ["--size"])
    assert isinstance(size, FieldOption) and size.default == "2x3" and size.show_default
    assert "[default: 2x3]" in CliRunner().invoke(_show, ["--help"]).output
