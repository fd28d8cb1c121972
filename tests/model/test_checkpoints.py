"""Checkpoint formats, key mapping both ways, and one-line errors for unusable weights."""

from __future__ import annotations

import pickle
from dataclasses import replace

import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.model import SDGDepthNet, load_model
from sdgdepth_cli.model.checkpoints import (
    FORMAT_VERSION,
    UNUSED_AUTHORS_PREFIXES,
    from_authors_state_dict,
    read_checkpoint,
    save_checkpoint,
    to_authors_state_dict,
)
from sdgdepth_cli.model.config import config_to_dict, get_preset, switched_off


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
    ours, preset, config, written_by = read_checkpoint(tmp_path / "model_kitti.pth")
    assert preset is None and config is None and written_by is None
    assert "propagation.offset_head.0.conv.weight" in ours


@pytest.mark.slow
def test_our_format_records_the_preset(tmp_path, reference_model):
    save_checkpoint(tmp_path / "w.pt", reference_model.network.state_dict(), reference_model.config, "official",
                    {"epoch": 3})
    model = load_model(tmp_path / "w.pt", device="cpu")
    assert model.preset == "official"
    with pytest.raises(InputError, match="saved for preset 'official', not 'lite'"):
        load_model(tmp_path / "w.pt", preset="lite", device="cpu")


def test_our_format_records_the_whole_config(tmp_path):
    """The network is built from the stored config, not from today's preset of that name."""
    config = switched_off(replace(get_preset("lite"), max_disparity=64, samples_s3=6), ["learned_offsets"])
    save_checkpoint(tmp_path / "w.pt", SDGDepthNet(config).state_dict(), config, "lite")
    payload = torch.load(tmp_path / "w.pt", weights_only=True)
    assert payload["version"] == FORMAT_VERSION == 2 and payload["preset"] == "lite"
    assert payload["config"] == config_to_dict(config) and payload["config"]["ablation"]["learned_offsets"] is False
    assert read_checkpoint(tmp_path / "w.pt").config == config
    model = load_model(tmp_path / "w.pt", preset="lite", device="cpu")
    assert model.config == config and model.preset == "lite"


def test_version_1_files_take_their_preset_and_switches(tmp_path):
    config = switched_off(get_preset("lite"), ["use_conversion"])
    state = SDGDepthNet(config).state_dict()
    torch.save({"format": "sdgdepth", "version": 1, "preset": "lite", "model": state,
                "ablation": {"use_conversion": False}}, tmp_path / "v1.pt")
    assert read_checkpoint(tmp_path / "v1.pt").config == config
    assert load_model(tmp_path / "v1.pt", device="cpu").config == config
    torch.save({"format": "sdgdepth", "version": 1, "preset": "huge", "model": state}, tmp_path / "unknown.pt")
    assert read_checkpoint(tmp_path / "unknown.pt").config is None
    with pytest.raises(InputError, match="unknown.pt: unknown preset 'huge'"):
        load_model(tmp_path / "unknown.pt", device="cpu")


def test_bundled_weights_of_version_1_still_load():
    for preset in ("lite", "guided"):
        model = load_model(None, preset=preset, device="cpu")
        assert model.preset == preset and model.config == get_preset(preset)


@pytest.mark.parametrize("change, message", [
    ({"version": 3}, "unsupported sdgdepth checkpoint version 3"),
    ({"config": {"max_disparity": 64, "wings": 2}}, "checkpoint config is not usable \\(unknown config field\\(s\\): wings\\)"),
    ({"config": {"max_disparity": 100}}, "checkpoint config is not usable \\(invalid ModelConfig: max_disparity"),
    ({"config": {"ablation": {"use_wings": False}}}, "checkpoint config is not usable"),
    ({"config": None}, "checkpoint config is not usable"),
])
def test_a_broken_record_is_one_line(tmp_path, change, message):
    config = get_preset("lite")
    save_checkpoint(tmp_path / "w.pt", SDGDepthNet(config).state_dict(), config, "lite")
    payload = torch.load(tmp_path / "w.pt", weights_only=True) | change
    torch.save(payload, tmp_path / "w.pt")
    with pytest.raises(InputError, match=message) as err:
        read_checkpoint(tmp_path / "w.pt")
    assert "\n" not in str(err.value)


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


def _zip_without(tmp_path, record: str):
    import zipfile

    torch.save({"a": torch.zeros(2)}, tmp_path / "ok.pth")
    with zipfile.ZipFile(tmp_path / "ok.pth") as source, zipfile.ZipFile(tmp_path / "foreign.pth", "w") as target:
        for name in source.namelist():
            if not name.endswith("/" + record):
                target.writestr(name, source.read(name))
    return tmp_path / "foreign.pth"


@pytest.mark.parametrize("case, expected", [
    ("empty", "cannot load weights: the file is empty"),
    ("text", "cannot load weights: not a PyTorch checkpoint (neither the zip archive torch.save writes nor a pickle)"),
    ("cut", "cannot load weights: a zip archive cut short or damaged (its central directory is missing)"),
    ("no version", "cannot load weights: a zip archive, but not one torch.save wrote (no version in it)"),
])
def test_files_that_are_no_checkpoint_say_what_they_are(tmp_path, case, expected):
    path = tmp_path / "w.pth"
    if case == "empty":
        path.write_bytes(b"")
    elif case == "text":
        path.write_text("{'model': 'a text file'}\n")
    elif case == "cut":
        torch.save({"a": torch.zeros(1000)}, path)
        path.write_bytes(path.read_bytes()[:2000])
    else:
        path = _zip_without(tmp_path, "version")
    with pytest.raises(InputError) as err:
        read_checkpoint(path)
    assert str(err.value).startswith(f"{path}: {expected}")


@pytest.mark.parametrize("label", ["\x1b[31mred\nsecond line", "x" * 65, 7, ["official"]])
def test_a_recorded_preset_label_must_be_a_short_plain_name(tmp_path, label):
    torch.save({"format": "sdgdepth", "version": 2, "preset": label, "config": {}, "model": {"a": torch.zeros(1)}},
               tmp_path / "w.pt")
    with pytest.raises(InputError, match="checkpoint records an unusable preset label") as err:
        read_checkpoint(tmp_path / "w.pt")
    assert "\n" not in str(err.value) and "\x1b" not in str(err.value)


def test_a_pickle_torch_cannot_load_safely_is_refused_without_torch_chatter(tmp_path, recwarn):
    torch.save({"model": {"a": torch.zeros(1)}}, tmp_path / "old.pth", pickle_protocol=4,
               _use_new_zipfile_serialization=False)
    with pytest.raises(InputError, match="old.pth: cannot load weights"):
        read_checkpoint(tmp_path / "old.pth")
    assert [str(w.message) for w in recwarn] == []


def test_our_checkpoints_record_the_package_version_that_wrote_them(tmp_path):
    from sdgdepth_cli import __version__

    config = get_preset("lite")
    save_checkpoint(tmp_path / "w.pt", SDGDepthNet(config).state_dict(), config, "lite")
    assert torch.load(tmp_path / "w.pt", weights_only=True)["written_by"] == f"sdgdepth {__version__}"
    assert read_checkpoint(tmp_path / "w.pt").written_by == f"sdgdepth {__version__}"
