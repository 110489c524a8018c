"""Kernels of the linear-attention family (plain PyTorch; a fused numba kernel of the gated delta rule for small
heads on CPU; fla's Triton kernels on CUDA when importable).

One package per kernel, laid out as flash-linear-attention does: ``gated_delta_rule/`` and ``linear_attn/``,
each with ``chunk`` (chunked form), ``recurrent`` (token recurrence and acting step) and ``naive``
(the reference the tests compare with; ``lanav.ops.naive`` gathers the references).

Layout [B, T, H, D] for q, k, v; [B, T, H] for g, beta; states [B, H, K, V]; ``episode_start`` bool [B, T].
"""

from lanav.ops.backend import last_backend, last_op, set_cpu_kernel, set_force_torch
from lanav.ops.gated_delta_rule import chunk_gated_delta_rule, fused_recurrent_gated_delta_rule, gated_delta_step
from lanav.ops.linear_attn import chunk_linear_attn, fused_recurrent_linear_attn, linear_attn_step
from lanav.ops import naive

__all__ = [
    "chunk_gated_delta_rule", "fused_recurrent_gated_delta_rule", "gated_delta_step", "chunk_linear_attn",
    "fused_recurrent_linear_attn", "linear_attn_step",
    "naive", "last_backend", "last_op", "set_cpu_kernel", "set_force_torch",
]
