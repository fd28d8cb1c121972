"""Every constant of the SDG-Depth network, in one frozen dataclass per preset.

A config is passed once, at construction; modules read the fields they need and nothing else.
Preset ``official`` is the paper's configuration, i.e. the one the authors' published
checkpoints were trained with (max disparity 192, 9x9 propagation window at 1/4 resolution with
learned offsets, CG with k=2, w=8, rho=0.4, conversion at 1/2 resolution with residual ranges
0.2 px and 0.6 m).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from sdgdepth_cli.model.ablation import Ablation


@dataclass(frozen=True)
class PriorConfig:
    """Constants of the joint bilateral prior (pixels at the resolution it runs at)."""

    scale: int = 1
    """Runs at 1/scale resolution (hints max-pooled: the nearest surface of a block wins)."""
    radius: int = 8
    """Window radius (a disc): a hint this far away still counts where no nearer one has the colour."""
    spatial_sigma: float = 2.0
    colour_sigma: float = 4.0
    """In CIELAB units (L in 0..100). These defaults were chosen on held-out synthetic frames
    (``docs/models/guided.md``, design measurements): against sigmas 4 px / 12 (radius 9) they cut the depth
    average's MAE by a quarter with scan-line hints and by half with uniform ones."""
    photometric_scale: float | None = None
    """The stereo check, in CIELAB units (summed over L, a, b): each hint q weighs pixel p by a
    further ``exp(-|Lab_left(p) - Lab_right(p - d_q)|_1 / photometric_scale)``, so a hint counts
    only where its disparity d_q explains the right image. None: no check (left image only)."""

    def __post_init__(self) -> None:
        if self.scale < 1 or self.radius < 1 or self.spatial_sigma <= 0 or self.colour_sigma <= 0:
            raise ValueError(f"prior radius and sigmas must be positive, got {self}")
        if self.photometric_scale is not None and self.photometric_scale <= 0:
            raise ValueError(f"prior photometric_scale must be positive or None, got {self.photometric_scale}")


@dataclass(frozen=True)
class ModelConfig:
    """Architecture and inference constants of one network variant."""

    max_disparity: int = 192
    """Largest disparity [px, full resolution] the cost volumes cover."""

    # Feature pyramids: channels of the encoder levels at 1/2, 1/4, 1/8, 1/16, 1/32 resolution.
    encoder_channels: tuple[int, int, int, int, int] = (64, 128, 192, 256, 512)
    stem_channels: int = 32
    gwc_channels: tuple[int, int, int, int, int] = (80, 160, 160, 320, 320)
    concat_channels: int = 12
    """Concatenation-volume feature channels per view (half of it at 1/2 resolution)."""
    concat_hidden_channels: tuple[int, int] = (32, 128)
    """Hidden width of the concat-feature heads: at 1/2 resolution, and at the coarser levels."""
    num_groups: int = 40
    """Groups of the group-wise correlation (half of it at 1/2 resolution)."""

    # Full-range aggregation at 1/8, 1/16, 1/32 and the two refinement stages.
    coarse_channels: tuple[int, int, int] = (32, 64, 64)
    refine_channels: tuple[int, int] = (32, 16)
    """3D CNN width of the 1/4 and the 1/2 resolution stages."""
    samples_s3: int = 14
    samples_s2: int = 10
    """Disparity samples drawn inside the uncertainty range (two bounds are added to each)."""

    # Deformable propagation (DP).
    propagation_radius: int = 4
    """Window radius: (2r+1)^2 taps, 9x9 for r=4."""
    propagation_scale: int = 4
    """DP runs at 1/propagation_scale resolution."""
    offset_range: float = 1.0
    """Learned offsets lie in (-offset_range, offset_range) px at DP resolution."""
    unet_channels: int = 32
    unet_bottleneck_channels: int = 48

    # Gaussian modulations of the cost volumes.
    raw_hint_gain: float = 10.0
    raw_hint_width: float = 1.0
    """GSM-style modulation from the raw LiDAR hints: 1 - m + m * k * exp(-(d - h)^2 / (2 c^2))."""
    cg_gain: float = 2.0
    cg_width: float = 8.0
    cg_threshold: float = 0.4
    """Confidence-based modulation (CG) from the propagated hints: k=2, w=8, rho=0.4."""

    # Disparity-depth conversion (DDC).
    conversion_scale: int = 2
    disparity_residual_range: float = 0.2
    depth_residual_range: float = 0.6
    apply_depth_residual: bool = False
    """The paper writes G = bf/(D + d1) + d2; the published network computes d2 but returns
    bf/(D + d1). ``official`` follows the published network so its checkpoints reproduce it."""
    max_depth: float = 100.0
    min_depth_ratio: float = 101.0
    """Stereo disparities below focal_baseline / min_depth_ratio give no initial depth."""

    # Dense prior from the hints, fused with stereo before DDC (not in the published network).
    prior: PriorConfig | None = None
    """None: no prior (the published network). Else the joint bilateral prior's constants."""
    fusion_scale: int = 4
    """The fusion weights are predicted at 1/fusion_scale resolution."""
    fusion_stereo_logit: float = -5.0
    """Initial stereo logit against the priors' 0: a weight of about 0.7 %, so an untrained
    network returns the priors."""
    fusion_switch_depth: float = 20.0
    fusion_switch_width: float = 5.0
    """Initial choice between the two priors [m]: the depth average gains beyond this depth,
    logistically over this width (chosen on held-out synthetic scenes, where it beat either
    average alone: ``docs/models/guided.md``)."""
    fusion_evidence_radius: int | None = None
    """The hint-agreement gate of the fusion's stereo weight (:func:`~sdgdepth_cli.model.fusion.hint_agreement`):
    stereo keeps its weight only where its disparity lies among those of the hints within this
    many pixels (a square window, full resolution), so that out of distribution the network falls
    back to its prior rather than to a stereo match no LiDAR point supports. None: no gate."""
    fusion_evidence_tolerance: float = 1.0
    """How far [px] stereo may lie outside that range: its weight falls as ``exp(-distance / tolerance)``."""

    ablation: Ablation = Ablation()
    """Which of the paper's components the network has (all of them in every preset)."""

    # Training.
    aux_heads_full_volume: bool = True
    """Training only: the two coarse auxiliary heads upsample their 1/8 cost volume to full
    resolution before the softmax, as the authors' training does; False takes the expectation at
    1/8 and upsamples the disparity, which halves the time of a ``lite`` training step."""

    # Input handling.
    size_multiple: int = 128
    """Inputs are padded (edge replication, symmetric) to a multiple of this."""

    def __post_init__(self) -> None:
        """The constraints the modules rely on, checked once, with the offending field named."""
        problems = []
        for name in ("samples_s3", "samples_s2"):
            if (getattr(self, name) + 2) % 4:
                problems.append(f"{name} + 2 must be a multiple of 4 (the hourglasses halve the disparity axis "
                                f"twice), got {getattr(self, name)}")
        if self.num_groups % 2 or self.concat_channels % 2:
            problems.append(f"num_groups and concat_channels must be even (halved at 1/2 resolution), "
                            f"got {self.num_groups} and {self.concat_channels}")
        for level, channels in enumerate(self.gwc_channels):
            groups = self.num_groups // 2 if level == 0 else self.num_groups
            if groups and channels % groups:
                problems.append(f"gwc_channels[{level}] = {channels} must divide by {groups} correlation groups")
        if self.max_disparity % 32:
            problems.append(f"max_disparity must be a multiple of 32 (the 1/32 volume), got {self.max_disparity}")
        if self.fusion_evidence_radius is not None and self.fusion_evidence_radius < 1:
            problems.append(f"fusion_evidence_radius must be a positive number of pixels or None, "
                            f"got {self.fusion_evidence_radius}")
        if not self.fusion_evidence_tolerance > 0:
            problems.append(f"fusion_evidence_tolerance must be positive, got {self.fusion_evidence_tolerance}")
        if self.size_multiple % 128:
            problems.append(f"size_multiple must be a multiple of 128, got {self.size_multiple}")
        if problems:
            raise ValueError("invalid ModelConfig: " + "; ".join(problems))

    @property
    def propagation_taps(self) -> int:
        return (2 * self.propagation_radius + 1) ** 2


LITE = ModelConfig(
    encoder_channels=(8, 16, 24, 32, 48),
    stem_channels=8,
    gwc_channels=(4, 8, 8, 8, 8),
    concat_channels=2,
    concat_hidden_channels=(8, 16),
    num_groups=4,
    coarse_channels=(8, 8, 8),
    refine_channels=(4, 2),
    samples_s3=2,
    samples_s2=2,
    propagation_radius=2,
    unet_channels=4,
    unet_bottleneck_channels=8,
    conversion_scale=4,
)
"""Same components, narrower features, thinner sampled volumes (4 disparities at 1/4 and 1/2), a
5x5 propagation window and DDC at 1/4 resolution, sized for CPUs by ``benchmarks/bench_lite.py``
(timings: ``docs/models/lite.md``). ``samples + 2`` must be a multiple of 4 (the hourglasses halve the
disparity axis twice); gwc channels must divide by ``num_groups`` (by half of it at 1/2)."""

GUIDED = replace(LITE, prior=PriorConfig(photometric_scale=10.0), disparity_residual_range=0.05, aux_heads_full_volume=False,
                 max_depth=250.0, fusion_evidence_radius=2)
"""``lite`` plus a dense joint bilateral prior from the hints (full resolution, radius 8, spatial
sigma 2 px, CIELAB sigma 4, each hint checked against the right image at its disparity with a
scale of 10 CIELAB units) and a learned per-pixel fusion of prior and stereo before DDC,
initialised to return the prior; trained with the cheaper coarse auxiliary heads. Its DDC residual
is bounded by 0.05 px, not 0.2: the fused disparity is already hint-accurate, and 0.2 px is 2.6 %
of the depth at 50 m with KITTI's rig (``docs/models/guided.md``). Depth reaches 250 m, not 100 m: the
prior carries LiDAR depths beyond the cost volumes' range (16-bit PNGs hold up to 255.99 m). Stereo
keeps its fusion weight only where it agrees with the hints within 2 px (the radius chosen on
synthetic selection frames; on real photographs the stereo branch trained on synthetic scenes
fails, and the network then stays with its prior: ``docs/models/guided.md``). The default preset."""

PRESETS: dict[str, ModelConfig] = {
    "official": ModelConfig(),
    "lite": LITE,
    "guided": GUIDED,
}
DEFAULT_PRESET = "guided"
"""The preset of the bundled default weights, used when no checkpoint is given."""
PAPER_PRESET = "official"
"""The authors' network: what their checkpoints (which record no preset) hold and what ``train`` trains by default."""


def get_preset(name: str) -> ModelConfig:
    """The config of preset ``name``; raises ``KeyError`` listing the known presets."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r} (known: {', '.join(sorted(PRESETS))})") from None


def switched_off(config: ModelConfig, names: Iterable[str]) -> ModelConfig:
    """A copy of ``config`` with the components ``names`` off too (fields of
    :class:`~sdgdepth_cli.model.ablation.Ablation`); ValueError naming an unknown one."""
    return replace(config, ablation=config.ablation.without(names))


_NESTED: dict[str, type] = {"prior": PriorConfig, "ablation": Ablation}
"""The fields of ModelConfig that hold a config of their own."""


def config_to_dict(config: ModelConfig) -> dict[str, Any]:
    """``config`` as plain data (dicts, lists, numbers, None), as a checkpoint stores it: it loads
    with ``weights_only`` and reads without this package's classes."""
    return {key: list(value) if isinstance(value, tuple) else value for key, value in asdict(config).items()}


def config_from_dict(data: Mapping[str, Any]) -> ModelConfig:
    """The :class:`ModelConfig` that :func:`config_to_dict` wrote. Fields it lacks take their
    defaults (a config saved before the field existed); unknown or invalid ones raise ValueError."""
    known = {f.name for f in fields(ModelConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown config field(s): {', '.join(unknown)}")
    values = {}
    try:
        for key, value in data.items():
            if key in _NESTED and isinstance(value, Mapping):
                value = _NESTED[key](**value)
            values[key] = tuple(value) if isinstance(value, list) else value
        return ModelConfig(**values)
    except TypeError as exc:  # an unknown field of a nested config
        raise ValueError(str(exc)) from None
