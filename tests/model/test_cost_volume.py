"""Cost volumes by hand: feature shifts, group correlation, and which cells hold what."""

from __future__ import annotations

import pytest
import torch

from sdgdepth_cli.model.cost_volume import full_range_volumes, group_correlation, sampled_volume, shift_right_features

ROW = torch.tensor([10.0, 20.0, 30.0, 40.0]).view(1, 1, 1, 4)


def test_right_features_come_from_x_minus_d_and_zero_left_of_the_image():
    disparity = torch.tensor([[[0.0, 1.0, 1.0, 5.0]]])  # (B, h, w); x - d = 0, 0, 1, -2
    assert shift_right_features(ROW, disparity).flatten().tolist() == [10.0, 10.0, 20.0, 0.0]


def test_group_correlation_is_the_mean_product_within_each_group():
    left = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, 4, 1, 1)
    right = torch.tensor([1.0, 1.0, 2.0, 2.0]).view(1, 4, 1, 1)
    assert group_correlation(left, right, 2).flatten().tolist() == [1.5, 7.0]  # (1 + 2) / 2, (6 + 8) / 2
    # fp16: a product past fp16's range (65504) is taken in fp32; the mean fits fp16 again
    big = torch.tensor([300.0, 100.0], dtype=torch.float16).view(1, 2, 1, 1)
    mean = group_correlation(big, big, 1)
    assert mean.dtype == torch.float16 and mean.item() == pytest.approx((90000 + 10000) / 2, rel=1e-3)


def test_full_range_cells_pair_x_with_x_minus_d():
    left = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, 1, 1, 4)
    context = torch.full((1, 1, 1, 4), 7.0)
    volume = full_range_volumes(left, ROW, left, ROW, context, max_disparity=3, groups=1,
                                memory_format=torch.contiguous_format)
    assert volume.shape == (1, 4, 3, 1, 4)  # correlation, left, right, context
    # correlation at disparity d, pixel x: left[x] * right[x - d]; zero where x < d
    assert volume[0, 0, :, 0].tolist() == [[10.0, 40.0, 90.0, 160.0], [0.0, 20.0, 60.0, 120.0], [0.0, 0.0, 30.0, 80.0]]
    assert volume[0, 1, 2, 0].tolist() == [0.0, 0.0, 3.0, 4.0]
    assert volume[0, 2, 1, 0].tolist() == [0.0, 10.0, 20.0, 30.0]
    assert bool((volume[0, 3] == 7.0).all())


def test_sampled_cells_pair_x_with_x_minus_its_own_samples():
    left = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, 1, 1, 4)
    samples = torch.tensor([[0.0, 1.0, 1.0, 3.0], [1.0, 1.0, 3.0, 2.0]]).view(1, 2, 1, 4)  # x - d: 0 0 1 0, -1 0 -1 1
    volume = sampled_volume(left, ROW, left, ROW, torch.full((1, 1, 1, 4), 7.0), samples, groups=1,
                            memory_format=torch.contiguous_format)
    assert volume.shape == (1, 5, 2, 1, 4)  # correlation, left, right, the sample, context
    assert volume[0, 0, :, 0].tolist() == [[10.0, 20.0, 60.0, 40.0], [0.0, 20.0, 0.0, 80.0]]
    assert volume[0, 1, 1, 0].tolist() == [1.0, 2.0, 3.0, 4.0]  # left features are not masked
    assert volume[0, 2, 0, 0].tolist() == [10.0, 10.0, 20.0, 10.0]
    assert torch.equal(volume[0, 3, :, 0], samples[0, :, 0])
    assert bool((volume[0, 4] == 7.0).all())


@pytest.mark.parametrize("layout", [torch.contiguous_format, torch.channels_last_3d])
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_inference_sampled_volume_is_bitwise_the_differentiable_one(layout, dtype):
    # the buffered no-grad writer (in-place products, mask on the group means) against the
    # autograd path, with samples that fall left of the image
    torch.manual_seed(3)
    b, c, c_cat, h, w, groups = 2, 8, 3, 5, 12, 4
    maps = [torch.randn(b, n, h, w, dtype=dtype) for n in (c, c, c_cat, c_cat, 2)]
    samples = torch.randint(0, w + 3, (b, 3, h, w)).to(dtype)
    with torch.no_grad():
        fast = sampled_volume(*maps, samples, groups, memory_format=layout)
    with torch.enable_grad():
        reference = sampled_volume(*maps, samples, groups, memory_format=layout)
    assert torch.equal(fast, reference)
    assert bool((fast[:, :groups][(samples > torch.arange(w)).unsqueeze(1).expand(b, groups, 3, h, w)] == 0).all())


def test_the_export_forms_stack_the_volumes_the_eager_forms_write(monkeypatch):
    import sdgdepth_cli.model.cost_volume as cost_volume

    generator = torch.Generator().manual_seed(0)
    left_gwc, right_gwc = torch.randn(2, 8, 6, 10, generator=generator), torch.randn(2, 8, 6, 10, generator=generator)
    left_cat, right_cat = torch.randn(2, 3, 6, 10, generator=generator), torch.randn(2, 3, 6, 10, generator=generator)
    context = torch.randn(2, 2, 6, 10, generator=generator)
    samples = torch.randint(0, 12, (2, 4, 6, 10), generator=generator).float()
    with torch.no_grad():  # 13 disparities on a frame 10 wide: the widest see no right pixel at all
        written = full_range_volumes(left_gwc, right_gwc, left_cat, right_cat, context, 13, 4), \
            sampled_volume(left_gwc, right_gwc, left_cat, right_cat, context, samples, 4)
        monkeypatch.setattr(cost_volume, "exporting", lambda: True)
        stacked = full_range_volumes(left_gwc, right_gwc, left_cat, right_cat, context, 13, 4), \
            sampled_volume(left_gwc, right_gwc, left_cat, right_cat, context, samples, 4)
    for ours, theirs in zip(written, stacked):
        assert torch.equal(ours, theirs)
