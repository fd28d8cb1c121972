"""Every job reports through one protocol (sdgdepth_cli.core.observer): its stages, each item, its lines."""

from __future__ import annotations

from pathlib import Path

from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.datasets.prepare import prepare_dataset
from sdgdepth_cli.synth.generate import SynthRequest, generate
from sdgdepth_cli.synth.rig import Rig

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"


class Recording:
    """An observer that keeps every call."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def stage(self, name, total=None, done=0) -> None:
        self.calls.append(("stage", name, total, done))

    def advance(self, items=1, **status) -> None:
        self.calls.append(("advance", items, status))

    def say(self, line) -> None:
        self.calls.append(("say", line))


def test_the_silent_observer_and_the_progress_bar_take_every_call(capsys):
    observers: list[Observer] = [SILENT, ProgressObserver(DeferredProgress("frames", enabled=False), {"loss": "-"})]
    for observer in observers:
        observer.stage("work", 2)
        observer.advance()
        observer.stage("work", 3, 1)
        observer.advance(2, loss="0.5")
        observer.say("a line")
    assert capsys.readouterr().err.count("a line") == 1  # the bar says it on stderr; SILENT does not


def test_prepare_tells_its_stage_and_each_frame(tmp_path):
    observer = Recording()
    prepare_dataset(SAMPLE, tmp_path / "prepared", "kitti-completion", observer=observer)
    assert observer.calls == [("stage", "prepare", 3, 0)] + [("advance", 1, {})] * 3


def test_synth_tells_its_stage_and_each_frame_rendered_or_already_there(tmp_path):
    request = SynthRequest(tmp_path / "scenes", 2, 0, Rig(width=256, height=128), "generic")
    for _ in range(2):  # the second run finds both frames there
        observer = Recording()
        generate(request, observer)
        assert observer.calls == [("stage", "synth", 2, 0)] + [("advance", 1, {})] * 2
