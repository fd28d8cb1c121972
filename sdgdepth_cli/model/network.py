"""SDG-Depth assembled: features -> DP -> modulated cost volumes -> coarse-to-fine 3D CNN -> DDC.

``SDGDepthNet.forward`` reads top to bottom like the paper's figure, one method per box. It takes
inputs whose height and width are multiples of ``config.size_multiple`` (see
:mod:`sdgdepth_cli.model.predictor` for arbitrary sizes) and returns a
:class:`~sdgdepth_cli.model.outputs.NetworkOutput`.

Inference memory: every cost volume is built from one pyramid level's features, which are dropped
as soon as it exists (:class:`VolumeFeatures`), and each volume is freed once the next layer's
output exists; training keeps what autograd needs anyway.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.aggregation import (
    FusionHourglass,
    Hourglass,
    ResidualStem3d,
    cost_head,
    cost_probability,
    disparity_moments,
    expected_disparity,
    search_range,
    upsample_range,
    whole_pixel_samples,
)
from sdgdepth_cli.model.config import ModelConfig
from sdgdepth_cli.model.cost_volume import INFERENCE_LAYOUT, full_range_volumes, sampled_volume
from sdgdepth_cli.model.ddc import DisparityDepthConversion, depth_from_disparity
from sdgdepth_cli.model.features import FeaturePyramid, PyramidFeatures
from sdgdepth_cli.model.fusion import PriorFusion
from sdgdepth_cli.model.modulation import confidence_weights, raw_hint_weights, subsample_hint
from sdgdepth_cli.model.outputs import STAGE_HEADS, Head, NetworkOutput, SupervisedHead
from sdgdepth_cli.model.prior import dense_prior
from sdgdepth_cli.model.propagation import DeformablePropagation
from sdgdepth_cli.model.shapes import check_stereo_inputs

COARSE_LEVELS = (2, 3, 4)
"""Pyramid levels (1/8, 1/16, 1/32) of the full-range volumes."""


def to_full_resolution(disparity: torch.Tensor, factor: int, size: tuple[int, int]) -> torch.Tensor:
    """A disparity ``(B, 1, h, w)`` at 1/``factor`` resolution as ``(B, 1, *size)`` full-resolution pixels.

    >>> to_full_resolution(torch.tensor([[[[1.0, 3.0]]]]), 2, (1, 3)).flatten().tolist()
    [2.0, 4.0, 6.0]
    """
    return F.interpolate(disparity * factor, size, mode="bilinear", align_corners=True)


class VolumeFeatures:
    """The five maps each cost volume is built from, per pyramid level: left and right correlation
    features, left and right concat features, hint features. Each level is handed out once and
    dropped here, so that inference frees it before the 3D CNN runs."""

    def __init__(self, left: PyramidFeatures, right: PyramidFeatures, hint: list[torch.Tensor]) -> None:
        self._maps: list[list[torch.Tensor | None]] = [left.gwc, right.gwc, left.concat, right.concat, hint]

    def take(self, level: int) -> tuple[torch.Tensor, ...]:
        """The maps of ``level`` (1/2 ** (level + 1) resolution), no longer referenced here."""
        maps = tuple(m[level] for m in self._maps)
        for m in self._maps:
            m[level] = None
        return maps


@dataclass(frozen=True)
class Hints:
    """The hint maps the cost volumes are modulated with, all ``(B, 1, H, W)`` [px]."""

    raw: torch.Tensor
    propagated: torch.Tensor
    """DP's output with the raw hints written over it (without DP: the raw hints)."""
    confidence: torch.Tensor
    cg_confidence: torch.Tensor | None
    """The confidence CG modulates with; None where CG is off."""


@dataclass(frozen=True)
class Estimate:
    """One stage's disparity distribution at 1/``factor`` resolution, ``mean`` and ``std`` ``(B, 1, h, w)``
    [px at that resolution]."""

    mean: torch.Tensor
    std: torch.Tensor
    factor: int
    aux: tuple[torch.Tensor, ...] = ()
    """Training only, what the auxiliary heads need: at 1/8 the two volumes they read, at 1/4 and 1/2
    their disparities [px at that resolution]. They become full-resolution heads after the whole
    forward (``_supervised_heads``): built earlier, they would change the order in which backward
    accumulates gradients, and with it the gradients' last bits."""

    def full(self, size: tuple[int, int]) -> torch.Tensor:
        """The mean as ``(B, 1, *size)`` full-resolution pixels."""
        return to_full_resolution(self.mean, self.factor, size)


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

    def forward(self, volume: torch.Tensor, samples: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, tuple[torch.Tensor, ...]]:
        """Mean and std ``(B, 1, h, w)`` over ``samples`` ``(B, S, h, w)``, and in training the two
        auxiliary heads' means (after the stem and the first hourglass)."""
        cost = self.stem(volume)
        mid = self.hourglasses[0](cost)
        aux_inputs = (cost, mid) if self.training else ()
        del cost  # in eval, each volume is freed as soon as the next one exists
        last = self.hourglasses[1](mid)
        del mid
        probability = cost_probability(self.head(last))
        del last
        mean, std = disparity_moments(probability, samples)
        return mean, std, tuple(expected_disparity(cost_probability(head(x)), samples)
                                for head, x in zip(self.aux_heads, aux_inputs))


class SDGDepthNet(nn.Module):
    """The network. ``forward(left, right, hint, focal_baseline) -> NetworkOutput``:

    - ``left``, ``right``: ``(B, 3, H, W)`` RGB in 0..255, unnormalised;
    - ``hint``: ``(B, 1, H, W)`` sparse disparity [px], 0 = none;
    - ``focal_baseline``: ``(B,)`` focal [px] x baseline [m].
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
                                      cfg.fusion_switch_depth, cfg.fusion_switch_width,
                                      None if cfg.fusion_evidence_radius is None else
                                      (cfg.fusion_evidence_radius, cfg.fusion_evidence_tolerance))
        self.conversion = DisparityDepthConversion(cfg) if cfg.ablation.use_conversion else None

    def forward(self, left: torch.Tensor, right: torch.Tensor, hint: torch.Tensor,
                focal_baseline: torch.Tensor) -> NetworkOutput:
        """Features -> DP -> full-range volumes at 1/8 -> refinement at 1/4, 1/2 -> (prior fusion) -> DDC."""
        cfg = self.config
        check_stereo_inputs(left, right, hint, focal_baseline, cfg.size_multiple)
        feat_l, feat_r = self._stereo_features(left, right)
        hints = self._propagate(feat_l.gwc[0], left, hint)
        features = VolumeFeatures(feat_l, feat_r, self.hint_features(hints.propagated).concat)
        eighth = self._coarse(features, hints)
        quarter = self._refine(self.refine_s3, 1, cfg.samples_s3, features, hints, eighth)
        half = self._refine(self.refine_s2, 0, cfg.samples_s2, features, hints, quarter)
        size = left.shape[-2:]
        stereo = half.full(size)
        final, prior, stereo_weight = self._fuse(left, right, hint, stereo, focal_baseline)
        refined, depth = self._convert(left, right, final, focal_baseline, stereo_weight)
        out = NetworkOutput(depth=depth, disparity_full=refined, disparity_half=stereo,
                            disparity_quarter=quarter.full(size), disparity_eighth=eighth.full(size),
                            hint=hints.propagated, confidence=hints.confidence, prior=prior, stereo_weight=stereo_weight)
        return replace(out, heads=self._supervised_heads(out, (eighth, quarter, half))) if self.training else out

    # -- the boxes of the figure ------------------------------------------------------------

    def _stereo_features(self, left: torch.Tensor, right: torch.Tensor) -> tuple[PyramidFeatures, PyramidFeatures]:
        """Both views' feature pyramids (one batched pass in eval, per view in training)."""
        if self.training:  # batch-norm statistics per view, as trained
            return self.image_features(left), self.image_features(right)
        both = self.image_features(torch.cat((left, right), dim=0))
        b = left.shape[0]
        return (PyramidFeatures([m[:b] for m in both.gwc], [m[:b] for m in both.concat]),
                PyramidFeatures([m[b:] for m in both.gwc], [m[b:] for m in both.concat]))

    def _propagate(self, guide: torch.Tensor, left: torch.Tensor, hint: torch.Tensor) -> Hints:
        """DP, the raw hints written over its output; without DP the raw hints, confident where present."""
        if self.propagation is None:
            return Hints(hint, hint, (hint > 0).to(hint.dtype), None)
        propagated, confidence = self.propagation(guide, left, hint)
        cg_confidence = confidence if self.config.ablation.use_confidence_modulation else None
        return Hints(hint, torch.where(hint > 0, hint, propagated), confidence, cg_confidence)

    def _coarse(self, features: VolumeFeatures, hints: Hints) -> Estimate:
        """Full-range volumes at 1/8, 1/16, 1/32, fused by an hourglass at 1/8: the 1/8 disparity."""
        costs = [stem(self._full_range_volume(features, hints, level))
                 for stem, level in zip(self.coarse_stems, COARSE_LEVELS)]
        fused = self.coarse_fusion(*costs)
        aux = (costs[0], fused) if self.training else ()
        del costs
        last = self.coarse_hourglass(fused)
        del fused
        probability = cost_probability(self.coarse_head(last))
        del last
        return Estimate(*disparity_moments(probability, self._candidates(8, probability)), 8, aux)

    def _refine(self, stage: RefinementStage, level: int, count: int, features: VolumeFeatures, hints: Hints,
                previous: Estimate) -> Estimate:
        """Uncertainty-driven search at pyramid ``level``: ``count`` samples around ``previous``."""
        cfg = self.config
        factor = 2 ** (level + 1)
        size = (hints.raw.shape[-2] // factor, hints.raw.shape[-1] // factor)
        limit = cfg.max_disparity // factor - 1
        samples = stage.sample_disparities(previous.mean.detach(), previous.std, size, count, limit)
        groups = cfg.num_groups if level else cfg.num_groups // 2
        volume = sampled_volume(*features.take(level), samples, groups, self._layout)
        mean, std, aux = stage(self._modulate(volume, samples, factor, hints), samples)
        return Estimate(mean, std, factor, aux)

    def _fuse(self, left: torch.Tensor, right: torch.Tensor, hint: torch.Tensor, stereo: torch.Tensor,
              focal_baseline: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """With a prior: the fused disparity, the prior and the stereo weight; else stereo alone."""
        if self.fusion is None:
            return stereo, None, None
        priors, support = dense_prior(hint, left, focal_baseline, self.config.prior, right)
        return self.fusion(left, right, priors, stereo, support, hint, focal_baseline)

    def _convert(self, left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor, focal_baseline: torch.Tensor,
                 stereo_weight: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """DDC: refined disparity and depth; without it, depth = bf / disparity (clamped). After a
        prior fusion DDC corrects the stereo share of the disparity only (``stereo_weight``): its
        residual is uncorrelated with the fused disparity's error (docs/models/guided.md shows how)."""
        if self.conversion is not None:
            return self.conversion(left, right, disparity, focal_baseline, stereo_weight)
        cfg = self.config
        fb_min = focal_baseline.view(-1, 1, 1, 1).to(disparity.dtype) / cfg.min_depth_ratio
        return disparity, torch.clamp(depth_from_disparity(disparity, focal_baseline, fb_min), 0.0, float(cfg.max_depth))

    # -- cost volumes -----------------------------------------------------------------------

    @property
    def _layout(self) -> torch.memory_format:
        return torch.contiguous_format if self.training else INFERENCE_LAYOUT

    def _candidates(self, factor: int, like: torch.Tensor) -> torch.Tensor:
        """Every whole disparity of the full-range volume at 1/``factor``, ``(1, D, 1, 1)``."""
        count = self.config.max_disparity // factor
        return torch.arange(count, device=like.device, dtype=like.dtype).view(1, count, 1, 1)

    def _full_range_volume(self, features: VolumeFeatures, hints: Hints, level: int) -> torch.Tensor:
        """The modulated full-range volume of pyramid ``level``."""
        factor = 2 ** (level + 1)
        volume = full_range_volumes(*features.take(level), self.config.max_disparity // factor,
                                    self.config.num_groups, self._layout)
        return self._modulate(volume, self._candidates(factor, volume), factor, hints)

    def _modulate(self, volume: torch.Tensor, disparities: torch.Tensor, factor: int, hints: Hints) -> torch.Tensor:
        """Raw-hint modulation and CG from the propagated hints, at 1/``factor`` resolution."""
        cfg = self.config
        weights = raw_hint_weights(disparities, subsample_hint(hints.raw, factor), cfg.raw_hint_gain, cfg.raw_hint_width)
        if hints.cg_confidence is not None:
            weights = weights * confidence_weights(disparities, subsample_hint(hints.propagated, factor),
                                                   subsample_hint(hints.cg_confidence, factor, rescale=False),
                                                   cfg.cg_gain, cfg.cg_width, cfg.cg_threshold)
        weights = weights.unsqueeze(1)
        # In place where autograd does not need the unmodulated volume: saves a volume-sized copy.
        return volume * weights if volume.requires_grad or weights.requires_grad else volume.mul_(weights)

    # -- training ---------------------------------------------------------------------------

    def _coarse_aux_heads(self, cost: torch.Tensor, fused: torch.Tensor,
                          size: tuple[int, int]) -> tuple[torch.Tensor, ...]:
        """The two auxiliary 1/8 heads (after the stem and the fusion) at full resolution."""
        cfg = self.config
        heads = []
        for head, x in zip(self.coarse_aux_heads, (cost, fused)):
            logits = head(x)
            if cfg.aux_heads_full_volume:  # the whole volume upsampled before the softmax, as the authors train
                logits = F.interpolate(logits, [cfg.max_disparity, *size], mode="trilinear", align_corners=True)
                heads.append(expected_disparity(cost_probability(logits), self._candidates(1, x)))
            else:
                low = expected_disparity(cost_probability(logits), self._candidates(8, x))
                heads.append(to_full_resolution(low, 8, size))
        return tuple(heads)

    def _supervised_heads(self, out: NetworkOutput,
                          stages: tuple[Estimate, Estimate, Estimate]) -> tuple[SupervisedHead, ...]:
        """Every supervised disparity head at full resolution, named (their order carries no meaning)."""
        eighth, quarter, half = stages
        size = out.depth.shape[-2:]
        maps = [*self._coarse_aux_heads(*eighth.aux, size), out.disparity_eighth]
        for stage, output in ((quarter, out.disparity_quarter), (half, out.disparity_half)):
            maps += [*(to_full_resolution(a, stage.factor, size) for a in stage.aux), output]
        heads = [SupervisedHead(head, disparity) for head, disparity in
                 zip((*STAGE_HEADS[8], *STAGE_HEADS[4], *STAGE_HEADS[2]), maps, strict=True)]
        if self.conversion is not None:
            heads.append(SupervisedHead(Head.REFINED, out.disparity_full))
        return tuple(heads)
