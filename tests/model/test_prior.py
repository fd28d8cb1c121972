"""The joint bilateral prior: colour conversion, edge-aware interpolation, hole filling, scales."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from sdgdepth_cli.model.config import PriorConfig
from sdgdepth_cli.model.prior import dense_prior, joint_bilateral_prior, push_pull_fill, rgb_to_lab


def _image(rgb: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(rgb.astype(np.float32)).permute(2, 0, 1)[None]


class TestRgbToLab:
    def test_matches_opencv_on_random_colours(self) -> None:
        rgb = np.random.default_rng(0).integers(0, 256, (16, 16, 3), dtype=np.uint8)
        ours = rgb_to_lab(_image(rgb))[0].permute(1, 2, 0).numpy()
        reference = cv2.cvtColor(rgb.astype(np.float32) / 255, cv2.COLOR_RGB2LAB)
        np.testing.assert_allclose(ours, reference, atol=0.5)

    def test_black_and_white(self) -> None:
        lab = rgb_to_lab(torch.tensor([0.0, 255.0]).view(1, 1, 1, 2).expand(1, 3, 1, 2))
        np.testing.assert_allclose(lab[0, :, 0, 0].numpy(), [0, 0, 0], atol=1e-4)
        np.testing.assert_allclose(lab[0, :, 0, 1].numpy(), [100, 0, 0], atol=1e-3)


class TestJointBilateralPrior:
    def test_one_hint_fills_the_whole_image(self) -> None:
        hint = torch.zeros(1, 1, 40, 50)
        hint[0, 0, 10, 10] = 7.5
        prior, support = joint_bilateral_prior(hint, torch.full((1, 3, 40, 50), 90.0))
        assert torch.allclose(prior, torch.full_like(prior, 7.5))
        assert 0 < float(support[0, 0, 10, 10]) <= 1 and float(support[0, 0, 39, 49]) == 0

    def test_hand_value_of_two_hints_of_one_colour(self) -> None:
        hint = torch.zeros(1, 1, 9, 9)
        hint[0, 0, 4, 2], hint[0, 0, 4, 6] = 10.0, 20.0
        prior, _ = joint_bilateral_prior(hint, torch.zeros(1, 3, 9, 9), PriorConfig(radius=4, spatial_sigma=2.0))
        # Pixel (4, 3) is 1 px from the first hint and 3 px from the second.
        w1, w2 = np.exp(-1 / 8), np.exp(-9 / 8)
        assert float(prior[0, 0, 4, 3]) == pytest.approx((10 * w1 + 20 * w2) / (w1 + w2), rel=1e-5)
        assert float(prior[0, 0, 4, 4]) == pytest.approx(15.0, rel=1e-5)

    def test_colour_edges_keep_their_own_hints(self) -> None:
        rgb = np.zeros((20, 40, 3), np.uint8)
        rgb[:, 20:] = 255  # black left half, white right half
        hint = torch.zeros(1, 1, 20, 40)
        hint[0, 0, ::3, 17] = 5.0  # near surface on the black side
        hint[0, 0, ::3, 22] = 50.0  # far surface on the white side
        prior, _ = joint_bilateral_prior(hint, _image(rgb))
        assert torch.allclose(prior[..., 12:20], torch.tensor(5.0), atol=1e-3)
        assert torch.allclose(prior[..., 20:28], torch.tensor(50.0), atol=1e-3)

    def test_batch_frames_are_independent(self) -> None:
        hint = torch.zeros(2, 1, 16, 16)
        hint[0, 0, 3, 3], hint[1, 0, 12, 12] = 2.0, 9.0
        prior, _ = joint_bilateral_prior(hint, torch.zeros(2, 3, 16, 16))
        assert torch.allclose(prior[0], torch.tensor(2.0)) and torch.allclose(prior[1], torch.tensor(9.0))

    def test_the_window_is_a_disc(self) -> None:
        hint = torch.zeros(1, 1, 11, 11)
        hint[0, 0, 5, 5] = 4.0
        _, support = joint_bilateral_prior(hint, torch.zeros(1, 3, 11, 11), PriorConfig(radius=4, spatial_sigma=2.0))
        assert float(support[0, 0, 5, 1]) > 0 and float(support[0, 0, 1, 5]) > 0  # 4 px along an axis
        assert float(support[0, 0, 2, 2]) == 0  # the square's corner, 4.2 px away

    def test_no_hint_gives_zeros(self) -> None:
        prior, support = joint_bilateral_prior(torch.zeros(1, 1, 8, 8), torch.zeros(1, 3, 8, 8))
        assert not prior.any() and not support.any()

    def test_rejects_mismatched_shapes(self) -> None:
        with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
            joint_bilateral_prior(torch.zeros(1, 1, 8, 8), torch.zeros(1, 3, 8, 9))


def test_push_pull_fills_holes_from_coarser_levels() -> None:
    values = torch.zeros(1, 1, 8, 8)
    weights = torch.zeros(1, 1, 8, 8)
    values[..., :4, :4], weights[..., :4, :4] = 3.0, 1.0
    filled = push_pull_fill(values, weights)
    assert torch.allclose(filled, torch.tensor(3.0))


def test_dense_prior_at_half_resolution_keeps_the_nearest_surface() -> None:
    hint = torch.zeros(1, 1, 16, 16)
    hint[0, 0, 4, 4], hint[0, 0, 4, 5] = 40.0, 10.0  # one 2x2 block: near (40 px) and far (10 px)
    priors, support = dense_prior(hint, torch.zeros(1, 3, 16, 16), torch.tensor([400.0]),
                                  PriorConfig(scale=2, radius=3, spatial_sigma=1.0))
    assert priors.shape == (1, 2, 16, 16) and support.shape == hint.shape
    assert torch.allclose(priors, torch.tensor(40.0))  # disparity of the near point, in full-resolution px


def test_dense_priors_average_disparities_and_depths() -> None:
    hint = torch.zeros(1, 1, 9, 9)
    hint[0, 0, 4, 2], hint[0, 0, 4, 6] = 40.0, 10.0  # 10 m and 40 m at focal x baseline 400
    priors, _ = dense_prior(hint, torch.zeros(1, 3, 9, 9), torch.tensor([400.0]), PriorConfig(radius=4, spatial_sigma=2.0))
    assert float(priors[0, 0, 4, 4]) == pytest.approx(25.0, rel=1e-5)  # midway: 25 px (16 m)
    assert float(priors[0, 1, 4, 4]) == pytest.approx(400.0 / 25.0, rel=1e-5)  # midway: 25 m (16 px)


def test_several_values_share_the_weights() -> None:
    hint = torch.zeros(1, 2, 12, 12)
    hint[0, 0, 3, 3], hint[0, 0, 8, 8] = 1.0, 3.0
    hint[0, 1] = hint[0, 0] * 10
    prior, _ = joint_bilateral_prior(hint, torch.rand(1, 3, 12, 12) * 255)
    assert torch.allclose(prior[:, 1], prior[:, 0] * 10, rtol=1e-5)


def test_the_rows_added_by_several_threads_equal_one_threads():
    torch.manual_seed(3)
    hint = torch.zeros(2, 2, 40, 64)
    hint[:, :, ::3, ::2] = torch.rand(2, 2, 14, 32) * 40 + 1
    image = torch.rand(2, 3, 40, 64) * 255
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = joint_bilateral_prior(hint, image)
        torch.set_num_threads(2)
        two = joint_bilateral_prior(hint, image)
    finally:
        torch.set_num_threads(before)
    assert torch.equal(one[0], two[0]) and torch.equal(one[1], two[1])


class TestStereoCheck:
    """``PriorConfig.photometric_scale``: a hint counts where its disparity explains the right image."""

    SHIFT = 4  # the right view is the left one moved by 4 px: every true disparity is 4 (2 at half size)

    def _views(self) -> tuple[torch.Tensor, torch.Tensor]:
        texture = torch.from_numpy(np.random.default_rng(4).uniform(0, 255, (1, 3, 24, 64)).astype(np.float32))
        right = torch.roll(texture, -self.SHIFT, dims=-1)  # right(x) = left(x + 4), so left(p) = right(p - 4)
        return texture, right

    def _hints(self) -> torch.Tensor:
        """Hints on a grid, every other one with the true disparity 4 px, the others 12 px."""
        hint = torch.zeros(1, 1, 24, 64)
        hint[0, 0, 2::4, 16:56:2] = 4.0
        hint[0, 0, 2::4, 17:56:2] = 12.0
        return hint

    def test_hints_that_explain_the_right_image_win(self) -> None:
        left, right = self._views()
        hint = self._hints()
        colour_blind = PriorConfig(radius=4, spatial_sigma=2.0, colour_sigma=1e4)  # weights from space alone
        checked = PriorConfig(radius=4, spatial_sigma=2.0, colour_sigma=1e4, photometric_scale=5.0)
        plain, _ = joint_bilateral_prior(hint, left, colour_blind)
        stereo, support = joint_bilateral_prior(hint, left, checked, right, hint)
        inside = (slice(None), slice(None), slice(4, 20), slice(20, 50))
        assert float((plain[inside] - 8.0).abs().median()) < 0.5  # both kinds averaged
        assert float((stereo[inside] - 4.0).abs().median()) < 0.1  # the true disparity
        assert float(support[inside].max()) < 1.0

    def test_dense_prior_checks_at_its_own_scale(self) -> None:
        left, right = self._views()
        config = PriorConfig(scale=2, radius=4, spatial_sigma=1.0, colour_sigma=1e4, photometric_scale=5.0)
        hint = torch.zeros(1, 1, 24, 64)  # one hint per 2x2 block, the kinds alternating block by block
        hint[0, 0, 2::4, 16:56:4], hint[0, 0, 2::4, 18:56:4] = 4.0, 12.0
        priors, _ = dense_prior(hint, left, torch.tensor([100.0]), config, right)
        assert float((priors[0, 0, 6:18, 24:48] - 4.0).abs().median()) < 0.25

    def test_it_needs_the_right_image(self) -> None:
        with pytest.raises(ValueError, match="right image"):
            joint_bilateral_prior(self._hints(), self._views()[0], PriorConfig(photometric_scale=5.0))

    def test_a_scale_must_be_positive(self) -> None:
        with pytest.raises(ValueError, match="photometric_scale"):
            PriorConfig(photometric_scale=0.0)


def _reference_prior(hint: torch.Tensor, image: torch.Tensor, config: PriorConfig, right: torch.Tensor,
                     hint_disparity: torch.Tensor) -> torch.Tensor:
    """The prior by its definition, pixel by pixel: every pixel gathers the hints of its window, the
    right image read at ``x_p - d_q`` with its edge pixels repeated (numpy, no shared code)."""
    lab = rgb_to_lab(image)[0].numpy().astype(np.float64)
    right_lab = rgb_to_lab(right)[0].numpy().astype(np.float64)
    values, disparity = hint[0].numpy(), hint_disparity[0, 0].numpy()
    _, h, w = values.shape
    r, out = config.radius, np.zeros(values.shape)
    for y in range(h):
        for x in range(w):
            numerator, denominator = np.zeros(values.shape[0]), 0.0
            for qy in range(max(0, y - r), min(h, y + r + 1)):
                for qx in range(max(0, x - r), min(w, x + r + 1)):
                    if values[0, qy, qx] <= 0 or (qy - y) ** 2 + (qx - x) ** 2 > r * r:
                        continue
                    log_weight = -((qy - y) ** 2 + (qx - x) ** 2) / (2 * config.spatial_sigma**2)
                    log_weight -= ((lab[:, y, x] - lab[:, qy, qx]) ** 2).sum() / (2 * config.colour_sigma**2)
                    reading = x - disparity[qy, qx]
                    whole = np.floor(reading)
                    at = lambda col: right_lab[:, y, int(np.clip(col, 0, w - 1))]  # noqa: E731
                    warped = at(whole) + (reading - whole) * (at(whole + 1) - at(whole))
                    log_weight -= np.abs(warped - lab[:, y, x]).sum() / config.photometric_scale
                    numerator += np.exp(log_weight) * values[:, qy, qx]
                    denominator += np.exp(log_weight)
            out[:, y, x] = numerator / denominator if denominator > 1e-20 else 0.0
    return torch.from_numpy(out).float()[None]


@pytest.mark.parametrize("export_form", [False, True])
def test_the_stereo_checked_prior_is_its_definition(export_form, monkeypatch):
    """Both forms (eager: chunks of hints, a row per thread; export: every hint in one scatter of
    whole rows), with hint disparities up to twice the frame's width."""
    import sdgdepth_cli.model.prior as prior

    generator = torch.Generator().manual_seed(5)
    left, right = torch.rand(1, 3, 12, 20, generator=generator) * 255, torch.rand(1, 3, 12, 20, generator=generator) * 255
    disparity = torch.rand(1, 1, 12, 20, generator=generator) * 40 + 0.5
    disparity = torch.where(torch.rand(1, 1, 12, 20, generator=generator) < 0.3, disparity, torch.zeros_like(disparity))
    hint = torch.cat((disparity, torch.where(disparity > 0, 100 / disparity.clamp(min=1e-6), disparity)), dim=1)
    config = PriorConfig(radius=3, spatial_sigma=2.0, colour_sigma=30.0, photometric_scale=40.0)
    monkeypatch.setattr(prior, "_HINTS_PER_CHUNK", 7)  # several chunks in the eager form
    monkeypatch.setattr(prior, "exporting", lambda: export_form)
    ours, _ = joint_bilateral_prior(hint, left, config, right, disparity)
    reference = _reference_prior(hint, left, config, right, disparity)
    reached = reference[:, :1] > 0
    assert int(reached.sum()) > 200 and float(disparity.max()) > 2 * 20
    torch.testing.assert_close(ours[reached.expand_as(ours)], reference[reached.expand_as(reference)], rtol=1e-4, atol=1e-4)
