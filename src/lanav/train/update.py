"""The gradient-step loop shared by DAgger and PPO: epochs x minibatches of whole env rows.

    stats = minibatch_updates(buffer, loss_fn, optimizer, epochs=1, num_minibatches=2, ...)

``loss_fn(rows, idx) -> (loss, parts)`` gets ``buffer.rows(idx)`` (every field [len(idx), T, ...])
and returns a scalar loss plus detached scalars to log. Between backward and the optimiser step,
``reduce_grads`` (DD-PPO) averages gradients over ranks, then the global grad norm is clipped.
Time spent in forward (loss_fn), backward and the optimiser is added to ``timings``.

The grad-norm clip and the optimisers (``Trainer.make_optimizer``) use torch's multi-tensor (foreach)
kernels: one call per step over all parameters instead of a Python loop over them. On the CPU torch
defaults to the loop; the foreach forms give bitwise the same parameters (tested) and take ~30 % less
time for the cpu preset's ~40 small tensors (measured: clip + Adam 2.2 -> 1.5 ms a step).
"""

from __future__ import annotations

import time
from typing import Callable

import torch
from torch import Tensor

FOREACH = True   # multi-tensor kernels for the clip and Adam (bitwise equal to the per-tensor loop)


def minibatch_updates(buffer, loss_fn: Callable[[dict, Tensor], tuple[Tensor, dict[str, Tensor]]],
                      optimizer: torch.optim.Optimizer, epochs: int, num_minibatches: int, max_grad_norm: float,
                      reduce_grads: Callable[[], None] | None = None, generator: torch.Generator | None = None,
                      timings: dict[str, float] | None = None) -> dict[str, float]:
    if epochs < 1 or num_minibatches < 1:
        raise ValueError(f"need epochs >= 1 and num_minibatches >= 1, got {epochs} and {num_minibatches}")
    N = buffer.num_envs
    if num_minibatches > N:
        raise ValueError(f"num_minibatches ({num_minibatches}) exceeds the number of env rows ({N})")
    params = [p for g in optimizer.param_groups for p in g["params"]]
    timings = timings if timings is not None else {}
    totals: dict[str, float] = {}
    count = 0
    for _ in range(epochs):
        perm = torch.randperm(N, generator=generator)
        for idx in perm.chunk(num_minibatches):
            t0 = time.perf_counter()
            loss, parts = loss_fn(buffer.rows(idx), idx)
            t1 = time.perf_counter()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            t2 = time.perf_counter()
            if reduce_grads is not None:
                reduce_grads()
            t3 = time.perf_counter()
            grad_norm = (torch.nn.utils.clip_grad_norm_(params, max_grad_norm, foreach=FOREACH) if max_grad_norm > 0
                         else None)
            optimizer.step()
            t4 = time.perf_counter()
            for k, dt in (("forward", t1 - t0), ("backward", t2 - t1), ("allreduce", t3 - t2), ("optimizer", t4 - t3)):
                timings[k] = timings.get(k, 0.0) + dt
            parts = dict(parts, loss=loss.detach())
            if grad_norm is not None:
                parts["grad_norm"] = grad_norm
            for k, v in parts.items():
                totals[k] = totals.get(k, 0.0) + float(v)
            count += 1
    return {k: v / count for k, v in totals.items()}
