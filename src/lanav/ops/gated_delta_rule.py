"""The (gated) delta rule: chunked form (training) and token recurrence (acting), episode starts included.

Recurrence per head (S is K x V; q scaled by ``scale``), paper S1 eq. gdn-recurrence / Sec. WSLA:
    S <- 0 where episode_start[t];  S <- exp(g_t) S;  u_t = beta_t (v_t - S^T k_t);  S <- S + k_t u_t^T;
    o_t = S^T q_t.
``g`` is the log decay (<= 0); ``g=None`` means no decay (DeltaNet).

Chunked form (chunk C; N chunks; per chunk, all chunks at once in batched matmuls):
    G = inclusive cumsum of g in the chunk; seg_i = starts in the chunk up to and including i;
    M_ij = [seg_i == seg_j] (same episode segment); f_i = [seg_i == 0] (token sees the entering state);
    l_j = [seg_j == seg_last] (token reaches the leaving state); c = [no start in chunk].
    D_ij = exp(G_i - G_j) for j <= i and M_ij, else 0 (masked in log space before exp: no inf).
    A = strict_lower(diag(beta) K K^T * D);  [U | W] = (I + A)^-1 [beta V | beta K exp(G) f]   (UT transform;
        the unit-lower inverse by batched block recursion, ``tri_inverse``)
    P = (Q K^T) * D;  Kd = K exp(G_last - G) l
Then the only sequential part, two matmuls per chunk (S_n = state entering chunk n):
    V'_n = U_n - W_n S_n;   S_{n+1} = c exp(G_last) S_n + Kd_n^T V'_n
and, for every chunk at once after the loop, O = (Q exp(G) f) S_n + P V'_n. T is padded to a multiple of C with beta = 0,
g = 0, k = q = v = 0 (padding changes nothing). Gates, decays and the state are computed in float32
(float64 stays float64); the output is cast back to the input dtype.

On CUDA with fla importable both functions call fla's Triton kernels instead (see ``fla_glue``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lanav.ops import backend
from lanav.ops.checks import check_gate, check_qkv, check_state
from lanav.ops.segments import (ChunkSegments, check_cu_seqlens, check_episode_start, chunk_segments, pack_cu_seqlens,
                                pad_time, unpack_cu_seqlens)
from lanav.ops.tri_inverse import unit_lower_inverse


def _work_dtype(x: Tensor) -> torch.dtype:
    return torch.promote_types(x.dtype, torch.float32)


def _validate(q, k, v, g, beta, initial_state, episode_start, cu_seqlens):
    B, T, H, K, V = check_qkv(q, k, v)
    check_gate(g, "g", B, T, H, optional=True)
    check_gate(beta, "beta", B, T, H, optional=False)
    if cu_seqlens is not None:
        if episode_start is not None:
            raise ValueError("pass either cu_seqlens (packed sequences) or episode_start, not both")
        cu = check_cu_seqlens(cu_seqlens, B, T)
        check_state(initial_state, (cu.numel() - 1, H, K, V))
        return B, T, H, K, V, cu, None
    check_state(initial_state, (B, H, K, V))
    return B, T, H, K, V, None, check_episode_start(episode_start, B, T, q.device)


def _via_unpacked(fn, q, k, v, g, beta, cu, kwargs):
    """Run ``fn`` on the packed sequences of ``cu`` as a right-padded batch, then pack the outputs again."""
    up = lambda x: None if x is None else unpack_cu_seqlens(x, cu)  # noqa: E731
    o, s = fn(up(q), up(k), up(v), up(g), up(beta), **kwargs)
    return pack_cu_seqlens(o, cu), s


def chunk_gated_delta_rule(q: Tensor, k: Tensor, v: Tensor, g: Tensor | None, beta: Tensor, scale: float | None = None,
                           initial_state: Tensor | None = None, output_final_state: bool = False,
                           cu_seqlens: Tensor | None = None, episode_start: Tensor | None = None,
                           chunk_size: int = 64) -> tuple[Tensor, Tensor | None]:
    """Chunked gated delta rule.

    Args:
        q, k: [B, T, H, K]; v: [B, T, H, V]; g: [B, T, H] log decay (<= 0) or None (no decay);
        beta: [B, T, H] write strength in (0, 1]; scale: query scale (default K ** -0.5);
        initial_state: [B, H, K, V] (or [N, H, K, V] with cu_seqlens);
        cu_seqlens: long [N + 1] offsets of N sequences packed in a batch of 1 (fla's varlen convention);
        episode_start: bool [B, T], True = the state is zero before that token;
        chunk_size: 16, 32, 64 (any positive int works on the PyTorch path).
    Returns:
        o [B, T, H, V] in q's dtype; final state [B, H, K, V] (float32, or float64 for float64 inputs) if
        ``output_final_state`` else None.
    """
    B, T, H, K, V, cu, episode_start = _validate(q, k, v, g, beta, initial_state, episode_start, cu_seqlens)
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
    if backend.use_fla(q, k, v):
        from lanav.ops.fla_glue import fla_chunk
        backend.record("chunk_gated_delta_rule", backend.FLA)
        return fla_chunk(q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start,
                         chunk_size)
    backend.record("chunk_gated_delta_rule", backend.TORCH)
    if cu is not None:
        o, s = _via_unpacked(_chunk_torch, q, k, v, g, beta, cu,
                             dict(scale=scale, initial_state=initial_state, episode_start=None, chunk_size=chunk_size))
    else:
        o, s = _chunk_torch(q, k, v, g, beta, scale=scale, initial_state=initial_state, episode_start=episode_start,
                            chunk_size=chunk_size)
    return o, (s if output_final_state else None)


def _chunk_torch(q, k, v, g, beta, scale, initial_state, episode_start, chunk_size):
    B, T, H, K = q.shape
    V = v.shape[-1]
    out_dtype, dt = q.dtype, _work_dtype(q)
    scale = K ** -0.5 if scale is None else float(scale)
    # Short calls (e.g. a few acting tokens) need no full chunk: the result does not depend on C, only the padding.
    C = min(chunk_size, 1 << max(T - 1, 0).bit_length())
    N = -(-T // C)
    pad = N * C - T

    # Layout chunk-major, [N, B, H, C, ...], contiguous: a chunk's slice is a contiguous view (no copies in the
    # loop's matmuls) and ``unbind(0)``'s backward is one stack.
    def heads(x: Tensor, d: int) -> Tensor:  # [B, T, H, d] -> [N, B, H, C, d] in the work dtype
        return pad_time(x.to(dt), pad).view(B, N, C, H, d).permute(1, 0, 3, 2, 4).contiguous()

    def gate(x: Tensor | None) -> Tensor:  # [B, T, H] -> [N, B, H, C]
        if x is None:
            return torch.zeros(N, B, H, C, dtype=dt, device=q.device)
        return pad_time(x.to(dt), pad).view(B, N, C, H).permute(1, 0, 3, 2)

    qc, kc, vc = heads(q, K) * scale, heads(k, K), heads(v, V)
    gc, bc = gate(g), gate(beta)
    G = gc.cumsum(-1)  # [N, B, H, C]

    seg: ChunkSegments | None = None
    if episode_start is not None and bool(episode_start.any()):
        seg = chunk_segments(pad_time(episode_start, pad, False), C)
        # [B, N, ...] -> [N, B, 1, ...] (broadcast over heads)
        seg = ChunkSegments(*(x.transpose(0, 1).unsqueeze(2) for x in (seg.same, seg.first, seg.last, seg.carry)))
    causal = torch.ones(C, C, dtype=torch.bool, device=q.device).tril()
    valid = causal if seg is None else (seg.same & causal)  # [C, C] or [N, B, 1, C, C]
    D = torch.exp((G.unsqueeze(-1) - G.unsqueeze(-2)).masked_fill(~valid, float("-inf")))  # [N, B, H, C, C]
    strict = torch.ones(C, C, dtype=torch.bool, device=q.device).tril(-1)

    kk = kc @ kc.transpose(-1, -2)
    A = (bc.unsqueeze(-1) * kk * D).masked_fill(~strict, 0.0)
    eG = torch.exp(G)
    eG_f = eG if seg is None else eG * seg.first
    rhs = torch.cat([bc.unsqueeze(-1) * vc, (bc * eG_f).unsqueeze(-1) * kc], dim=-1)
    U, W = (unit_lower_inverse(A) @ rhs).split([V, K], dim=-1)  # (I + A)^-1 [beta V | beta K exp(G) f]

    P = (qc @ kc.transpose(-1, -2)) * D  # [N, B, H, C, C]
    Qg = qc * eG_f.unsqueeze(-1)  # queries that read the entering state
    G_last = G[..., -1:]
    kd_w = torch.exp(G_last - G)
    if seg is not None:
        kd_w = kd_w * seg.last
    Kd_t = (kc * kd_w.unsqueeze(-1)).transpose(-1, -2)  # [N, B, H, K, C]: keys that reach the leaving state
    carry = torch.exp(G_last).unsqueeze(-1)  # [N, B, H, 1, 1]
    if seg is not None:
        carry = carry * seg.carry[..., None, None]

    S = (torch.zeros(B, H, K, V, dtype=dt, device=q.device) if initial_state is None
         else initial_state.to(device=q.device, dtype=dt))
    U_n, W_n, Kd_n, carry_n = U.unbind(0), W.unbind(0), Kd_t.unbind(0), carry.unbind(0)
    states, v_new = [], []
    for n in range(N):  # the only sequential part: two matmuls per chunk
        states.append(S)
        vn = U_n[n] - W_n[n] @ S  # V' [B, H, C, V]
        v_new.append(vn)
        S = carry_n[n] * S + Kd_n[n] @ vn
    o = Qg @ torch.stack(states) + P @ torch.stack(v_new)  # [N, B, H, C, V], all chunks at once
    o = o.permute(1, 0, 3, 2, 4).reshape(B, N * C, H, V)[:, :T]
    return o.to(out_dtype), S


def fused_recurrent_gated_delta_rule(q: Tensor, k: Tensor, v: Tensor, g: Tensor | None, beta: Tensor,
                                     scale: float | None = None, initial_state: Tensor | None = None,
                                     output_final_state: bool = False, cu_seqlens: Tensor | None = None,
                                     episode_start: Tensor | None = None) -> tuple[Tensor, Tensor | None]:
    """The token recurrence (one-token acting steps, and the slow reference form). Same arguments and
    returns as :func:`chunk_gated_delta_rule` (no chunk size)."""
    B, T, H, K, V, cu, episode_start = _validate(q, k, v, g, beta, initial_state, episode_start, cu_seqlens)
    if backend.use_fla(q, k, v):
        from lanav.ops.fla_glue import fla_recurrent
        backend.record("fused_recurrent_gated_delta_rule", backend.FLA)
        return fla_recurrent(q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start)
    backend.record("fused_recurrent_gated_delta_rule", backend.TORCH)
    if cu is not None:
        o, s = _via_unpacked(_recurrent_torch, q, k, v, g, beta, cu,
                             dict(scale=scale, initial_state=initial_state, episode_start=None))
    else:
        o, s = _recurrent_torch(q, k, v, g, beta, scale=scale, initial_state=initial_state,
                                episode_start=episode_start)
    return o, (s if output_final_state else None)


def _recurrent_torch(q, k, v, g, beta, scale, initial_state, episode_start):
    B, T, H, K = q.shape
    V = v.shape[-1]
    out_dtype, dt = q.dtype, _work_dtype(q)
    scale = K ** -0.5 if scale is None else float(scale)
    S = (torch.zeros(B, H, K, V, dtype=dt, device=q.device) if initial_state is None
         else initial_state.to(device=q.device, dtype=dt))
    keep = None if episode_start is None else (~episode_start).to(dt)  # [B, T]
    outs = []
    for t in range(T):
        if keep is not None:
            S = S * keep[:, t, None, None, None]
        if g is not None:
            S = S * torch.exp(g[:, t].to(dt))[..., None, None]
        kt = k[:, t].to(dt)  # [B, H, K]
        err = v[:, t].to(dt) - torch.einsum("bhkv,bhk->bhv", S, kt)
        S = S + torch.einsum("bhk,bhv->bhkv", kt, beta[:, t].to(dt)[..., None] * err)
        outs.append(torch.einsum("bhkv,bhk->bhv", S, q[:, t].to(dt) * scale))
    o = torch.stack(outs, dim=1)
    return o.to(out_dtype), S
