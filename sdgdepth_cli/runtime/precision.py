"""The arithmetic precisions of ``predict``, ``infer`` and ``train``, named once for all of them.

- ``fp32``: IEEE single precision. On CUDA, TF32 is switched off for the call: PyTorch allows it
  by default for cuDNN convolutions, which on Ampere and newer GPUs keeps 10 mantissa bits.
- ``tf32``: fp32 tensors with TF32 convolutions and matrix products where the GPU has them
  (Ampere and newer); elsewhere, the CPU included, the same as fp32.
- ``bf16``, ``fp16``: autocast to bfloat16 / float16; what autocast keeps in fp32 runs as ``fp32``.

This module names them without importing torch (``sdgdepth --help`` stays fast); the scopes
import it when they are entered.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

PRECISIONS = ("fp32", "tf32", "bf16", "fp16")
AUTO = "auto"
"""``infer --precision auto``: bf16 where it is faster than fp32 and close to it, else fp32
(:mod:`sdgdepth_cli.inference.auto_precision`)."""
_AUTOCAST_DTYPES = {"bf16": "bfloat16", "fp16": "float16"}


def check_precision(precision: str) -> str:
    """``precision`` itself when it is one of :data:`PRECISIONS`; ValueError naming the choices otherwise."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    return precision


_ONEDNN_PROBES = {"bf16": "_is_mkldnn_bf16_supported", "fp16": "_is_mkldnn_fp16_supported"}


def has_native_kernels(device_type: str, precision: str) -> bool:
    """Whether ``precision`` runs on kernels of its own on ``device_type``. On a CPU without them
    (oneDNN's bf16 and fp16 need AVX-512) autocast falls back to reference kernels far
    slower than fp32 (``benchmarks/bench_model.py`` times them).
    True for fp32, tf32 and other devices (a missing GPU kernel shows when it runs)."""
    import torch

    check_precision(precision)
    if device_type != "cpu" or precision not in _ONEDNN_PROBES:
        return True
    try:
        return bool(getattr(torch.ops.mkldnn, _ONEDNN_PROBES[precision])())
    except (AttributeError, RuntimeError):  # a build without oneDNN's probe: let the timing decide
        return True


@contextlib.contextmanager
def fp32_arithmetic(precision: str) -> Iterator[None]:
    """Allow TF32 in CUDA's fp32 convolutions and matrix products only for ``tf32``, within the
    block; the previous settings are restored afterwards."""
    import torch

    check_precision(precision)
    backends = (torch.backends.cudnn.conv, torch.backends.cudnn.rnn, torch.backends.cuda.matmul)
    saved = [backend.fp32_precision for backend in backends]
    try:
        for backend in backends:  # conv and rnn alike, or PyTorch's legacy allow_tf32 getter refuses to answer
            backend.fp32_precision = "tf32" if precision == "tf32" else "ieee"
        yield
    finally:
        for backend, value in zip(backends, saved):
            backend.fp32_precision = value


def autocast(device_type: str, precision: str) -> contextlib.AbstractContextManager[object]:
    """Autocast to bf16 / fp16 on ``device_type`` (``"cpu"``, ``"cuda"``); nothing for fp32 and tf32."""
    import torch

    check_precision(precision)
    if precision not in _AUTOCAST_DTYPES:
        return contextlib.nullcontext()
    return torch.autocast(device_type, dtype=getattr(torch, _AUTOCAST_DTYPES[precision]))


@contextlib.contextmanager
def precision_scope(device_type: str, precision: str) -> Iterator[None]:
    """A forward pass in ``precision``: :func:`fp32_arithmetic` and :func:`autocast` together."""
    with fp32_arithmetic(precision), autocast(device_type, precision):
        yield
