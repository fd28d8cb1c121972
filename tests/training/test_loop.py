"""The training loop on a tiny preset: it trains, checkpoints, resumes exactly and skips NaNs."""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import replace

import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import Silent
from sdgdepth_cli.model import load_model
from sdgdepth_cli.model.ablation import ABLATION_SWITCHES
from sdgdepth_cli.model.checkpoints import recorded_config
from sdgdepth_cli.model.config import switched_off
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.runtime.launch import LaunchContext
from sdgdepth_cli.training import loop
from sdgdepth_cli.training.checkpoint import read_training_checkpoint, write_training_checkpoint
from sdgdepth_cli.training.distributed import epoch_batches
from sdgdepth_cli.training.loop import train
from sdgdepth_cli.training.options import Position, TrainOptions
from sdgdepth_cli.training.self_supervised import SelfSupervisedWeights
from tests.fixtures.tiny_preset import TINY_PRESET, tiny_config


def _options(manifest, out, **kw) -> TrainOptions:
    base = dict(data=(manifest,), out=out, config=tiny_config(), preset=TINY_PRESET, epochs=2, batch_size=1,
                crop=(128, 256), milestones=(1,))
    return TrainOptions(**(base | kw))


def _model(path):
    return read_training_checkpoint(path)["model"]


def test_epoch_batches_cover_every_frame_and_agree_across_processes():
    one = epoch_batches(5, 2, seed=3, epoch=0, group=LaunchContext())
    assert len(one) == 3 and sorted(sum(one, [])[:5]) == [0, 1, 2, 3, 4]
    assert epoch_batches(5, 2, 3, 0, LaunchContext()) == one
    assert epoch_batches(5, 2, 3, 1, LaunchContext()) != one
    ranks = [epoch_batches(5, 2, 3, 0, LaunchContext(r, 2, r)) for r in (0, 1)]
    assert len(ranks[0]) == len(ranks[1]) == 2
    assert set(sum(ranks[0] + ranks[1], [])) == {0, 1, 2, 3, 4}


@pytest.mark.slow
def test_training_writes_checkpoints_history_and_weights(manifest, tmp_path):
    out = tmp_path / "run"
    summary = train(_options(manifest, out, val=manifest))
    assert summary["epochs"] == 2 and summary["steps"] == 4 and summary["skipped"] == 0
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["epoch"] for h in history] == [1, 2]
    assert all(math.isfinite(h["loss"]) and h["loss"] > 0 for h in history)
    assert history[0]["lr"] == pytest.approx(1e-3) and history[1]["lr"] == pytest.approx(5e-4)  # halved after epoch 1
    assert history[1]["val"]["frames"] == 2 and math.isfinite(history[1]["val"]["rmse"])
    for name in ("last.pt", "epoch_001.pt", "epoch_002.pt", "model.pt"):
        assert (out / name).is_file()
    payload = read_training_checkpoint(out / "last.pt")
    position = dict(payload["position"])
    assert position.pop("seconds_before_epoch") > 0  # the two epochs' training time
    assert position == {"epoch": 2, "step_in_epoch": 0, "global_step": 4, "skipped": 0, "epoch_loss_sums": {},
                        "epoch_finite_steps": 0, "epoch_seconds": 0.0}
    assert payload["scheduler"]["last_epoch"] == 2
    model = load_model(out / "model.pt", device="cpu")  # the config is the checkpoint's: no preset of that name
    assert model.preset == TINY_PRESET and model.config == tiny_config()


@pytest.mark.slow
def test_resume_continues_exactly(manifest, tmp_path):
    train(_options(manifest, tmp_path / "straight"))
    train(_options(manifest, tmp_path / "split", epochs=1))
    train(_options(manifest, tmp_path / "split", resume=True))
    a, b = _model(tmp_path / "straight/last.pt"), _model(tmp_path / "split/last.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)
    opt_a = read_training_checkpoint(tmp_path / "straight/last.pt")["optimizer"]["state"]
    opt_b = read_training_checkpoint(tmp_path / "split/last.pt")["optimizer"]["state"]
    assert all(torch.equal(opt_a[k]["exp_avg"], opt_b[k]["exp_avg"]) for k in opt_a)


class _Interrupt(Exception):
    pass


class _StopAfter(Silent):
    def __init__(self, steps: int) -> None:
        self.steps = steps

    def advance(self, items=1, **status) -> None:
        self.steps -= 1
        if self.steps < 0:
            raise _Interrupt


@pytest.mark.slow
def test_resume_in_the_middle_of_an_epoch_is_exact(manifest, tmp_path):
    train(_options(manifest, tmp_path / "straight", epochs=1))
    with pytest.raises(_Interrupt):  # stopped during the 2nd step, after last.pt of step 1
        train(_options(manifest, tmp_path / "split", epochs=1, save_every=1), _StopAfter(1))
    assert read_training_checkpoint(tmp_path / "split/last.pt")["position"]["step_in_epoch"] == 1
    train(_options(manifest, tmp_path / "split", epochs=1, save_every=1, resume=True))
    a, b = _model(tmp_path / "straight/last.pt"), _model(tmp_path / "split/last.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)
    # The epoch's record covers both steps, the one before the interruption included.
    assert _losses(tmp_path / "split") == _losses(tmp_path / "straight")


def _losses(out):
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    return [(h["epoch"], h["steps"], h["loss"], h["loss_hint"], h["skipped"]) for h in history]


@pytest.mark.slow
def test_resume_between_the_last_step_and_the_validation_of_an_epoch(manifest, tmp_path, monkeypatch):
    train(_options(manifest, tmp_path / "straight", epochs=1, val=manifest))
    real = loop.validate

    def interrupted(*args, **kwargs):
        monkeypatch.setattr(loop, "validate", real)
        raise _Interrupt

    monkeypatch.setattr(loop, "validate", interrupted)
    with pytest.raises(_Interrupt):  # last.pt already holds both steps of the epoch
        train(_options(manifest, tmp_path / "split", epochs=1, val=manifest, save_every=1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        train(_options(manifest, tmp_path / "split", epochs=1, val=manifest, save_every=1, resume=True))
    assert _losses(tmp_path / "split") == _losses(tmp_path / "straight")
    assert math.isfinite(_losses(tmp_path / "split")[0][2])


def test_a_missing_validation_file_fails_before_training(manifest, tmp_path):
    val = tmp_path / "val" / "manifest.jsonl"
    val.parent.mkdir()
    lines = manifest.read_text().splitlines()
    val.write_text(lines[0] + "\n")  # relative paths now point into val/, where no file is
    with pytest.raises(InputError, match="file not found .*left of frame"):
        train(_options(manifest, tmp_path / "run", val=val))
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_non_finite_losses_are_skipped_and_counted(manifest, tmp_path, monkeypatch):
    real = loop.compute_loss
    calls = []

    def poisoned(*args, **kwargs):
        losses = real(*args, **kwargs)
        calls.append(1)
        if len(calls) in (1, 3):
            losses["total"] = losses["total"] * float("nan") if len(calls) == 1 else losses["total"] + float("inf")
        return losses

    monkeypatch.setattr(loop, "compute_loss", poisoned)
    out = tmp_path / "run"
    summary = train(_options(manifest, out))
    assert summary["skipped"] == 2 and summary["steps"] == 4
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["skipped"] for h in history] == [1, 1] and all(math.isfinite(h["loss"]) for h in history)
    state = _model(out / "last.pt")
    assert all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point())
    assert read_training_checkpoint(out / "last.pt")["position"]["skipped"] == 2


@pytest.mark.slow
def test_refuses_to_overwrite_or_to_resume_nothing(manifest, tmp_path):
    with pytest.raises(InputError, match="no checkpoint to resume"):
        train(_options(manifest, tmp_path / "run", resume=True))
    train(_options(manifest, tmp_path / "run", epochs=1))
    with pytest.raises(InputError, match="already holds a run"):
        train(_options(manifest, tmp_path / "run", epochs=1))
    with pytest.raises(InputError, match="ablation switches off \\[\\], this run asks for \\['use_conversion'\\]"):
        train(_options(manifest, tmp_path / "run", resume=True, config=switched_off(tiny_config(), ["use_conversion"])))
    with pytest.raises(InputError, match="network config {'max_disparity': 64}, this run asks for {'max_disparity': 96}"):
        train(_options(manifest, tmp_path / "run", resume=True, config=replace(tiny_config(), max_disparity=96)))


def test_bad_options_are_input_errors(manifest, tmp_path):
    with pytest.raises(InputError, match="multiple of 128"):
        train(_options(manifest, tmp_path / "run", crop=(100, 128)))
    with pytest.raises(InputError, match="fp16 training needs a CUDA"):
        train(_options(manifest, tmp_path / "run", precision="fp16", device="cpu"))


def test_a_crop_whose_deepest_maps_hold_one_value_is_refused_before_training(manifest, tmp_path):
    """At 128x128 and batch size 1 the context nets' bottlenecks (1/128 of the crop) are 1x1:
    batch norm cannot train on one value per channel, so the run is refused naming what works."""
    with pytest.raises(InputError, match=r"crop 128x128 \(height x width\) at batch size 1 .* one value per channel"
                                         r".*use --crop 128x256 \(or 256x128\) or larger, or --batch-size 2"):
        train(_options(manifest, tmp_path / "run", crop=(128, 128), batch_size=1))
    assert not (tmp_path / "run").exists()
    for crop, batch_size in (((128, 256), 1), ((256, 128), 1), ((128, 128), 2)):
        loop.check_options(_options(manifest, tmp_path / "run", crop=crop, batch_size=batch_size))
    # adapt's objective keeps the batch norms' statistics: nothing for them to learn at any crop
    loop.check_options(_options(manifest, tmp_path / "run", crop=(128, 128), self_supervised=SelfSupervisedWeights()))


@pytest.mark.slow
@pytest.mark.parametrize("switch", ABLATION_SWITCHES)
def test_each_ablation_trains(manifest, tmp_path, switch):
    out = tmp_path / switch
    summary = train(_options(manifest, out, epochs=1, batch_size=2, config=switched_off(tiny_config(), [switch])))
    assert summary["skipped"] == 0
    history = json.loads((out / "history.jsonl").read_text())
    assert math.isfinite(history["loss"])
    if switch == "use_propagation":
        assert history["loss_hint"] == 0.0
    assert recorded_config(read_training_checkpoint(out / "last.pt"), "last.pt").ablation.off == (switch,)
    assert load_model(out / "model.pt", device="cpu").config.ablation.off == (switch,)


def test_a_position_inside_an_epoch_reads_back_from_the_training_checkpoint(manifest, tmp_path):
    """Every field of :class:`Position`, the part-done epoch's statistics included, comes back from
    ``last.pt`` as ``--resume`` rebuilds it (a field lost there would change the resumed epoch)."""
    network = SDGDepthNet(tiny_config())
    optimizer = torch.optim.Adam(network.parameters())
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=[1])
    position = Position(epoch=3, step_in_epoch=7, global_step=52, skipped=2, epoch_loss_sums={"loss": 12.5, "loss_hint": 0.25},
                        epoch_finite_steps=6, epoch_seconds=81.75)
    write_training_checkpoint(tmp_path / "last.pt", network, optimizer, scheduler, position,
                                   _options(manifest, tmp_path))
    restored = Position(**read_training_checkpoint(tmp_path / "last.pt")["position"])
    assert restored == position and restored.epoch_skipped == 1


@pytest.mark.slow
@pytest.mark.parametrize("precision, expected", [("fp32", "ieee"), ("tf32", "tf32")])
def test_training_allows_tf32_only_for_tf32(manifest, tmp_path, monkeypatch, tf32_defaults,
                                            precision, expected):
    conv = torch.backends.cudnn.conv
    real, seen = loop.compute_loss, []

    def recording(*args, **kwargs):
        seen.append(conv.fp32_precision)
        return real(*args, **kwargs)

    monkeypatch.setattr(loop, "compute_loss", recording)
    train(_options(manifest, tmp_path / "run", epochs=1, precision=precision))
    assert seen == [expected, expected] and conv.fp32_precision == "tf32"


def test_a_step_skipped_for_a_non_finite_gradient_still_updates_the_scaler():
    network = torch.nn.Linear(1, 1, bias=False)
    torch.nn.init.zeros_(network.weight)
    optimizer = torch.optim.SGD(network.parameters(), lr=0.1)
    scaler = torch.amp.GradScaler("cpu", init_scale=1024.0)
    # sqrt at 0: a finite loss with an infinite gradient, as an fp16 overflow in the backward pass
    assert not loop.optimizer_step(network.weight.sqrt().sum(), network, optimizer, scaler, clip_norm=1.0)
    assert scaler.get_scale() == 512.0 and network.weight.item() == 0.0  # backed off, no update
    optimizer.zero_grad(set_to_none=True)
    with torch.no_grad():
        network.weight.fill_(1.0)
    assert loop.optimizer_step(network.weight.square().sum(), network, optimizer, scaler, clip_norm=1.0)
    assert network.weight.item() < 1.0


@pytest.mark.slow
def test_train_only_updates_the_named_modules_and_keeps_the_others_exact(manifest, tmp_path):
    out = tmp_path / "run"
    train(_options(manifest, tmp_path / "full", epochs=1))
    init = tmp_path / "full" / "model.pt"
    train(_options(manifest, out, epochs=1, init=init, train_only=("conversion",)))
    before, after = load_model(init, device="cpu").network.state_dict(), _model(out / "last.pt")
    changed = {k.split(".")[0] for k in before if not torch.equal(before[k], after[k])}
    assert changed == {"conversion"}  # weights and batch-norm statistics of every other module untouched
    with pytest.raises(InputError, match="modules that learn \\['conversion'\\], this run asks for \\[\\]"):
        train(_options(manifest, out, epochs=2, init=init, resume=True))
    with pytest.raises(InputError, match="no module fusions in this network"):
        train(_options(manifest, tmp_path / "bad", epochs=1, train_only=("fusions",)))


def test_training_mode_leaves_frozen_modules_in_eval():
    network = loop.SDGDepthNet(tiny_config())
    loop.training_mode(network, ("conversion",))
    norms = lambda module: [m for m in module.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]  # noqa: E731
    assert network.training and network.refine_s2.training  # frozen modules still give their training outputs
    assert all(m.training for m in norms(network.conversion))
    assert norms(network.refine_s2) and not any(m.training for m in norms(network.refine_s2))
