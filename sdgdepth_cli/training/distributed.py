"""Training under ``torchrun``: the process group, each process's batches, agreement between processes."""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from sdgdepth_cli.runtime.devices import resolve_device
from sdgdepth_cli.runtime.launch import LaunchContext


def join_process_group(device: str) -> tuple[LaunchContext, torch.device]:
    """Initialise ``torch.distributed`` when started by ``torchrun`` (gloo on the CPU, nccl on GPUs)."""
    group = LaunchContext.from_env()
    resolved = resolve_device(device, group.local_rank)
    if group.world_size == 1:
        return group, resolved
    if resolved.type == "cuda":
        torch.cuda.set_device(resolved)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if resolved.type == "cuda" else "gloo")
    return group, resolved


def epoch_batches(n: int, batch_size: int, seed: int, epoch: int, group: LaunchContext) -> list[list[int]]:
    """This process's batches of frame indices in ``epoch``: a seeded permutation, repeated to
    fill whole batches for every process so that all processes take the same number of steps."""
    per_step = batch_size * group.world_size
    steps = max(1, math.ceil(n / per_step))
    order = np.random.default_rng([seed, epoch]).permutation(n)
    order = np.resize(order, steps * per_step)
    return [order[(s * group.world_size + group.rank) * batch_size:][:batch_size].tolist() for s in range(steps)]


def all_true(flag: bool, device: torch.device, group: LaunchContext) -> bool:
    """True when ``flag`` holds on every process (one all-reduce under torchrun)."""
    if group.world_size == 1:
        return flag
    value = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(value, op=dist.ReduceOp.MIN)
    return bool(value.item() > 0)


def share_buffers(network: nn.Module, group: LaunchContext) -> None:
    """Give every process rank 0's batch-norm statistics (those its checkpoint holds): DDP sends
    them at the start of each forward pass, which then updates them with the process's own batch."""
    if group.world_size > 1:
        for buffer in network.buffers():
            dist.broadcast(buffer, 0)
