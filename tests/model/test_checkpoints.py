"""Checkpoint formats, key mapping both ways, and one-line errors for unusable weights."""

from __future__ import annotations

import pickle

import pytest
import torch

from sdgdepth_cli.errors import InputError
from sdgdepth_cli.model import load_model
from sdgdepth_cli.model.checkpoints import (
    UNUSED_AUTHORS_PREFIXES,
    from_authors_state_dict,
    read_checkpoint,
    save_checkpoint,
    to_authors_state_dict,
)


def test_every_published_key_maps_to_our_network(authors_state, reference_model):
    ours = from_authors_state_dict(authors_state)
    assert set(ours) == set(reference_model.network.state_dict())
    dropped = [k for k in authors_state if k.startswith(UNUSED_AUTHORS_PREFIXES)]
    assert len(ours) + len(dropped) == len(authors_state)


def test_key_mapping_round_trips_to_the_published_names(authors_state):
    unused = {k: tuple(v.shape) for k, v in authors_state.items() if k.startswith(UNUSED_AUTHORS_PREFIXES)}
    back = to_authors_state_dict(from_authors_state_dict(authors_state), unused)
    assert set(back) == set(authors_state)
    assert all(torch.equal(back[k], authors_state[k]) for k in authors_state if k not in unused)


@pytest.mark.parametrize("wrap", ["authors", "bare", "module"])
def test_published_file_variants_load(tmp_path, authors_state, wrap):
    state = {"module." + k: v for k, v in authors_state.items()} if wrap == "module" else authors_state
    payload = {"model": state, "optimizer": {}, "step": 7, "epoch": 1} if wrap == "authors" else state
    torch.save(payload, tmp_path / "model_kitti.pth")
    ours, preset = read_checkpoint(tmp_path / "model_kitti.pth")
    assert preset is None
    assert "propagation.offset_head.0.conv.weight" in ours


def test_our_format_records_the_preset(tmp_path, reference_model):
    save_checkpoint(tmp_path / "w.pt", reference_model.network.state_dict(), "official", {"epoch": 3})
    model = load_model(tmp_path / "w.pt", device="cpu")
    assert model.preset == "official"
    with pytest.raises(InputError, match="saved for preset 'official', not 'lite'"):
        load_model(tmp_path / "w.pt", preset="lite", device="cpu")


def test_mismatched_weights_name_the_first_bad_keys(tmp_path, authors_state):
    state = dict(authors_state)
    del state["dres0.0.0.weight"]
    state["extra.weight"] = torch.zeros(1)
    state["classif2.2.weight"] = torch.zeros(3)
    torch.save({"model": state}, tmp_path / "bad.pth")
    with pytest.raises(InputError) as err:
        load_model(tmp_path / "bad.pth", device="cpu")
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(tmp_path / "bad.pth"))
    assert "1 missing: coarse_stems.0.enter.0.0.weight" in message
    assert "1 unexpected: extra.weight" in message
    assert "1 mis-shaped: coarse_head.2.weight (3,)" in message


def test_unusable_files_fail_in_one_line(tmp_path):
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint at all")
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(InputError, match="junk.pth: cannot load weights"):
        read_checkpoint(tmp_path / "junk.pth")
    with pytest.raises(InputError, match="list.pth: not a model checkpoint"):
        read_checkpoint(tmp_path / "list.pth")
    with pytest.raises(InputError, match="missing.pth: weights file not found"):
        read_checkpoint(tmp_path / "missing.pth")


class _Payload:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_pickled_code_is_refused(tmp_path):
    with open(tmp_path / "evil.pth", "wb") as handle:
        pickle.dump({"model": _Payload()}, handle)
    with pytest.raises(InputError, match="evil.pth: cannot load weights"):
        read_checkpoint(tmp_path / "evil.pth")
