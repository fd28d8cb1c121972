"""The memory model of one batch: its arithmetic, and its estimates against measured peaks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sdgdepth_cli.inference.memory import (
    MEMORY_MODELS,
    available_mib,
    current_rss_mib,
    estimate_peak_mib,
    largest_fitting_scale,
    padded_megapixels,
)
from sdgdepth_cli.inference.scaling import scaled_size

ROOT = Path(__file__).resolve().parents[2]


class TestEstimate:
    def test_every_preset_has_a_model_and_pads_by_its_own_multiple(self, monkeypatch):
        from dataclasses import replace

        from sdgdepth_cli.inference import memory
        from sdgdepth_cli.model.config import PRESETS

        assert set(MEMORY_MODELS) == set(PRESETS)
        before = estimate_peak_mib("guided", 300, 300)
        monkeypatch.setattr(memory, "PRESETS", {**PRESETS, "guided": replace(PRESETS["guided"], size_multiple=256)})
        assert estimate_peak_mib("guided", 300, 300) > before  # 512 x 512 padded, not 384 x 384

    def test_it_grows_with_the_padded_size_and_the_batch(self):
        model = MEMORY_MODELS["guided"]
        assert padded_megapixels(129, 257, 128) == 256 * 384 / 1e6
        assert estimate_peak_mib("guided", 375, 1242) == pytest.approx(model.base_mib + model.per_megapixel_mib * 0.49152)
        assert estimate_peak_mib("guided", 370, 1200) == estimate_peak_mib("guided", 375, 1242)  # same padding
        two = estimate_peak_mib("guided", 375, 1242, batch_size=2) - model.base_mib
        assert two == pytest.approx(2 * (estimate_peak_mib("guided", 375, 1242) - model.base_mib))

    def test_a_preset_without_a_measured_model_has_no_estimate(self):
        assert estimate_peak_mib("stand-in", 100, 100) is None and estimate_peak_mib(None, 100, 100) is None
        assert largest_fitting_scale("stand-in", 100, 100, 1, limit_mib=1.0) == 1.0

    def test_the_largest_fitting_scale_fits_and_the_next_step_does_not(self):
        limit = estimate_peak_mib("official", 600, 960) + 1
        scale = largest_fitting_scale("official", 1200, 1920, 1, limit)
        assert estimate_peak_mib("official", *scaled_size(1200, 1920, scale)) <= limit
        assert estimate_peak_mib("official", *scaled_size(1200, 1920, scale + 0.01)) > limit
        assert largest_fitting_scale("official", 1200, 1920, 1, limit_mib=10.0) is None

    def test_the_memory_there_is_counts_this_process(self):
        assert 0 < current_rss_mib() < available_mib()


@pytest.mark.slow
@pytest.mark.parametrize("preset, size", [("guided", "384x640"), ("official", "256x512")])
def test_the_estimate_is_within_20_percent_of_the_measured_peak(preset: str, size: str) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_scaling", "--measure-one", preset, size],
                          capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    measured = json.loads(done.stdout.strip().splitlines()[-1])["peak_rss_mib"]
    height, width = (int(v) for v in size.split("x"))
    assert estimate_peak_mib(preset, height, width) == pytest.approx(measured, rel=0.2)


@pytest.mark.slow
def test_the_peak_is_this_process_own_not_the_one_that_started_it():
    ballast = bytearray(800 * 2**20)
    for page in range(0, len(ballast), 4096):  # touch every page: resident in this process
        ballast[page] = 1
    code = "from sdgdepth_cli.inference.memory import peak_rss_mib; print(peak_rss_mib())"
    child = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    assert child < 600 and len(ballast) == 800 * 2**20
