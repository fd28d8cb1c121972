"""Which torch device a process runs on: ``--device`` values checked against the GPUs visible here.

Kept below the model and the commands so that ``infer``, ``train`` and :func:`load_model`
resolve ``auto``/``cuda`` the same way, one GPU per ``torchrun`` process.
"""

from __future__ import annotations

import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.runtime.launch import LaunchContext


def resolve_device(device: str | torch.device = "auto", local_rank: int | None = None) -> torch.device:
    """``auto`` -> this process's GPU when CUDA is present, else the CPU; ``cuda`` -> ``cuda:local_rank``
    (by default ``torchrun``'s LOCAL_RANK, 0 for a single process); ``cpu`` and ``cuda:N`` as given."""
    if isinstance(device, torch.device):
        return device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda":
        if local_rank is None:
            try:
                local_rank = LaunchContext.from_env().local_rank
            except ValueError as exc:
                raise InputError(None, f"torchrun environment: {exc}") from None
        device = f"cuda:{local_rank}"
    if device != "cpu" and not (device.startswith("cuda:") and device[5:].isdigit()):
        raise InputError(None, f"unknown device {device!r} (use auto, cpu, cuda or cuda:N)")
    resolved = torch.device(device)
    if resolved.type == "cuda":
        if not torch.cuda.is_available():
            raise InputError(None, f"device {device!r} requested but CUDA is not available")
        if resolved.index >= torch.cuda.device_count():
            raise InputError(None, f"device {device!r} requested but only {torch.cuda.device_count()} GPU(s) are visible")
    return resolved
