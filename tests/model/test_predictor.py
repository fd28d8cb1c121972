"""The inference API: any size (symmetric edge padding), batch independence, input checks."""

from __future__ import annotations

import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.model import DEFAULT_PRESET, bundled_presets, bundled_weights, load_model
from sdgdepth_cli.model.checkpoints import read_checkpoint
from sdgdepth_cli.model.predictor import symmetric_padding
from sdgdepth_cli.runtime.devices import resolve_device


def test_padding_matches_the_published_evaluation():
    assert symmetric_padding(375, 1242, 128) == (19, 19, 4, 5)  # 375x1242 -> 384x1280
    assert symmetric_padding(256, 384, 128) == (0, 0, 0, 0)


def _frame(seed: int, height: int = 70, width: int = 100) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    left = torch.rand(1, 3, height, width, generator=g) * 255
    right = torch.roll(left, -3, dims=3)
    hint = torch.where(torch.rand(1, 1, height, width, generator=g) < 0.05, torch.full((1, 1, height, width), 3.0), torch.zeros(1))
    return left, right, hint


def test_any_size_comes_back_at_its_own_size(reference_model):
    left, right, hint = _frame(0)
    out = reference_model.predict(left, right, hint, 380.0)
    assert set(out) == {"depth", "refined_disparity", "disparity", "disparity_s3", "disparity_s4", "hint", "confidence"}
    assert all(v.shape == (1, 70, 100) and v.dtype == torch.float32 for v in out.values())
    assert torch.all((out["depth"] >= 0) & (out["depth"] <= 100))


@pytest.mark.slow
def test_batch_results_equal_single_frames(reference_model):
    frames = [_frame(s) for s in (1, 2)]
    batch = [torch.cat(parts) for parts in zip(*frames)]
    together = reference_model.predict(*batch, torch.tensor([380.0, 390.0]))
    for i, (frame, fb) in enumerate(zip(frames, (380.0, 390.0))):
        alone = reference_model.predict(*frame, fb)
        diff = (together["depth"][i] - alone["depth"][0]).abs()
        # Float noise only: the whole-pixel sampling of the 1/2 stage can flip on a handful of pixels.
        assert (diff <= 1e-3).float().mean() >= 0.995 and diff.max() < 0.05


def test_bad_shapes_are_named(reference_model):
    left, right, hint = _frame(0)
    with pytest.raises(ValueError, match="left must be"):
        reference_model.predict(left[:, :2], right, hint, 380.0)
    with pytest.raises(ValueError, match="hint_disparity must be"):
        reference_model.predict(left, right, hint[..., :10], 380.0)
    with pytest.raises(ValueError, match="focal_baseline must be"):
        reference_model.predict(left, right, hint, -1.0)


def test_devices_resolve_or_fail_clearly():
    assert resolve_device("cpu").type == "cpu"
    with pytest.raises(InputError, match="unknown device"):
        resolve_device("tpu:7")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="CUDA is not available"):
            resolve_device("cuda:0")


def test_no_weights_for_official_is_a_clear_error():
    with pytest.raises(InputError, match="no bundled weights for preset 'official'"):
        load_model(None, preset="official")


def _assert_holds_weights_of(model, path) -> None:
    state = read_checkpoint(path).state
    loaded = model.network.state_dict()
    assert sorted(loaded) == sorted(state)
    for name, value in state.items():
        assert torch.equal(loaded[name], value), name


@pytest.mark.parametrize("preset", ["guided", "lite"])  # the weights the README says ship
def test_each_bundled_preset_loads_the_weights_saved_for_it(preset):
    assert read_checkpoint(bundled_weights(preset)).preset == preset
    model = load_model(None, preset=preset, device="cpu")
    assert model.preset == preset
    _assert_holds_weights_of(model, bundled_weights(preset))


def test_without_weights_the_default_preset_guided_loads_its_bundled_weights():
    assert bundled_presets() == ("guided", "lite") and DEFAULT_PRESET == "guided"
    model = load_model(None, device="cpu")
    assert model.preset == "guided"
    _assert_holds_weights_of(model, bundled_weights("guided"))
    with pytest.raises(InputError, match="no bundled weights for preset 'official'"):
        bundled_weights("official")


def test_auto_takes_this_process_gpu_under_torchrun(monkeypatch, authors_state):
    import sdgdepth_cli.model.loading as loading

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("LOCAL_RANK", "1")
    assert resolve_device("auto") == resolve_device("cuda") == torch.device("cuda:1")
    assert resolve_device("auto", local_rank=0) == torch.device("cuda:0")
    monkeypatch.setattr(loading, "DepthModel", lambda network, preset, device, inference_only, written_by: device)  # no GPU to move to
    assert load_model(authors_state, preset="official", device="auto") == torch.device("cuda:1")
    monkeypatch.setenv("LOCAL_RANK", "one")
    with pytest.raises(InputError, match="torchrun environment: .*must be integers"):
        resolve_device("auto")


def test_predict_keys_are_documented_and_come_from_their_network_fields():
    from sdgdepth_cli.model.predictor import PREDICT_FIELDS, DepthModel

    assert list(PREDICT_FIELDS) == ["depth", "refined_disparity", "disparity", "disparity_s3", "disparity_s4",
                                    "hint", "confidence", "prior", "stereo_weight"]
    assert all(f"``{key}``" in DepthModel.predict.__doc__ for key in PREDICT_FIELDS)
    model = load_model(None, preset="guided", device="cpu")
    left, right, hint = _frame(3, 128, 128)  # a multiple of 128: nothing padded
    out = model.predict(left, right, hint, 380.0)
    with torch.no_grad():
        network = model.inference_network(left, right, hint, torch.tensor([380.0]))
    assert list(out) == list(PREDICT_FIELDS)
    for key, field in PREDICT_FIELDS.items():
        assert torch.equal(out[key], getattr(network, field)[:, 0]), key
