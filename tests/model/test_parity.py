"""Parity with the authors' published network: the fixture in reference/ pins its forward pass.

Printed with ``-s``: the largest difference per output. Eval mode must agree to 1e-3 on 99.9 % of
pixels (the rest within 0.1, disparities within one sample step). Training mode (batch statistics) is checked at 2 threads, the fixture's setting: there the
first batch norm of the hint pyramid normalises a nearly constant map, so PyTorch's CPU reduction
order (which follows the thread count) moves results by up to a few 1e-3 px in both implementations.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from benchmarks.common.reference import REFERENCE_DIR, authors_state_dict, checksums
from sdgdepth_cli.model.outputs import Head

SAMPLE_STEP_PX = 1.0  # spacing of the whole-pixel disparity samples
TRAIN_SHARE = {"disparity_2": 0.99}
"""Pixels within 4e-3 px in training mode, where not 99.9 %: the third 1/8 head follows the CPU's
kernels. On an AVX2-only CPU the authors' own code matches its fixture (made elsewhere) on
99.64 % of them (largest difference 0.0093 px), this network on 99.31 % (0.0088 px), and the two
agree with each other, run there side by side, on 99.83 %."""
EVAL_OUTPUTS = {  # our predict() key -> fixture key
    "depth": "depth",
    "disparity": "disparity_s2",
    "disparity_s3": "disparity_s3",
    "disparity_s4": "disparity_s4",
    "hint": "propagated_hint",
    "confidence": "propagated_confidence",
}


def _image(array: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(array)).permute(2, 0, 1).float()


def _compare(name: str, ours: np.ndarray, theirs: np.ndarray, tol: float, share: float, max_tol: float) -> None:
    diff = np.abs(ours.astype(np.float64) - theirs.astype(np.float64))
    within = float(np.mean(diff <= tol))
    print(f"{name:28s} max |diff| {diff.max():.3g}  within {tol:g}: {100 * within:.3f} %")
    assert within >= share, f"{name}: only {100 * within:.3f} % within {tol}"
    assert diff.max() <= max_tol, f"{name}: max difference {diff.max():.3g}"


def test_stand_in_weights_match_their_recorded_checksums():
    state = authors_state_dict()
    sums = checksums()
    assert len(state) == 1464
    assert sum(v.numel() for v in state.values()) == pytest.approx(36.6e6, rel=0.01)
    for key, (total, squares) in sums.items():
        values = state[key].double()
        assert values.sum().item() == pytest.approx(total, rel=1e-5, abs=1e-6), key
        assert values.square().sum().item() == pytest.approx(squares, rel=1e-5), key


@pytest.mark.slow
@pytest.mark.parametrize("case", [0, 1])
def test_eval_outputs_match_reference(reference_model, case):
    inputs = np.load(REFERENCE_DIR / f"case{case}_inputs.npz")
    expected = np.load(REFERENCE_DIR / f"case{case}_eval_outputs.npz")
    out = reference_model.predict(
        _image(inputs["left"])[None], _image(inputs["right"])[None],
        torch.from_numpy(inputs["hint_disparity"])[None, None], float(inputs["conversion_rate"]),
    )
    for ours, theirs in EVAL_OUTPUTS.items():
        # A cell's whole-pixel disparity samples are truncated (floor/ceil), so a last-bit change in
        # the summation order (it follows the thread count) can move a sample by one pixel on a few
        # pixels; the expected disparity there moves by less than that one-pixel step (0.127 px
        # measured at 1 thread, 0.031 px at 2). Bounded, not zero.
        max_tol = SAMPLE_STEP_PX if theirs.startswith("disparity") else 0.1
        _compare(f"case{case} {theirs}", out[ours][0].numpy(), expected[theirs], 1e-3, 0.999, max_tol)


@pytest.mark.slow
def test_training_mode_outputs_match_reference(reference_model):
    cases = [np.load(REFERENCE_DIR / f"case{i}_inputs.npz") for i in (0, 1)]
    crop = (slice(0, 128), slice(0, 256))
    left = torch.stack([_image(c["left"][crop]) for c in cases])
    right = torch.stack([_image(c["right"][crop]) for c in cases])
    hint = torch.stack([torch.from_numpy(c["hint_disparity"][crop]) for c in cases])[:, None]
    fb = torch.tensor([float(c["conversion_rate"]) for c in cases])
    expected = np.load(REFERENCE_DIR / "train_batch_outputs.npz")
    network = reference_model.network
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        network.train()
        with torch.no_grad():
            out = network(left, right, hint, fb)
    finally:
        network.eval()
        torch.set_num_threads(threads)
    heads = {h.head: h.disparity[:, 0] for h in out.heads}
    ours = {f"disparity_{i}": heads[h] for i, h in enumerate((Head.EIGHTH_AUX1, Head.EIGHTH_AUX2, Head.EIGHTH))}
    ours |= {"propagated_hint": out.hint[:, 0], "propagated_confidence": out.confidence[:, 0]}
    for name, values in ours.items():
        _compare(f"train {name}", values.numpy(), expected[name], 4e-3, TRAIN_SHARE.get(name, 0.999), 1e-2)


def test_cases_json_describes_the_fixture_arrays():
    """``cases.json`` (what the reference README cites) matches the arrays the parity tests read:
    per case its size, conversion rate and each output's min/mean/max; two different sizes, so
    parity is pinned at more than one shape."""
    cases = json.loads((REFERENCE_DIR / "cases.json").read_text())["cases"]
    assert len({(c["height"], c["width"]) for c in cases}) == len(cases) == 2
    for case in cases:
        inputs = np.load(REFERENCE_DIR / f"case{case['case']}_inputs.npz")
        outputs = np.load(REFERENCE_DIR / f"case{case['case']}_eval_outputs.npz")
        size = (case["height"], case["width"])
        assert inputs["left"].shape == inputs["right"].shape == (*size, 3)
        assert inputs["hint_disparity"].shape == size
        assert float(inputs["conversion_rate"]) == pytest.approx(case["conversion_rate"], rel=1e-6)
        assert sorted(outputs.files) == sorted(case["eval_stats"]) == sorted(EVAL_OUTPUTS.values())
        for name, (low, mean, high) in case["eval_stats"].items():
            values = outputs[name].astype(np.float64)
            assert values.shape == size, name
            assert (values.min(), values.mean(), values.max()) == pytest.approx((low, mean, high), rel=1e-5, abs=1e-6), name
