"""DD-PPO-style data parallelism over torch.distributed: every rank steps its own envs, computes
gradients on its own rollout, and the ranks average gradients before each optimiser step, so the
weights stay identical (the initial weights are broadcast from rank 0).

    ctx = init_distributed()          # reads torchrun's RANK / WORLD_SIZE / LOCAL_RANK; no-op alone
    ctx.broadcast_module(policy)
    ... loss.backward(); ctx.allreduce_grads(params); optimizer.step()
    ctx.mean_scalars({"sr": ...})     # metrics averaged over ranks (weighted by counts if given)

Backend: gloo on CPU, NCCL when the rank has a CUDA device.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass
class DistContext:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def broadcast_module(self, module: torch.nn.Module) -> None:
        """Rank 0's parameters and buffers to every rank."""
        if not self.enabled:
            return
        with torch.no_grad():
            for t in list(module.parameters()) + list(module.buffers()):
                dist.broadcast(t.data, src=0)

    def allreduce_grads(self, params: list[torch.nn.Parameter]) -> None:
        """Average ``p.grad`` over ranks, in one flat buffer (a parameter without a gradient
        counts as zeros, so every rank reduces the same layout)."""
        if not self.enabled:
            return
        grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        flat /= self.world_size
        off = 0
        for p, g in zip(params, grads):
            n = g.numel()
            p.grad = flat[off:off + n].view_as(p).clone()
            off += n

    def sum_tensor(self, t: torch.Tensor) -> torch.Tensor:
        if self.enabled:
            t = t.clone()
            dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return t

    def mean_scalars(self, values: dict[str, float], keys: list[str] | None = None) -> dict[str, float]:
        """Mean over ranks of each value (ranks must pass the same keys; sorted for a fixed order)."""
        if not self.enabled:
            return dict(values)
        keys = sorted(keys if keys is not None else values)
        t = torch.tensor([float(values.get(k, 0.0)) for k in keys], dtype=torch.float64)
        t = self.sum_tensor(t) / self.world_size
        return dict(values, **{k: float(v) for k, v in zip(keys, t)})

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()

    def close(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.destroy_process_group()


def init_distributed(backend: str | None = None) -> DistContext:
    """Join the process group torchrun set up (env vars), or return a single-process context."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistContext()
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", rank))
    use_cuda = torch.cuda.is_available()
    if backend is None:
        backend = "nccl" if use_cuda else "gloo"
    device = torch.device("cuda", local_rank) if use_cuda and backend == "nccl" else torch.device("cpu")
    if use_cuda and device.type == "cuda":
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, rank=rank, world_size=world)
    return DistContext(rank=rank, world_size=world, local_rank=local_rank, device=device)
