"""Device choice and torch DDP set-up (``torchrun``: gloo on CPU, NCCL on GPU).

A process started by ``torchrun`` has ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK`` in its
environment; :func:`init_distributed` then joins the process group with the backend torch
recommends for the chosen device.  Without them the run is a single process.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from omnivo.nets.runtime import AUTO_DEVICE, resolve_device as nets_resolve_device

AUTO = AUTO_DEVICE
ENV_WORLD_SIZE = "WORLD_SIZE"
ENV_RANK = "RANK"
ENV_LOCAL_RANK = "LOCAL_RANK"


@dataclass(frozen=True)
class DistContext:
    """Where this process runs: its rank among ``world_size`` processes and its device."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def resolve_device(spec: str, local_rank: int = 0) -> torch.device:
    """``auto`` → the accelerator torch finds (one per local rank), else CPU; other strings as given."""
    return nets_resolve_device(spec, "train.device", local_rank)


def init_distributed(device_spec: str = AUTO) -> DistContext:
    """Join the torchrun process group when launched by torchrun; else a single-process context."""
    world = int(os.environ.get(ENV_WORLD_SIZE, "1"))
    rank = int(os.environ.get(ENV_RANK, "0"))
    local = int(os.environ.get(ENV_LOCAL_RANK, "0"))
    device = resolve_device(device_spec, local)
    if device.type != "cpu":
        torch.accelerator.set_device_index(device.index or 0)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend=dist.get_default_backend_for_device(device), rank=rank, world_size=world)
    return DistContext(rank, world, local, device)


def barrier(ctx: DistContext) -> None:
    if ctx.distributed:
        dist.barrier()


def mean_across(ctx: DistContext, values: dict[str, float]) -> dict[str, float]:
    """Average scalar values over the processes (identity for a single process)."""
    if not ctx.distributed or not values:
        return values
    t = torch.tensor(list(values.values()), dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t)
    return dict(zip(values, (t / ctx.world_size).tolist()))


def shutdown(ctx: DistContext) -> None:
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()
