"""SDG-Depth assembled: features -> DP -> modulated cost volumes -> coarse-to-fine 3D CNN -> DDC.

``SDGDepthNet.forward`` reads top to bottom like the paper's figure. It takes inputs whose height
and width are multiples of ``config.size_multiple`` (see :mod:`sdgdepth_cli.model.predictor` for
arbitrary sizes).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.aggregation import (
    FusionHourglass,
    Hourglass,
    ResidualStem3d,
    cost_head,
    disparity_std,
    expected_disparity,
    search_range,
    upsample_range,
    whole_pixel_samples,
)
from sdgdepth_cli.model.config import ModelConfig
from sdgdepth_cli.model.conversion import DisparityDepthConversion, depth_from_disparity
from sdgdepth_cli.model.cost_volume import INFERENCE_LAYOUT, full_range_volumes, sampled_volume
from sdgdepth_cli.model.features import FeaturePyramid, PyramidFeatures
from sdgdepth_cli.model.fusion import PriorFusion
from sdgdepth_cli.model.modulation import confidence_weights, raw_hint_weights, subsample_hint
from sdgdepth_cli.model.prior import dense_prior
from sdgdepth_cli.model.propagation import DeformablePropagation

COARSE_LEVELS = (2, 3, 4)
"""Pyramid levels (1/8, 1/16, 1/32) of the full-range volumes."""


def _release(level: int, *levels: list[torch.Tensor | None]) -> None:
    """Drop the forward's references to one level of feature lists once its volume is built, so
    that inference frees them before the 3D CNN runs (training keeps what autograd needs anyway)."""
    for maps in levels:
        maps[level] = None


class RefinementStage(nn.Module):
    """One coarse-to-fine step: sample disparities inside the previous stage's uncertainty range,
    build and regularise the sampled cost volume, regress a finer disparity."""

    def __init__(self, in_ch: int, ch: int) -> None:
        super().__init__()
        self.stem = ResidualStem3d(in_ch, ch)
        self.hourglasses = nn.ModuleList((Hourglass(ch), Hourglass(ch)))
        self.head = cost_head(ch)
        self.aux_heads = nn.ModuleList((cost_head(ch), cost_head(ch)))  # training only
        self.range_gamma = nn.Parameter(torch.zeros(1))
        self.range_beta = nn.Parameter(torch.zeros(1))

    def sample_disparities(self, mean: torch.Tensor, std: torch.Tensor, size: tuple[int, int],
                           count: int, limit: int) -> torch.Tensor:
        """Whole-pixel samples ``(B, count + 2, *size)`` around the previous stage's ``mean +- std``."""
        spread = (self.range_gamma + 1) * std
        low = upsample_range(mean - spread - self.range_beta, size)
        high = upsample_range(mean + spread + self.range_beta, size)
        low, high = search_range(low, high, count + 1, limit)
        return whole_pixel_samples(low, high, count)

    def forward(self, volume: torch.Tensor, samples: torch.Tensor) -> dict[str, torch.Tensor]:
        cost = self.stem(volume)
        mid = self.hourglasses[0](cost)
        aux_inputs = (cost, mid) if self.training else ()
        del cost  # in eval, each volume is freed as soon as the next one exists
        last = self.hourglasses[1](mid)
        del mid
        probability = torch.softmax(self.head(last).squeeze(1), dim=1)
        del last
        mean = expected_disparity(probability, samples)
        out = {"mean": mean, "std": disparity_std(probability, samples, mean.detach())}
        if self.training:
            out["aux"] = [
                expected_disparity(torch.softmax(head(x).squeeze(1), dim=1), samples)
                for head, x in zip(self.aux_heads, aux_inputs)
            ]
        return out


class SDGDepthNet(nn.Module):
    """The network. ``forward(left, right, hint, focal_baseline)``:

    - ``left``, ``right``: ``(B, 3, H, W)`` RGB in 0..255, unnormalised;
    - ``hint``: ``(B, 1, H, W)`` sparse disparity [px], 0 = none;
    - ``focal_baseline``: ``(B,)`` focal [px] x baseline [m].

    Returns ``(B, 1, H, W)`` maps: ``depth`` [m], ``disparity`` (finest stereo stage),
    ``disparity_s3``, ``disparity_s4``, ``refined_disparity`` (after DDC), ``hint`` (propagated,
    raw hints written over it) and ``confidence``; with a prior (``config.prior``) also ``prior``
    (the dense joint bilateral prior [px]) and ``stereo_weight`` (0..1, the fusion's weight of
    stereo over the prior); in training mode also ``stereo_heads``, the
    list of every supervised disparity head at full resolution (coarse to fine, DDC last).
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        cfg = config
        cc, groups = cfg.concat_channels, cfg.num_groups
        self.image_features = FeaturePyramid(cfg, 3, with_gwc_heads=True)
        self.hint_features = FeaturePyramid(cfg, 1, with_gwc_heads=False)
        self.propagation = DeformablePropagation(cfg, cfg.gwc_channels[0]) if cfg.ablation.use_propagation else None
        coarse_in = groups + 2 * cc + cc
        self.coarse_stems = nn.ModuleList(ResidualStem3d(coarse_in, c) for c in cfg.coarse_channels)
        c8, c16, c32 = cfg.coarse_channels
        self.coarse_fusion = FusionHourglass(c8, c16, c32)
        self.coarse_hourglass = Hourglass(c8)
        self.coarse_head = cost_head(c8)
        self.coarse_aux_heads = nn.ModuleList((cost_head(c8), cost_head(c8)))  # training only
        s3, s2 = cfg.refine_channels
        self.refine_s3 = RefinementStage(groups + 2 * cc + 1 + cc, s3)
        self.refine_s2 = RefinementStage(groups // 2 + cc + 1 + cc // 2, s2)
        self.fusion = None
        if cfg.prior is not None:
            self.fusion = PriorFusion(cfg.max_disparity, cfg.fusion_scale, cfg.unet_channels,
                                      cfg.unet_bottleneck_channels, cfg.fusion_stereo_logit,
                                      cfg.fusion_switch_depth, cfg.fusion_switch_width)
        self.conversion = DisparityDepthConversion(cfg) if cfg.ablation.use_conversion else None

    # -- stages -------------------------------------------------------------------------------

    def _stereo_features(self, left: torch.Tensor, right: torch.Tensor) -> tuple[PyramidFeatures, PyramidFeatures]:
        if self.training:  # batch-norm statistics per view, as trained
            return self.image_features(left), self.image_features(right)
        both = self.image_features(torch.cat((left, right), dim=0))
        b = left.shape[0]
        return (PyramidFeatures([m[:b] for m in both.gwc], [m[:b] for m in both.concat]),
                PyramidFeatures([m[b:] for m in both.gwc], [m[b:] for m in both.concat]))

    def _modulate(self, volume: torch.Tensor, disparities: torch.Tensor, factor: int,
                  hint: torch.Tensor, propagated: torch.Tensor, confidence: torch.Tensor | None) -> torch.Tensor:
        """Raw-hint modulation and CG from the propagated hints, at 1/``factor`` resolution."""
        cfg = self.config
        weights = raw_hint_weights(disparities, subsample_hint(hint, factor), cfg.raw_hint_gain, cfg.raw_hint_width)
        if confidence is not None:
            weights = weights * confidence_weights(disparities, subsample_hint(propagated, factor),
                                                   subsample_hint(confidence, factor, rescale=False),
                                                   cfg.cg_gain, cfg.cg_width, cfg.cg_threshold)
        weights = weights.unsqueeze(1)
        # In place where autograd does not need the unmodulated volume: saves a volume-sized copy.
        return volume * weights if volume.requires_grad or weights.requires_grad else volume.mul_(weights)

    def forward(self, left: torch.Tensor, right: torch.Tensor, hint: torch.Tensor,
                focal_baseline: torch.Tensor) -> dict[str, torch.Tensor | list[torch.Tensor]]:
        cfg = self.config
        height, width = left.shape[-2:]
        layout = torch.contiguous_format if self.training else INFERENCE_LAYOUT
        feat_l, feat_r = self._stereo_features(left, right)

        # Deformable propagation; the raw hints are written over the propagated map.
        if self.propagation is not None:
            propagated, confidence = self.propagation(feat_l.gwc[0], left, hint)
            propagated = torch.where(hint > 0, hint, propagated)
        else:
            propagated, confidence = hint, (hint > 0).to(hint.dtype)
        cg_confidence = confidence if self.propagation is not None and cfg.ablation.use_confidence_modulation else None
        hint_feat = self.hint_features(propagated).concat

        # Full-range volumes at 1/8, 1/16, 1/32, fused by an hourglass at 1/8.
        costs = []
        for stem, level in zip(self.coarse_stems, COARSE_LEVELS):
            factor = 2 ** (level + 1)
            d = cfg.max_disparity // factor
            volume = full_range_volumes(feat_l.gwc[level], feat_r.gwc[level], feat_l.concat[level],
                                        feat_r.concat[level], hint_feat[level], d, cfg.num_groups, layout)
            _release(level, feat_l.gwc, feat_r.gwc, feat_l.concat, feat_r.concat, hint_feat)
            candidates = torch.arange(d, device=left.device, dtype=volume.dtype).view(1, d, 1, 1)
            costs.append(stem(self._modulate(volume, candidates, factor, hint, propagated, cg_confidence)))
            del volume
        fused = self.coarse_fusion(*costs)
        training_inputs = (costs[0], fused) if self.training else ()
        del costs
        d8 = cfg.max_disparity // 8
        candidates = torch.arange(d8, device=left.device, dtype=fused.dtype).view(1, d8, 1, 1)
        last = self.coarse_hourglass(fused)
        del fused
        probability = torch.softmax(self.coarse_head(last).squeeze(1), dim=1)
        del last
        mean_s4 = expected_disparity(probability, candidates)
        std_s4 = disparity_std(probability, candidates, mean_s4.detach())

        # Uncertainty-driven search at 1/4 and 1/2.
        stages = []
        mean, std = mean_s4, std_s4
        for stage, level, count in ((self.refine_s3, 1, cfg.samples_s3), (self.refine_s2, 0, cfg.samples_s2)):
            factor = 2 ** (level + 1)
            size = (height // factor, width // factor)
            samples = stage.sample_disparities(mean.detach(), std, size, count, cfg.max_disparity // factor - 1)
            groups = cfg.num_groups if level else cfg.num_groups // 2
            volume = sampled_volume(feat_l.gwc[level], feat_r.gwc[level], feat_l.concat[level],
                                    feat_r.concat[level], hint_feat[level], samples, groups, layout)
            _release(level, feat_l.gwc, feat_r.gwc, feat_l.concat, feat_r.concat, hint_feat)
            result = stage(self._modulate(volume, samples, factor, hint, propagated, cg_confidence), samples)
            del volume
            result["factor"] = factor
            stages.append(result)
            mean, std = result["mean"], result["std"]

        full = lambda x, f: F.interpolate(x * f, (height, width), mode="bilinear", align_corners=True)  # noqa: E731
        disparity = full(stages[1]["mean"], 2)
        final = disparity  # what DDC converts: stereo, or stereo fused with the dense prior
        extra: dict[str, torch.Tensor] = {}
        if self.fusion is not None:
            priors, support = dense_prior(hint, left, focal_baseline, cfg.prior)
            final, prior, stereo_weight = self.fusion(left, right, priors, disparity, support, focal_baseline)
            extra = {"prior": prior, "stereo_weight": stereo_weight}
        if self.conversion is not None:
            refined, depth = self.conversion(left, right, final, focal_baseline)
        else:
            refined = final
            fb_min = focal_baseline.view(-1, 1, 1, 1).to(disparity.dtype) / cfg.min_depth_ratio
            depth = torch.clamp(depth_from_disparity(final, focal_baseline, fb_min), 0, cfg.max_depth)
        out: dict[str, torch.Tensor | list[torch.Tensor]] = {
            "depth": depth,
            "disparity": disparity,
            "disparity_s3": full(stages[0]["mean"], 4),
            "disparity_s4": full(mean_s4, 8),
            "refined_disparity": refined,
            "hint": propagated,
            "confidence": confidence,
            **extra,
        }
        if self.training:
            out["stereo_heads"] = self._training_heads(*training_inputs, out, stages, (height, width))
        return out

    def _training_heads(self, cost_s4: torch.Tensor, fused: torch.Tensor, out: dict, stages: list[dict],
                        size: tuple[int, int]) -> list[torch.Tensor]:
        """All supervised disparity heads at full resolution, coarse to fine, DDC last."""
        cfg = self.config
        levels = cfg.max_disparity if cfg.aux_heads_full_volume else cfg.max_disparity // 8
        candidates = torch.arange(levels, device=fused.device, dtype=fused.dtype).view(1, -1, 1, 1)
        heads = []
        for head, x in zip(self.coarse_aux_heads, (cost_s4, fused)):
            if cfg.aux_heads_full_volume:
                logits = F.interpolate(head(x), [cfg.max_disparity, *size], mode="trilinear", align_corners=True).squeeze(1)
                heads.append(expected_disparity(torch.softmax(logits, dim=1), candidates))
            else:
                low = expected_disparity(torch.softmax(head(x).squeeze(1), dim=1), candidates)
                heads.append(F.interpolate(low * 8, size, mode="bilinear", align_corners=True))
        heads.append(out["disparity_s4"])
        for stage, final in zip(stages, (out["disparity_s3"], out["disparity"])):
            heads += [F.interpolate(a * stage["factor"], size, mode="bilinear", align_corners=True) for a in stage["aux"]]
            heads.append(final)
        heads.append(out["refined_disparity"])
        return heads
