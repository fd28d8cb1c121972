"""Weights with NaN or infinite values are refused when they are loaded, naming the first tensor."""

from __future__ import annotations

import pytest
import torch

from benchmarks.common.reference import authors_state_dict
from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.model import load_model
from sdgdepth_cli.model.checkpoints import UNUSED_AUTHORS_PREFIXES, check_finite, from_authors_state_dict
from sdgdepth_cli.model.config import get_preset
from sdgdepth_cli.model.network import SDGDepthNet
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_plane_frames


def _poisoned(value: float = float("nan")) -> tuple[dict[str, torch.Tensor], str]:
    state = authors_state_dict()
    key = next(k for k, v in state.items()
               if v.is_floating_point() and v.numel() > 4 and not k.startswith(UNUSED_AUTHORS_PREFIXES))
    state[key] = state[key].clone()
    state[key].view(-1)[3] = value
    return state, key


@pytest.mark.slow
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_load_model_refuses_non_finite_weights_naming_the_tensor(tmp_path, value):
    state, key = _poisoned(value)
    torch.save({"model": state}, tmp_path / "bad.pth")
    ours = next(iter(from_authors_state_dict({key: state[key]})))
    with pytest.raises(InputError, match=f"bad.pth: weights are not finite: tensor '{ours}' holds 1 NaN or infinite"):
        load_model(tmp_path / "bad.pth", device="cpu")


def test_the_first_bad_tensor_is_named_and_integers_are_not_checked():
    state = {"a.num_batches_tracked": torch.tensor(3), "b.weight": torch.ones(2),
             "c.weight": torch.tensor([1.0, float("nan")]), "d.weight": torch.tensor([float("nan")])}
    with pytest.raises(InputError, match="tensor 'c.weight' holds 1 NaN or infinite value\\(s\\) of 2"):
        check_finite(state, "x.pt")
    check_finite({k: v for k, v in state.items() if k < "c"}, "x.pt")


def test_convert_checkpoint_refuses_them_and_writes_nothing(tmp_path):
    state, _ = _poisoned()
    torch.save({"model": state}, tmp_path / "bad.pth")
    result = run_cli("convert", "checkpoint", str(tmp_path / "bad.pth"), str(tmp_path / "ours.pt"))
    assert result.exit_code == 1 and "weights are not finite" in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "ours.pt").exists()


def test_train_init_refuses_them_before_the_first_step(tmp_path):
    network = SDGDepthNet(get_preset("lite"))
    state = {k: v.clone() for k, v in network.state_dict().items()}
    first = next(k for k, v in state.items() if v.is_floating_point())
    state[first].view(-1)[0] = float("nan")
    torch.save({"model": state}, tmp_path / "nan.pt")
    manifest = write_plane_frames(tmp_path / "data", count=2)
    result = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "run"), "--preset",
                                       "lite", "--init", str(tmp_path / "nan.pt"), "--epochs", "1", "--crop", "128x256",
                                       "--device", "cpu", "--json")
    assert result.exit_code == 1 and f"tensor '{first}'" in result.output, result.output
    assert not (tmp_path / "run" / "last.pt").exists()
