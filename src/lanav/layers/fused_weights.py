"""Concatenated parameters for the one-token acting step, cached while the parameters are unchanged.

At batch 1 a step is dominated by per-op overhead, so the mixers' ``step`` runs one matmul over the
concatenation of all input projections instead of one per projection. Concatenating every step would copy
the weights each time, so the result is cached on the owning module and rebuilt only when a source parameter
changes: the cache key is every source's (data_ptr, _version, dtype, device), so optimiser steps (in-place,
bumping _version), ``load_state_dict`` and ``.to()`` all invalidate it. Where autograd needs the parameters'
gradients the concatenation is recomputed each call (differentiable) and nothing is cached; so it is for
inference tensors (made under ``torch.inference_mode``, e.g. a policy copy in habitat-baselines' VER inference
worker, whose weights are overwritten in place): they keep no version counter a cache could check.
Under ``torch.compile`` (the acting step of ``lanav.policy.compiled``) the concatenation is part of the graph.
"""

from __future__ import annotations

from typing import Callable, Sequence

import torch
from torch import Tensor, nn


def cached(owner: nn.Module, name: str, sources: Sequence[Tensor], make: Callable[[], object]):
    """``make()`` (built from ``sources``), cached on ``owner`` under ``name`` until a source changes."""
    if torch.compiler.is_compiling():
        return make()   # traced into the compiled graph, which reads the parameters themselves each call
    if (torch.is_grad_enabled() and any(p.requires_grad for p in sources)) or any(p.is_inference() for p in sources):
        return make()
    key = tuple((p.data_ptr(), p._version, p.dtype, p.device) for p in sources)
    hit = owner.__dict__.get(name)
    if hit is not None and hit[0] == key:
        return hit[1]
    with torch.no_grad():
        value = make()
    owner.__dict__[name] = (key, value)  # a plain attribute: not a buffer, not in the state dict
    return value


def fused_linear(owner: nn.Module, name: str, linears: Sequence[nn.Linear]) -> tuple[Tensor, Tensor | None]:
    """(weight [sum out, in], bias [sum out] or None) of ``linears`` stacked along their outputs; a linear
    without bias contributes zeros where another has one."""
    params = [p for lin in linears for p in (lin.weight, lin.bias) if p is not None]

    def make():
        w = torch.cat([lin.weight for lin in linears], dim=0)
        if all(lin.bias is None for lin in linears):
            return w, None
        b = torch.cat([lin.bias if lin.bias is not None else lin.weight.new_zeros(lin.out_features)
                       for lin in linears])
        return w, b

    return cached(owner, name, params, make)
