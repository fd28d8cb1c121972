"""sdgdepth export and infer --engine: the export forms compute what PyTorch's forms do, and the files
give PyTorch's depth."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import sdgdepth_cli.model.layers as layers
import sdgdepth_cli.model.prior as prior
from sdgdepth_cli.convert.export import example_inputs, export
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.exported import ExportedModel
from sdgdepth_cli.model import load_model
from sdgdepth_cli.model.config import PriorConfig
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames

SIZE = (64, 128)


@pytest.fixture
def exporting(monkeypatch):
    """The layers as an export sees them."""
    monkeypatch.setattr(prior, "exporting", lambda: True)
    monkeypatch.setattr(layers, "exporting", lambda: True)


def _hints(generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    left = torch.rand(2, 3, 40, 64, generator=generator) * 255
    right = torch.rand(2, 3, 40, 64, generator=generator) * 255
    disparity = torch.rand(2, 1, 40, 64, generator=generator) * 20 + 1
    disparity = torch.where(torch.rand(2, 1, 40, 64, generator=generator) < 0.05, disparity, torch.zeros_like(disparity))
    return left, right, disparity


@pytest.mark.parametrize("config", [PriorConfig(), PriorConfig(photometric_scale=10.0), PriorConfig(radius=3)])
def test_the_priors_export_form_is_its_eager_one(config, monkeypatch):
    left, right, disparity = _hints(torch.Generator().manual_seed(0))
    hint = torch.cat((disparity, torch.where(disparity > 0, 100 / disparity.clamp(min=1e-6), disparity)), dim=1)
    monkeypatch.setattr(prior, "_HINTS_PER_CHUNK", 16)  # several chunks in the eager form
    eager = prior.joint_bilateral_prior(hint, left, config, right, disparity)
    monkeypatch.setattr(prior, "exporting", lambda: True)
    exported = prior.joint_bilateral_prior(hint, left, config, right, disparity)
    for ours, theirs in zip(eager, exported):
        torch.testing.assert_close(theirs, ours, rtol=1e-4, atol=1e-6)


def test_the_warps_and_softmaxes_export_forms_are_their_eager_ones(monkeypatch):
    import sdgdepth_cli.model.ddc as ddc
    import sdgdepth_cli.model.numerics as numerics

    generator = torch.Generator().manual_seed(2)
    right = torch.rand(2, 3, 6, 20, generator=generator) * 255
    disparity = (torch.rand(2, 1, 6, 20, generator=generator) - 0.3) * 30  # reads past both edges too
    logits = torch.randn(2, 3, 6, 20, generator=generator) * 10
    eager = ddc.warp_right_image(right, disparity), numerics.channel_softmax(logits)
    monkeypatch.setattr(ddc, "exporting", lambda: True)
    monkeypatch.setattr(numerics, "exporting", lambda: True)
    exported = ddc.warp_right_image(right, disparity), numerics.channel_softmax(logits)
    assert float(eager[0].eq(0).float().mean()) > 0.1  # some reads fall outside the image
    torch.testing.assert_close(exported[0], eager[0], rtol=1e-4, atol=1e-2)
    torch.testing.assert_close(exported[1], eager[1], rtol=1e-5, atol=1e-6)


def test_the_export_choices_follow_the_code():
    from sdgdepth_cli.cli.export import EXPORT_FORMATS
    from sdgdepth_cli.methods.exported import ENGINE_FORMATS, FORMATS

    assert EXPORT_FORMATS == FORMATS and set(ENGINE_FORMATS.values()) == set(FORMATS)


def test_a_convolution_without_bias_gets_a_zero_one_when_exported(exporting):
    conv = layers.Conv3d(4, 3, 3, 1, 1, bias=False).eval()
    x = torch.rand(1, 4, 5, 6, 7)
    torch.testing.assert_close(conv(x), torch.nn.functional.conv3d(x, conv.weight, None, 1, 1))


@pytest.mark.slow
def test_a_torchscript_file_gives_pytorchs_maps(tmp_path):
    model = load_model(None, preset="guided", device="cpu", inference_only=True)
    record = export(model, SIZE, "torchscript", tmp_path / "guided.pt")
    assert record["preset"] == "guided" and record["size"] == list(SIZE) and "depth" in record["outputs"]
    exported = ExportedModel(tmp_path / "guided.pt")
    assert exported.preset == "guided" and exported.config == model.config and exported.engine == "torchscript"
    inputs = example_inputs(SIZE, seed=3)
    ours, theirs = model.predict(*inputs), exported.predict(*inputs)
    assert set(theirs) == set(ours)
    for name in ours:
        torch.testing.assert_close(theirs[name], ours[name], rtol=1e-4, atol=1e-3)
    with pytest.raises(ValueError, match=r"exported for 64x128 frames, not 64x256 \(export again with --size\)"):
        exported.predict(*example_inputs((64, 256)))
    with pytest.raises(ValueError, match="runs in fp32, not bf16"):
        exported.predict(*inputs, precision="bf16")


@pytest.mark.slow
def test_export_then_infer_engine_writes_pytorchs_files(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [SIZE, SIZE])
    done = run_cli("export", "--format", "torchscript", "--size", "64x128", "--out", tmp_path / "g.pt",
                   "--check", manifest, "--json")
    assert done.exit_code == 0, done.output
    report = json.loads(done.stdout)
    assert report["frames_checked"] == 2 and report["share_within"] >= 0.999 and report["largest_m"] < 0.01
    common = ["--format", "exr", "--save", "disparity", "--json"]
    assert run_cli("infer", manifest, "--out", tmp_path / "torch", *common).exit_code == 0
    engine = run_cli("infer", manifest, "--out", tmp_path / "ts", *common, "--engine", "torchscript",
                     "--weights", tmp_path / "g.pt", "--threads", "1")
    assert engine.exit_code == 0, engine.output
    summary = json.loads(engine.stdout)
    assert summary["engine"] == "torchscript" and summary["threads"] == 1
    for entry in read_manifest(manifest):
        for folder, kind in (("", "depth"), ("disparity/", "disparity")):
            ours = read_map(tmp_path / "torch" / f"{folder}{entry.id}.exr", kind)
            theirs = read_map(tmp_path / "ts" / f"{folder}{entry.id}.exr", kind)
            assert np.mean(np.abs(ours - theirs) <= 1e-3) >= 0.999


def test_what_an_engine_cannot_run_is_refused_in_one_line(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [SIZE])
    wrong = tmp_path / "model.pt"
    wrong.write_bytes(b"not a model")
    for options, message in (
            (["--engine", "onnxruntime", "--weights", wrong], "--engine onnxruntime runs a .onnx file from `sdgdepth export --format onnx`"),
            (["--engine", "torchscript", "--weights", wrong, "--precision", "bf16"], "runs on the CPU in fp32"),
            (["--engine", "torchscript", "--weights", wrong, "--preset", "lite"], "records its preset")):
        done = run_cli("infer", manifest, "--out", tmp_path / "out", *options)
        assert done.exit_code == 1 and message in done.stderr and done.stderr.count("\n") == 1
    done = run_cli("export", "--format", "onnx", "--out", tmp_path / "x.pt")
    assert done.exit_code == 2 and "onnx files end in .onnx, not .pt" in done.stderr


def test_frames_of_another_size_are_named(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [(64, 192)])
    done = run_cli("export", "--format", "torchscript", "--size", "64x128", "--out", tmp_path / "g.pt", "--check", manifest)
    assert done.exit_code == 1 and "frame drive/0000 is 64x192, the export 64x128 (--size)" in done.stderr
    assert not (tmp_path / "g.pt").exists()


@pytest.mark.slow
def test_an_export_that_differs_from_pytorch_is_not_kept(tmp_path, monkeypatch):
    import sdgdepth_cli.convert.export as module

    (tmp_path / "g.pt").write_bytes(b"an earlier export")
    monkeypatch.setattr(module, "largest_difference", lambda *args: (0.5, 0.9))
    done = run_cli("export", "--format", "torchscript", "--size", "64x128", "--out", tmp_path / "g.pt")
    assert done.exit_code == 1 and "not written: the export differs from PyTorch" in done.stderr
    assert (tmp_path / "g.pt").read_bytes() == b"an earlier export"  # the file there is kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.pt"]  # and nothing staged is left


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["guided", "official"])
def test_an_onnx_file_gives_pytorchs_depth(preset, tmp_path):
    from benchmarks.common.reference import authors_state_dict

    weights = None if preset == "guided" else authors_state_dict()  # the fixture's stand-in weights: fixed
    model = load_model(weights, preset=preset, device="cpu", inference_only=True)
    record = export(model, SIZE, "onnx", tmp_path / "m.onnx")
    exported = ExportedModel(tmp_path / "m.onnx")
    assert record["batch"] is None and exported.batch is None  # any batch
    # onnxruntime runs a ScatterND's additions on several threads at once and loses some where two
    # of them meet (a prior 1.6 px off, one run in six): the file must add with ScatterElements
    import onnx

    reductions = {(node.op_type, attribute.s.decode()) for node in onnx.load(tmp_path / "m.onnx").graph.node
                  for attribute in node.attribute if attribute.name == "reduction"}
    assert ("ScatterND", "add") not in reductions and (preset != "guided" or ("ScatterElements", "add") in reductions)
    for batch in (1, 3):
        inputs = example_inputs(SIZE, seed=4, batch=batch)
        ours, theirs = model.predict(*inputs)["depth"], exported.predict(*inputs)["depth"]
        assert theirs.shape == (batch, *SIZE)
        assert float(((ours - theirs).abs() <= 1e-3).float().mean()) >= 0.999
    if preset != "guided":
        return  # no prior
    # The prior's scatter takes any number of hints: 30 % of the pixels, and none in a frame. (Its map
    # is compared: on these random views the depth sits on knife edges that onnxruntime's parallel
    # sums, a few 1e-6 px apart from run to run, may tip either way.)
    left, right, hints, fb = example_inputs(SIZE, seed=4, batch=2)
    dense = torch.where(torch.rand(hints.shape, generator=torch.Generator().manual_seed(5)) < 0.3, 4.0, 0.0)
    inputs = (left, right, torch.cat((dense[:1], torch.zeros_like(dense[:1]))), fb)
    ours, theirs = model.predict(*inputs), exported.predict(*inputs)
    assert float(ours["prior"][1].abs().max()) == 0 and float(ours["prior"][0].min()) > 0
    torch.testing.assert_close(theirs["prior"], ours["prior"], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name, content", [("model.pt", b"not a model"), ("model.onnx", b"not a model"),
                                           ("random.pt", bytes(range(256)) * 20), ("checkpoint.pt", None)])
def test_a_file_that_is_not_an_export_is_named(name, content, tmp_path):
    from sdgdepth_cli.model import bundled_weights

    manifest = write_ramp_frames(tmp_path / "data", [SIZE])
    (tmp_path / name).write_bytes(content if content is not None else bundled_weights("guided").read_bytes())
    engine = "torchscript" if name.endswith(".pt") else "onnxruntime"
    done = run_cli("infer", manifest, "--out", tmp_path / "out", "--engine", engine, "--weights", tmp_path / name)
    assert done.exit_code == 1 and done.stderr.count("\n") == 1
    assert f"{name}: not a file of `sdgdepth export`" in done.stderr
    assert done.stderr.rstrip().endswith(".)")  # the library's reason ends with a whole sentence


@pytest.mark.slow
def test_compare_engines_reports_each_files_agreement_with_pytorch(tmp_path):
    from benchmarks import eval_engines
    from benchmarks.common.harness import BenchmarkError

    manifest = write_ramp_frames(tmp_path / "data", [SIZE, SIZE])
    export(load_model(None, preset="guided", device="cpu", inference_only=True), SIZE, "torchscript", tmp_path / "g.pt")
    results = eval_engines.compare(manifest, [tmp_path / "g.pt"], None, 2, tmp_path / "work")
    assert results["g.pt"]["engine"] == "torchscript" and results["g.pt"]["pixels"] == 2 * SIZE[0] * SIZE[1]
    assert results["g.pt"]["share_within_1_mm"] >= 0.999 and results["g.pt"]["largest_mm"] < 10
    assert "| g.pt | torchscript |" in eval_engines.markdown_table(results)
    (tmp_path / "g.bin").write_bytes(b"")
    with pytest.raises(BenchmarkError, match=r"g.bin: not an export"):
        eval_engines.compare(manifest, [tmp_path / "g.bin"], None, 1, tmp_path / "work")


def test_export_and_infer_state_one_rule_for_a_checkpoint_without_a_preset(monkeypatch, tmp_path):
    import sdgdepth_cli.model as model_face

    seen = []
    monkeypatch.setattr(model_face, "load_model", lambda weights, preset, **_: seen.append(preset) or 1 / 0)
    weights = tmp_path / "bare.pt"
    weights.write_bytes(b"")
    run_cli("export", "--format", "torchscript", "--weights", weights, "--out", tmp_path / "x.pt")
    assert seen == [None]  # the preset is left to load_model's rule, as infer leaves it
    rule = "default: the one recorded in the checkpoint, else 'official' ('guided' without --weights)"
    for command in ("export", "infer"):
        assert rule in " ".join(run_cli(command, "--help").output.split())


def test_an_interrupted_export_writes_nothing_and_says_so(tmp_path, monkeypatch):
    import sdgdepth_cli.convert.export as module

    def interrupted(model, size, fmt, path, observer):
        path.write_bytes(b"half a graph")
        raise KeyboardInterrupt

    (tmp_path / "g.pt").write_bytes(b"an earlier export")
    monkeypatch.setattr(module, "_write", interrupted)
    done = run_cli("export", "--format", "torchscript", "--size", "64x128", "--out", tmp_path / "g.pt")
    assert done.exit_code == 130
    assert done.stderr == ("interrupted: nothing was written (a file already there is kept); "
                           "rerun the same command to export again\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.pt"] and (tmp_path / "g.pt").read_bytes() == b"an earlier export"


class _Recorder:
    """An observer that keeps what it is told."""

    def __init__(self) -> None:
        self.events: list[tuple[str, object]] = []

    def stage(self, name: str, total: int | None = None, done: int = 0) -> None:
        self.events.append(("stage", name, total))

    def advance(self, items: int = 1, **status: str) -> None:
        self.events.append(("advance", items))

    def say(self, line: str) -> None:
        self.events.append(("say", line))


@pytest.mark.slow
def test_an_export_reports_each_stage_and_each_frame_checked(tmp_path):
    from sdgdepth_cli.convert.export import export_checked

    recorder = _Recorder()
    frames = [example_inputs(SIZE, seed=7)]
    report = export_checked(None, "guided", SIZE, "torchscript", tmp_path / "g.pt", frames, recorder)
    assert report.frames_checked == 1
    assert recorder.events == [("stage", "tracing", None), ("stage", "checking against PyTorch", 2),
                               ("advance", 1), ("advance", 1)]


def test_onnxruntime_computes_with_infers_threads_and_the_summary_says_so(tmp_path):
    import onnx
    import onnx.helper as helper

    import sdgdepth_cli.cli.infer as infer_command
    from sdgdepth_cli.inference.summary import RunSummary
    from sdgdepth_cli.methods.exported import METADATA_KEY
    from sdgdepth_cli.model.config import config_to_dict

    model = load_model(None, preset="guided", device="cpu", inference_only=True)
    graph = helper.make_graph([helper.make_node("Identity", ["left"], ["depth"])], "stand-in",
                              [helper.make_tensor_value_info("left", onnx.TensorProto.FLOAT, None)],
                              [helper.make_tensor_value_info("depth", onnx.TensorProto.FLOAT, None)])
    stand_in = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    record = {"format": "onnx", "preset": "guided", "config": config_to_dict(model.config), "size": list(SIZE),
              "outputs": ["depth"], "batch": None}
    helper.set_model_props(stand_in, {METADATA_KEY: json.dumps(record)})
    onnx.save(stand_in, tmp_path / "m.onnx")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)  # what --threads 1 sets
        exported = ExportedModel(tmp_path / "m.onnx")
    finally:
        torch.set_num_threads(before)
    assert exported.threads == 1 and exported.runtime == "onnxruntime"
    assert exported.session.get_session_options().intra_op_num_threads == 1
    line = infer_command._format_summary(RunSummary(threads=1, engine="onnxruntime", preset="guided"))
    assert "device cpu (onnxruntime, 1 CPU thread), preset guided" in line


@pytest.mark.slow
def test_the_guides_onnxruntime_only_script_gives_infers_depth(tmp_path):
    """The guide's script, run as written with no sdgdepth import, on a prepared frame and an export of it."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    guide = (Path(__file__).resolve().parents[2] / "docs" / "guide" / "export.md").read_text(encoding="utf-8")
    script = re.search(r"<!-- onnxruntime-only -->\n```python\n(.*?)```", guide.replace("\n  ", "\n"), re.DOTALL)[1]
    assert "sdgdepth" not in script and len(script.strip().splitlines()) <= 12
    manifest = write_ramp_frames(tmp_path / "prepared", [SIZE])
    export(load_model(None, preset="guided", device="cpu", inference_only=True), SIZE, "onnx", tmp_path / "guided.onnx")
    done = subprocess.run([sys.executable, "-I", "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    inferred = run_cli("infer", manifest, "--out", tmp_path / "infer", "--format", "exr", "--engine", "onnxruntime",
                       "--weights", tmp_path / "guided.onnx")
    assert inferred.exit_code == 0, inferred.output
    ours = read_map(tmp_path / "infer" / f"{read_manifest(manifest)[0].id}.exr", "depth")
    theirs = np.load(tmp_path / "depth.npy")
    assert theirs.shape == ours.shape and np.mean(np.abs(theirs - ours) <= 1e-3) >= 0.999
