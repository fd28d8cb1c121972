"""Small building blocks shared by the 2D and 3D parts of the network."""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.tracing import exporting

FEATURE_LAYOUT = torch.channels_last
"""In inference, 2D encoders run channels-last inside (oneDNN's native layout, faster on the
CPU) and hand contiguous maps to the rest of the network."""


def inference_layout(x: torch.Tensor, training: bool, memory_format: torch.memory_format) -> torch.Tensor:
    """``x`` in ``memory_format`` for inference; unchanged in training, where the default layout's
    batch-norm statistics reproduce the published network's training numerics (its fixture).

    A one-channel map fits both layouts' strides, and oneDNN then writes contiguous outputs (the
    hint pyramid ran its whole encoder-decoder so, slower): it gets channels-last
    strides explicitly.
    """
    if training:
        return x
    if x.shape[1] == 1:
        return torch.empty_like(x, memory_format=memory_format).copy_(x)
    return x.contiguous(memory_format=memory_format)


def _fast_cpu_path(x: torch.Tensor) -> bool:
    """oneDNN convolution applies: float32 on the CPU outside autocast (which picks its own kernels)
    and outside an export (ONNX and TorchScript know PyTorch's convolution, not oneDNN's)."""
    return (x.device.type == "cpu" and x.dtype == torch.float32 and not torch.is_autocast_enabled("cpu")
            and not exporting())


class Conv3d(nn.Conv3d):
    """``nn.Conv3d`` that always takes oneDNN on the CPU.

    PyTorch's dispatcher sends 3D convolutions whose N*C*D*H is small (wide, flat volumes such as
    ours) to its slow reference kernel, several times slower; the arithmetic is the same. In
    training, a 1x1x1 kernel on a contiguous volume keeps PyTorch's own path (the published
    network's numerics, which its fixture checks). In inference every volume reaches these layers
    channels-last, oneDNN's own layout (the cost volumes are built so, and the transposed
    convolutions hand theirs on so).
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if exporting() and self.bias is None and self.padding_mode == "zeros":
            # A zero bias spelled out: the ONNX exporter's own stand-in for a missing one has the
            # wrong shape until its graph optimiser folds it, which takes minutes.
            return F.conv3d(x, self.weight, x.new_zeros(self.out_channels), self.stride, self.padding, self.dilation,
                            self.groups)
        published = self.training and self.kernel_size == (1, 1, 1) and x.is_contiguous()
        if not _fast_cpu_path(x) or self.padding_mode != "zeros" or published:
            return super().forward(x)
        if self._by_depth_planes(x):
            return self._one_channel_by_planes(x)
        return torch.mkldnn_convolution(x, self.weight, self.bias, self.padding, self.stride, self.dilation, self.groups)

    def _by_depth_planes(self, x: torch.Tensor) -> bool:
        """One output channel, stride and dilation 1, in inference on a channels-last volume: oneDNN's
        3D kernel for it is bound by latency (16-18 GFLOP/s on the cost heads' volumes, AVX2 CPU)."""
        return (self.out_channels == 1 and self.groups == 1 and self.stride == (1, 1, 1) and self.dilation == (1, 1, 1)
                and not torch.is_grad_enabled() and x.is_contiguous(memory_format=torch.channels_last_3d))

    def _one_channel_by_planes(self, x: torch.Tensor) -> torch.Tensor:
        """The layer as one 2D convolution over every depth plane at once, one output plane per depth
        tap, then those planes summed at their depth offsets: the same products, faster on the cost
        heads (a channels-last volume is a batch of channels-last planes, so no copy)."""
        n, c, d, h, w = x.shape
        taps, pad = self.kernel_size[0], self.padding[0]
        planes = x.permute(0, 2, 1, 3, 4).reshape(n * d, c, h, w)
        per_tap = F.conv2d(planes, self.weight[0].transpose(0, 1), None, 1, self.padding[1:])
        per_tap = per_tap.view(n, d, taps, *per_tap.shape[-2:])
        depth = d + 2 * pad - taps + 1
        out = per_tap.new_zeros(n, depth, *per_tap.shape[-2:])
        for tap in range(taps):  # output plane o reads input plane o + tap - pad
            first, last = max(0, pad - tap), min(depth, d + pad - tap)
            out[:, first:last] += per_tap[:, first + tap - pad : last + tap - pad, tap]
        if self.bias is not None:
            out += self.bias
        return out.unsqueeze(1)

    def add_into(self, into: torch.Tensor, x: torch.Tensor, relu: bool) -> torch.Tensor:
        """``into + self(x)``, then ReLU if ``relu``, written into ``into`` (a fresh layer output that
        nothing else reads).

        Without autograd on the CPU fast path this is one oneDNN call that adds the convolution into
        ``into`` and applies the ReLU on its way out, instead of writing the convolution's output and
        reading it back twice, which the hourglasses' 1x1x1 shortcuts pay for several times over
        (``docs/lab/benchmarks-log.md``).
        """
        fused = (not torch.is_grad_enabled() and _fast_cpu_path(x) and self.padding_mode == "zeros"
                 and into.dtype == x.dtype and into.is_contiguous(memory_format=torch.channels_last_3d)
                 and x.is_contiguous(memory_format=torch.channels_last_3d))
        if not fused:
            out = into.add_(self(x))
            return torch.relu_(out) if relu else out
        return torch.ops.mkldnn._convolution_pointwise_.binary(
            into, x, self.weight, self.bias, list(self.padding), list(self.stride), list(self.dilation), self.groups,
            "add", None, "relu" if relu else None, [], None)


# Per output parity of a stride-2, kernel-3, padding-1 transposed convolution: which kernel taps
# reach it, in input order (even outputs: tap 1 at the same input; odd: tap 2 here, tap 0 at the next).
_PARITY_TAPS = ((1,), (2, 0))


class ConvTranspose3d(nn.ConvTranspose3d):
    """``nn.ConvTranspose3d`` on oneDNN, instead of PyTorch's slow reference kernel for transposed 3D
    convolution on the CPU. Same sums, in another order.

    Without autograd (inference) it is oneDNN's own transposed convolution on a channels-last
    volume, with a channels-last result (the next oneDNN convolution's own layout; converting it back
    to contiguous would cost the gain; ``benchmarks/bench_kernels.py`` times both). That operator has no
    gradient, so with autograd the layer (kernel 3, stride 2, padding 1, output padding 1, the
    network's; others take PyTorch's kernel) runs as eight ordinary oneDNN convolutions, one per
    output parity.
    """

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        if not _fast_cpu_path(x) or output_size is not None:
            return super().forward(x)
        if not torch.is_grad_enabled():  # any kernel, stride and grouping
            return torch.ops.mkldnn._convolution_transpose_pointwise(
                x.contiguous(memory_format=torch.channels_last_3d), self.weight, self.bias, list(self.padding),
                list(self.output_padding), list(self.stride), list(self.dilation), self.groups, "none", [], "")
        parity_shaped = (self.kernel_size == (3, 3, 3) and self.stride == (2, 2, 2) and self.padding == (1, 1, 1)
                         and self.output_padding == (1, 1, 1) and self.groups == 1 and self.dilation == (1, 1, 1))
        return self._by_parity(x) if parity_shaped else super().forward(x)

    def _by_parity(self, x: torch.Tensor) -> torch.Tensor:
        """The layer as eight convolutions, one per output parity, each written to its own cells."""
        b, _, d, h, w = x.shape
        out = x.new_empty(b, self.out_channels, 2 * d, 2 * h, 2 * w)
        weight = self.weight.transpose(0, 1)  # (Cout, Cin, 3, 3, 3)
        for parity in itertools.product((0, 1), repeat=3):
            taps = [_PARITY_TAPS[p] for p in parity]
            kernel = weight[:, :, list(taps[0])][:, :, :, list(taps[1])][:, :, :, :, list(taps[2])].contiguous()
            padded = F.pad(x, (0, parity[2], 0, parity[1], 0, parity[0]))
            part = torch.mkldnn_convolution(padded, kernel, self.bias, (0, 0, 0), (1, 1, 1), (1, 1, 1), 1)
            out[:, :, parity[0]::2, parity[1]::2, parity[2]::2] = part
        return out


def conv_bn(in_ch: int, out_ch: int, kernel: int, stride: int = 1, pad: int = 1, dims: int = 2) -> nn.Sequential:
    """Convolution without bias followed by batch norm (2D or 3D)."""
    conv = nn.Conv2d if dims == 2 else Conv3d
    norm = nn.BatchNorm2d if dims == 2 else nn.BatchNorm3d
    return nn.Sequential(conv(in_ch, out_ch, kernel, stride, pad, bias=False), norm(out_ch))


def conv_bn_relu(in_ch: int, out_ch: int, kernel: int = 3, stride: int = 1, pad: int = 1, dims: int = 2) -> nn.Sequential:
    """:func:`conv_bn` then ReLU."""
    return nn.Sequential(conv_bn(in_ch, out_ch, kernel, stride, pad, dims), nn.ReLU(inplace=True))


def deconv_bn(in_ch: int, out_ch: int) -> nn.Sequential:
    """3D transposed convolution that doubles D, H and W exactly, then batch norm."""
    return nn.Sequential(
        ConvTranspose3d(in_ch, out_ch, 3, stride=2, padding=1, output_padding=1, bias=False),
        nn.BatchNorm3d(out_ch),
    )


class ConvBnAct(nn.Module):
    """2D convolution (or transposed convolution), batch norm, optional ReLU."""

    CONV_NORM_PAIRS = (("conv", "bn"),)

    def __init__(self, in_ch: int, out_ch: int, kernel: int, stride: int = 1, pad: int = 1,
                 transposed: bool = False, relu: bool = True) -> None:
        super().__init__()
        conv = nn.ConvTranspose2d if transposed else nn.Conv2d
        self.conv = conv(in_ch, out_ch, kernel, stride, pad, bias=False)
        self.bn = nn.BatchNorm2d(out_ch)
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.bn(self.conv(x))
        return torch.relu(x) if self.relu else x


def is_same_3x3(conv: nn.Module) -> bool:
    """A plain 3x3 ``nn.Conv2d`` that keeps the size: stride, dilation and groups 1, zero padding 1."""
    return isinstance(conv, nn.Conv2d) and (
        conv.kernel_size, conv.stride, conv.padding, conv.dilation, conv.groups, conv.padding_mode
    ) == ((3, 3), (1, 1), (1, 1), (1, 1), 1, "zeros")


def conv_bilinear_downsampled(conv: nn.Conv2d, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``F.interpolate(conv(x), size, mode="bilinear", align_corners=False)``, evaluated at ``size`` only.

    Where ``x`` is exactly ``s`` times ``size`` (an integer ``s >= 2``) and ``conv`` is a 3x3 "same"
    convolution, the resampling reads one pixel of ``conv(x)`` per output (odd ``s``) or the mean of a
    2x2 block (even ``s``): both linear, so they fold into the kernel, and one stride-``s``
    convolution computes the result with ``s^2`` times less work (the guide encodings of the fusion
    and of DDC run at full resolution otherwise). Same sums in another order; other cases resample.
    """
    h, w = x.shape[-2:]
    if (h, w) == tuple(size):
        return conv(x)
    s = h // size[0]
    if not is_same_3x3(conv) or s < 2 or (h, w) != (s * size[0], s * size[1]):
        return F.interpolate(conv(x), size, mode="bilinear", align_corners=False)
    # Output i reads conv(x) at row s*i + (s - 1) / 2 (odd s), or the two rows around it (even s);
    # the first row of x it needs is that minus the kernel's padding of 1.
    weight, first = conv.weight, (s - 1) // 2 - 1
    if s % 2 == 0:  # the 2x2 mean of neighbouring outputs: the kernel spread over a 4x4 footprint
        weight = sum(F.pad(weight, (left, 1 - left, top, 1 - top)) for top in (0, 1) for left in (0, 1)) / 4
        first = s // 2 - 2
    if first < 0:  # s = 2: one row and column of zero padding on each side, as conv(x) had
        return F.conv2d(x, weight, conv.bias, stride=s, padding=-first)
    return F.conv2d(x[..., first:, first:], weight, conv.bias, stride=s)


class ScaleFuse(nn.Module):
    """Change resolution by 2 (strided conv down, or transposed conv up), concatenate a skip, fuse."""

    def __init__(self, in_ch: int, out_ch: int, upsample: bool) -> None:
        super().__init__()
        self.conv1 = ConvBnAct(in_ch, out_ch, 4 if upsample else 3, stride=2, pad=1, transposed=upsample)
        self.conv2 = ConvBnAct(2 * out_ch, out_ch, 3)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = self.conv1(x)
        if x.shape != skip.shape:
            raise ValueError(f"resolution mismatch {tuple(x.shape)} vs skip {tuple(skip.shape)}")
        return self.conv2(torch.cat((x, skip), dim=1))


class ResidualBlock(nn.Module):
    """Two 3x3 conv+BN with an identity (or 1x1 projected) shortcut and no final activation."""

    def __init__(self, in_ch: int, out_ch: int, stride: int) -> None:
        super().__init__()
        self.conv1 = conv_bn_relu(in_ch, out_ch, 3, stride, 1)
        self.conv2 = conv_bn(out_ch, out_ch, 3, 1, 1)
        self.downsample = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), nn.BatchNorm2d(out_ch))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shortcut = x if self.downsample is None else self.downsample(x)
        return self.conv2(self.conv1(x)) + shortcut
