"""Process setup shared by the training stages: threads, seeds, and DDP through `torchrun`.

Single process by default. Under `torchrun --nproc_per_node N` (env WORLD_SIZE > 1) each stage
joins a process group (gloo on CPU, nccl on CUDA), wraps its nets in DistributedDataParallel,
draws its own batches from a rank-offset seed, and only rank 0 writes files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist


@dataclass
class Proc:
    rank: int
    world: int
    device: torch.device

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup(threads: int, seed: int, device: str = "auto") -> Proc:
    """Join the process group if launched by torchrun; fix thread count and seeds."""
    if threads > 0:
        torch.set_num_threads(threads)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    dev = torch.device(device)
    if world > 1 and not dist.is_initialized():
        if dev.type == "cuda":
            local = int(os.environ.get("LOCAL_RANK", "0"))
            torch.cuda.set_device(local)
            dev = torch.device("cuda", local)
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    torch.manual_seed(seed + rank)
    np.random.seed((seed + rank) % 2**32)
    return Proc(rank=rank, world=world, device=dev)


def wrap(module: torch.nn.Module, proc: Proc) -> torch.nn.Module:
    """DDP-wrap for multi-process runs; identity otherwise."""
    module = module.to(proc.device)
    if proc.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        return DistributedDataParallel(module, device_ids=[proc.device.index] if proc.device.type == "cuda" else None)
    return module


def unwrap(module: torch.nn.Module) -> torch.nn.Module:
    return module.module if hasattr(module, "module") else module


def barrier(proc: Proc) -> None:
    if proc.world > 1:
        dist.barrier()


def agree(flag: bool, proc: Proc) -> bool:
    """Rank 0's decision for every rank (e.g. early stopping), so all leave a loop together."""
    if proc.world == 1:
        return flag
    t = torch.tensor([int(flag)], device=proc.device)
    dist.broadcast(t, 0)
    return bool(t.item())


def teardown(proc: Proc) -> None:
    if proc.world > 1 and dist.is_initialized():
        dist.destroy_process_group()
