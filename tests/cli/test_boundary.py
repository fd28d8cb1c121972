"""The one CLI boundary: every bad input is one line and a documented exit status, in every command."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sdgdepth_cli.cli.exit_codes import EXIT_STATUS_HELP, ExitCode, exit_status_help
from sdgdepth_cli.cli.options import METHOD_CHOICES
from sdgdepth_cli.io.manifest import read_manifest, write_manifest
from sdgdepth_cli.io.maps import write_map
from tests.fixtures.cli import CHILD_ENV, module_command, run_cli, run_module
from tests.fixtures.frames import write_ramp_frames


def _one_line_error(result, *fragments):
    assert "Traceback" not in result.output, result.output
    lines = [line for line in result.output.strip().splitlines() if line.startswith("Error: ")]
    assert len(lines) == 1, result.output
    for fragment in fragments:
        assert fragment in lines[0], result.output


def _commands_reading(manifest: Path, tmp_path: Path):
    """Each command that reads a manifest, given ``manifest``."""
    (tmp_path / "pred").mkdir(exist_ok=True)
    write_map(tmp_path / "d.png", np.ones((4, 4), np.float32), "disparity")
    return {
        "infer": ["infer", manifest, "--out", tmp_path / "o1"],
        "score": ["score", tmp_path / "pred", "--manifest", manifest],
        "convert": ["convert", "disparity-to-depth", tmp_path / "d.png", tmp_path / "z.png", "--manifest", manifest],
        "train": ["train", "--data", manifest, "--out", tmp_path / "o2", "--preset", "lite"],
        "train --val": ["train", "--data", manifest, "--val", manifest, "--out", tmp_path / "o3"],
    }


@pytest.mark.parametrize("content", [b"\xff\xd8\xff\xe0 not text", os.urandom(512), b""],
                         ids=["non-utf8", "random-bytes", "empty"])
def test_a_bad_manifest_is_exit_1_and_one_line_in_every_reader(tmp_path, content):
    manifest = tmp_path / "manifest.jsonl"
    manifest.write_bytes(content)
    for name, args in _commands_reading(manifest, tmp_path).items():
        result = run_cli(*args)
        assert result.exit_code == ExitCode.FATAL, (name, result.output)
        _one_line_error(result, str(manifest))


def test_prepare_with_a_broken_manifest_in_out_is_exit_1(tmp_path):
    from tests.fixtures.datasets import write_generic

    write_generic(tmp_path / "a", kinds=("png",))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "manifest.jsonl").write_bytes(b"\x80\x81\x82")
    result = run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out")
    assert result.exit_code == 1
    _one_line_error(result, "manifest.jsonl: not a UTF-8 text manifest")


def test_a_repeated_id_is_refused_naming_both_lines(tmp_path):
    entries = read_manifest(write_ramp_frames(tmp_path / "data", [(40, 60)] * 3))
    write_manifest(tmp_path / "dup.jsonl", [entries[0], entries[1], entries[0]])
    for name, args in _commands_reading(tmp_path / "dup.jsonl", tmp_path).items():
        result = run_cli(*args)
        assert result.exit_code == 1, (name, result.output)
        _one_line_error(result, "dup.jsonl:3: frame id 'drive/0000' repeats line 1")


@pytest.mark.parametrize("huge_id", ["x" * 10_000_000, "it's \"a\" frame " * 700_000], ids=["plain", "quotes-and-spaces"])
def test_a_huge_frame_id_is_shortened_in_the_one_line_of_every_command(tmp_path, huge_id):
    from tests.fixtures.datasets import write_generic

    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    record = json.loads(manifest.read_text())
    manifest.write_text(json.dumps({**record, "id": huge_id}) + "\n")
    write_generic(tmp_path / "rig", kinds=("png",))
    (tmp_path / "prepared").mkdir()
    (tmp_path / "prepared" / "manifest.jsonl").write_text(manifest.read_text())
    commands = {**_commands_reading(manifest, tmp_path), "prepare": ["prepare", tmp_path / "rig", "--out", tmp_path / "prepared"]}
    for name, args in commands.items():
        result = run_cli(*args)
        assert result.exit_code == 1, (name, result.output[:300])
        _one_line_error(result, "frame id", "characters)")
        assert len(result.output) < 400, (name, result.output[:300])
        if huge_id[0] == "x":
            assert f"'{'x' * 80}...' (10000000 characters)" in result.output, name


def test_a_frame_id_may_not_name_an_input_of_the_run(tmp_path, authors_weights):
    root = tmp_path / "data"
    [entry] = read_manifest(write_ramp_frames(root, [(40, 60)], prefix=""))
    clash = dataclasses.replace(entry, id=f"frames/left/{entry.id}")
    write_manifest(root / "manifest.jsonl", [entry, clash])
    result = run_cli("infer", root / "manifest.jsonl", "--out", root, "--weights", authors_weights)
    assert result.exit_code == 1
    _one_line_error(result, f"output of frame 'frames/left/{entry.id}' would overwrite an input of frame '{entry.id}'")
    assert entry.left.read_bytes()[:4] == b"\x89PNG"


def test_the_same_mistake_gets_the_same_code_everywhere(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    infer = run_cli("infer", manifest, "--out", tmp_path / "o", "--device", "tpu")
    train = run_cli("train", "--data", manifest, "--out", tmp_path / "t", "--device", "tpu")
    assert infer.exit_code == train.exit_code == ExitCode.USAGE
    for command in (["infer", manifest, "--out", tmp_path / "o"], ["train", "--data", manifest, "--out", tmp_path / "t"],
                    ["convert", "checkpoint", manifest, tmp_path / "c.pt"]):
        assert run_cli(*command, "--preset", "huge").exit_code == ExitCode.USAGE


def test_every_help_documents_its_own_exit_statuses():
    some_failed, gate = exit_status_help(ExitCode.SOME_FAILED), exit_status_help(ExitCode.GATE)
    footers = {(): EXIT_STATUS_HELP, ("prepare",): some_failed, ("infer",): some_failed, ("score",): gate,
               ("synth",): exit_status_help(), ("train",): exit_status_help(), ("adapt",): exit_status_help(),
               ("export",): exit_status_help(), ("convert",): some_failed, ("convert", "format"): some_failed, ("convert", "checkpoint"): some_failed,
               ("convert", "disparity-to-depth"): some_failed}
    for command, footer in footers.items():
        text = " ".join(run_cli(*command, "--help").output.split())
        assert text.endswith(" ".join(footer.split())), command
    assert "--fail-if" not in exit_status_help(ExitCode.SOME_FAILED) and "3 some frames" not in exit_status_help()
    assert all(f"{int(code)} " in EXIT_STATUS_HELP for code in ExitCode)


def test_shared_choices_follow_the_code():
    from sdgdepth_cli.cli.train import train
    from sdgdepth_cli.methods.classical import METHODS
    from sdgdepth_cli.model.config import PAPER_PRESET

    assert METHOD_CHOICES == ("network", *METHODS)
    assert next(p for p in train.params if p.opts == ["--preset"]).default == PAPER_PRESET  # read there: --help needs no torch


def test_convert_checkpoint_into_a_folder_is_one_line(tmp_path, authors_weights):
    (tmp_path / "existing").mkdir()
    result = run_cli("convert", "checkpoint", authors_weights, tmp_path / "existing")
    assert result.exit_code == 1
    _one_line_error(result, f"{tmp_path / 'existing'}: is a folder, not a file name")


def test_an_unexpected_error_is_one_line_and_debug_shows_it(tmp_path, monkeypatch):
    import sdgdepth_cli.evaluation.scoring

    def broken(*args, **kwargs):
        raise RuntimeError("something nobody expected")

    monkeypatch.setattr(sdgdepth_cli.evaluation.scoring, "pair_folders", broken)
    result = run_cli("score", tmp_path, tmp_path)
    assert result.exit_code == 1
    _one_line_error(result, "internal error (RuntimeError: something nobody expected); rerun with --debug")
    debug = run_cli("--debug", "score", tmp_path, tmp_path)
    assert isinstance(debug.exception, RuntimeError)


@pytest.mark.slow
def test_debug_prints_the_traceback_in_a_real_process(tmp_path):
    (tmp_path / "m.jsonl").write_bytes(b"\xff")
    plain = run_module("infer", tmp_path / "m.jsonl", "--out", tmp_path / "o")
    debug = run_module("--debug", "infer", tmp_path / "m.jsonl", "--out", tmp_path / "o")
    assert plain.returncode == 1 and plain.stderr.count("\n") == 1 and "Traceback" not in plain.stderr
    assert debug.returncode == 1 and "Traceback" in debug.stderr and "InputError" in debug.stderr


def test_library_warnings_do_not_reach_the_user(tmp_path):
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    write_map(gt / "a.png", np.ones((8, 8), np.float32))
    write_map(pred / "a.png", np.ones((8, 8), np.float32))
    data = (pred / "a.png").read_bytes()
    (pred / "a.png").write_bytes(data[: len(data) - 20])
    run = run_module("score", pred, gt)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines() == [f"Error: {pred / 'a.png'}: truncated PNG: the data end at byte "
                                               f"{len(data) - 20} before the IEND chunk"]


def test_an_unwritable_out_is_found_before_any_frame_runs(tmp_path, authors_weights):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    (tmp_path / "file").write_text("")
    result = run_cli("infer", manifest, "--out", tmp_path / "file" / "out", "--weights", authors_weights, "--json")
    assert result.exit_code == 1 and "{" not in result.output  # no run summary: no frame was run
    _one_line_error(result, f"{tmp_path / 'file' / 'out'}: cannot write here")


@pytest.mark.slow
def test_a_fifo_as_input_image_fails_its_frame_without_hanging(tmp_path, authors_weights):
    entries = read_manifest(write_ramp_frames(tmp_path / "data", [(40, 60)] * 2))
    entries[1].left.unlink()
    os.mkfifo(entries[1].left)
    run = run_module("infer", tmp_path / "data" / "manifest.jsonl", "--out", tmp_path / "out",
                     "--weights", authors_weights, "--json", timeout=120)
    assert run.returncode == ExitCode.SOME_FAILED, run.stderr
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert (summary["written"], summary["failed"]) == (1, 1)
    assert "not a regular file" in summary["failures"][0]["reason"]


@pytest.mark.slow
def test_after_kill_9_the_rerun_finishes_and_leaves_no_temporaries(tmp_path, authors_weights):
    manifest = write_ramp_frames(tmp_path / "data", [(64, 96)] * 6)
    out = tmp_path / "out"
    stale = out / "drive" / ".0003.0123abcd.tmp.exr"  # what a writer killed mid-file leaves
    code = ("import os, signal, sys; from sdgdepth_cli.io.atomic import atomic_path\n"
            "with atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_bytes(b'half'); os.kill(os.getpid(), signal.SIGKILL)\n")
    subprocess.run([sys.executable, "-c", code, str(stale.with_name("0003.exr"))], env=CHILD_ENV)
    assert len(list(out.rglob(".*.tmp*"))) == 1
    command = module_command("infer", manifest, "--out", out, "--weights", authors_weights, "--format", "exr", "--json")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=CHILD_ENV)
    deadline = time.monotonic() + 120
    while not list(out.rglob("[!.]*.exr")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.01)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)
    assert process.returncode == -9
    rerun = subprocess.run(command, capture_output=True, text=True, env=CHILD_ENV)
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout.strip().splitlines()[-1])
    assert summary["written"] + summary["skipped"] == 6 and summary["written"] >= 1
    assert not list(out.rglob(".*.tmp*"))


def test_options_several_commands_take_are_declared_once_and_mean_one_thing():
    """--out (a folder), --seed and the rest come from cli/options.py; export's --out is a file, the
    one exception. A visible --workers is a number of processes (train, adapt); infer has --io-threads."""
    from pathlib import Path

    from sdgdepth_cli.cli.main import main

    cli = Path(__file__).resolve().parents[2] / "sdgdepth_cli" / "cli"
    declared = {path.name: path.read_text(encoding="utf-8") for path in cli.glob("*.py") if path.name != "options.py"}
    assert not [name for name, text in declared.items() if 'option("--seed"' in text or 'option("seed"' in text]
    assert [name for name, text in declared.items() if 'option("--out"' in text or 'option("out"' in text] == ["export.py"]
    visible_workers = {name for name, command in main.commands.items()
                       if any("--workers" in p.opts and not getattr(p, "hidden", False) for p in command.params)}
    assert visible_workers == {"train", "adapt"}
