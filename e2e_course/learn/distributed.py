"""Training on several processes or GPUs with ``torchrun`` (notebook 03's last section).

``torchrun --standalone --nproc-per-node N -m e2e_course train ...`` starts N copies of the same
command; torchrun sets ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK`` and each copy joins the group
(gloo on CPUs, NCCL on GPUs). The model is wrapped in DistributedDataParallel, every process
draws the same global batches and takes its share of each (:class:`~e2e_course.data.loader.RankBatches`),
so the gradients averaged over processes are those of the whole batch; the losses are summed
over processes on the device the group's backend reduces (:func:`reduction_device`: NCCL reduces
only CUDA tensors). Only rank 0 writes (checkpoints, history, the feature cache); the others
wait for it.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import timedelta

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

JOIN_TIMEOUT = timedelta(minutes=3)      # a process that never joins: an error, not a hang
BACKEND_FOR = {"cuda": "nccl"}           # any other device: gloo


@dataclass(frozen=True)
class Context:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1


def context() -> Context:
    """This process's place in the run, from torchrun's environment (one process without it)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return Context(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def start(ctx: Context, device: torch.device) -> torch.device:
    """Join the process group; on CUDA each process takes the GPU of its local rank."""
    if not ctx.distributed:
        return device
    if device.type == "cuda":
        device = torch.device("cuda", ctx.local_rank)
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group(BACKEND_FOR.get(device.type, "gloo"), timeout=JOIN_TIMEOUT)
    return device


def stop(ctx: Context) -> None:
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()


def barrier(ctx: Context) -> None:
    if ctx.distributed:
        dist.barrier()


def reduction_device(ctx: Context, device) -> torch.device:
    """Where metric tensors are all-reduced: NCCL reduces CUDA tensors only (on the process's GPU),
    gloo reduces CPU tensors. The group's own backend decides once it is joined; before (or in one
    process) the backend :func:`start` would pick for ``device``."""
    device = torch.device(device)
    joined = ctx.distributed and dist.is_available() and dist.is_initialized()
    backend = dist.get_backend() if joined else BACKEND_FOR.get(device.type, "gloo")
    return device if backend == "nccl" else torch.device("cpu")


def sum_all(values, ctx: Context, device) -> list[float]:
    """``values`` summed over every process (the same list comes back on each)."""
    t = torch.tensor([float(v) for v in values], dtype=torch.float64, device=device)
    if ctx.distributed:
        dist.all_reduce(t)
    return t.tolist()


def wrap(module, ctx: Context, device):
    """The module as the processes train it: DistributedDataParallel in a distributed run."""
    if not ctx.distributed:
        return module
    return DistributedDataParallel(module, device_ids=[device.index] if device.type == "cuda" else None)


def all_finite(value: torch.Tensor, ctx: Context) -> bool:
    """True when ``value`` is finite in every process, so all of them stop at the same step."""
    ok = torch.isfinite(value.detach()).all().to(torch.int32).reshape(1)
    if ctx.distributed:
        dist.all_reduce(ok, op=dist.ReduceOp.MIN)
    return bool(ok.item())
