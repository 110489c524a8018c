"""Calling fla's Triton gated-delta-rule kernels (CUDA only) with lanav's episode-start convention.

Episode starts become fla's packed varlen form: the B rows are flattened into one sequence of B*T tokens
and cut at every row boundary and every start (``segments.starts_to_cu_seqlens``). A row's first segment
gets that row's initial state unless the row starts an episode at t = 0; every other segment starts from
zero. The row's final state is the final state of its last segment. Outputs are reshaped back to [B, T].
"""

from __future__ import annotations

import torch
from torch import Tensor

from lanav.ops import backend
from lanav.ops.segments import starts_to_cu_seqlens


def _pack(q, k, v, g, beta, initial_state, episode_start):
    B, T, H, K = q.shape
    V = v.shape[-1]
    cu, first_of_row, last_of_row = starts_to_cu_seqlens(episode_start, B, T)
    flat = lambda x: x.reshape(1, B * T, *x.shape[2:])  # noqa: E731
    if g is None:  # DeltaNet: no decay
        g = torch.zeros(B, T, H, dtype=torch.float32, device=q.device)
    h0 = None
    if initial_state is not None:
        zero = initial_state.new_zeros(1, H, K, V)
        h0 = torch.cat([zero, initial_state])[first_of_row + 1]
        h0 = h0.to(torch.promote_types(h0.dtype, torch.float32))
    return (flat(q), flat(k), flat(v), flat(g), flat(beta)), h0, cu, last_of_row


def _run(fn, q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start, **kw):
    if cu_seqlens is not None or episode_start is None:
        # Already fla's convention (packed varlen), or no starts: fla handles per-row initial states natively.
        g = torch.zeros(q.shape[:3], dtype=torch.float32, device=q.device) if g is None else g
        return fn(q, k, v, g, beta, scale=scale, initial_state=initial_state,
                  output_final_state=output_final_state, cu_seqlens=cu_seqlens, **kw)
    B, T = q.shape[:2]
    (qf, kf, vf, gf, bf), h0, cu, last_of_row = _pack(q, k, v, g, beta, initial_state, episode_start)
    o, ht = fn(qf, kf, vf, gf, bf, scale=scale, initial_state=h0, output_final_state=output_final_state,
               cu_seqlens=cu, **kw)
    o = o.reshape(B, T, *o.shape[2:])
    return o, (ht[last_of_row] if output_final_state else None)


def fla_chunk(q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start,
              chunk_size) -> tuple[Tensor, Tensor | None]:
    chunk_fn, _ = backend.fla_gated_delta_rule()
    kw = {"chunk_size": chunk_size} if chunk_size in (16, 32, 64) else {}
    return _run(chunk_fn, q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start, **kw)


def fla_recurrent(q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start
                  ) -> tuple[Tensor, Tensor | None]:
    _, rec_fn = backend.fla_gated_delta_rule()
    return _run(rec_fn, q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start)
