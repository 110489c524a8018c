"""Linear attention (Linear Transformer, paper S1): chunked form and token recurrence, episode starts included.

Per head, with the feature map phi (elu + 1) already applied to q and k by the caller:
    A <- A + k_t v_t^T,  r <- r + k_t,  o_t = A^T q_t / max(q_t^T r, 1e-6)     (normalize=True)
    A <- A + k_t v_t^T,  o_t = A^T q_t                                          (normalize=False)
States are one tensor: [B, H, K, V + 1] when normalize (A, then r as its last column), else [B, H, K, V].
The normaliser rides along as an extra value column of ones, so numerator and denominator come from one pass.

Chunked form (chunk C), with the segment masks of ``segments.chunk_segments`` (M same segment, f before the
chunk's first start, l in the chunk's last segment, c no start in the chunk):
    O = (Q f) S_n + ((Q K^T) * tril * M) V;     S_{n+1} = c S_n + (K l)^T V
``scale`` multiplies q (default 1.0: S1 uses none; with normalize it only moves the 1e-6 floor).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lanav.ops import backend
from lanav.ops.checks import check_qkv, check_state
from lanav.ops.segments import check_episode_start, chunk_segments, pad_time

EPS = 1e-6


def _prepare(q, k, v, initial_state, episode_start, normalize):
    B, T, H, K, V = check_qkv(q, k, v)
    check_state(initial_state, (B, H, K, V + 1 if normalize else V))
    episode_start = check_episode_start(episode_start, B, T, q.device)
    dt = torch.promote_types(q.dtype, torch.float32)
    vv = v.to(dt)
    if normalize:  # the normaliser r is the state of a value column of ones
        vv = torch.cat([vv, torch.ones_like(vv[..., :1])], dim=-1)
    S = (torch.zeros(B, H, K, vv.shape[-1], dtype=dt, device=q.device) if initial_state is None
         else initial_state.to(device=q.device, dtype=dt))
    return B, T, H, K, V, dt, vv, S, episode_start


def _readout(num_den: Tensor, V: int, normalize: bool) -> Tensor:
    if not normalize:
        return num_den
    return num_den[..., :V] / torch.clamp(num_den[..., V:], min=EPS)


def chunk_linear_attn(q: Tensor, k: Tensor, v: Tensor, scale: float | None = None,
                      initial_state: Tensor | None = None, output_final_state: bool = False,
                      episode_start: Tensor | None = None, normalize: bool = True,
                      chunk_size: int = 64) -> tuple[Tensor, Tensor | None]:
    """Chunked linear attention.

    Args:
        q, k: [B, T, H, K] (feature map applied); v: [B, T, H, V]; scale: multiplies q (default 1.0);
        initial_state: [B, H, K, V+1] if normalize else [B, H, K, V]; episode_start: bool [B, T].
    Returns:
        o [B, T, H, V] in q's dtype; final state (float32 / float64) if ``output_final_state`` else None.
    """
    B, T, H, K, V, dt, vv, S, episode_start = _prepare(q, k, v, initial_state, episode_start, normalize)
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
    backend.record("chunk_linear_attn", backend.TORCH)
    scale = 1.0 if scale is None else float(scale)
    # Short calls (e.g. a few acting tokens) need no full chunk: the result does not depend on C, only the padding.
    C = min(chunk_size, 1 << max(T - 1, 0).bit_length())
    N = -(-T // C)
    pad = N * C - T
    W = vv.shape[-1]

    def heads(x: Tensor, d: int) -> Tensor:  # [B, T, H, d] -> [B, H, N, C, d]
        return pad_time(x.to(dt), pad).view(B, N, C, H, d).permute(0, 3, 1, 2, 4)

    qc, kc, vc = heads(q, K) * scale, heads(k, K), heads(vv, W)
    causal = torch.ones(C, C, dtype=torch.bool, device=q.device).tril()
    P = qc @ kc.transpose(-1, -2)
    if episode_start is not None and bool(episode_start.any()):
        seg = chunk_segments(pad_time(episode_start, pad, False), C)
        P = P * (seg.same & causal).unsqueeze(1)
        q_in = qc * seg.first.unsqueeze(1).unsqueeze(-1)
        k_out = kc * seg.last.unsqueeze(1).unsqueeze(-1)
        carry = seg.carry.unsqueeze(1).to(dt)  # [B, 1, N]
    else:
        P = P * causal
        q_in, k_out, carry = qc, kc, None
    inj = k_out.transpose(-1, -2) @ vc  # [B, H, N, K, W]
    entering = []
    for n in range(N):  # sequential over chunks only: S_{n+1} = c_n S_n + inj_n
        entering.append(S)
        S = inj[:, :, n] + (S if carry is None else carry[:, :, n, None, None] * S)
    o = q_in @ torch.stack(entering, dim=2) + P @ vc  # [B, H, N, C, W]
    o = o.permute(0, 2, 3, 1, 4).reshape(B, N * C, H, W)[:, :T]
    return _readout(o, V, normalize).to(q.dtype), (S if output_final_state else None)


def fused_recurrent_linear_attn(q: Tensor, k: Tensor, v: Tensor, scale: float | None = None,
                                initial_state: Tensor | None = None, output_final_state: bool = False,
                                episode_start: Tensor | None = None, normalize: bool = True
                                ) -> tuple[Tensor, Tensor | None]:
    """Token recurrence of linear attention; same arguments and returns as :func:`chunk_linear_attn`."""
    B, T, H, K, V, dt, vv, S, episode_start = _prepare(q, k, v, initial_state, episode_start, normalize)
    backend.record("fused_recurrent_linear_attn", backend.TORCH)
    scale = 1.0 if scale is None else float(scale)
    keep = None if episode_start is None else (~episode_start).to(dt)
    outs = []
    for t in range(T):
        if keep is not None:
            S = S * keep[:, t, None, None, None]
        S = S + torch.einsum("bhk,bhw->bhkw", k[:, t].to(dt), vv[:, t])
        outs.append(torch.einsum("bhkw,bhk->bhw", S, q[:, t].to(dt) * scale))
    o = _readout(torch.stack(outs, dim=1), V, normalize)
    return o.to(q.dtype), (S if output_final_state else None)


def linear_attn_step(q: Tensor, k: Tensor, v: Tensor, state: Tensor, scale: float | None = None,
                     episode_start: Tensor | None = None, normalize: bool = True) -> tuple[Tensor, Tensor]:
    """One token of linear attention in a few batched ops (the acting step).

    q, k [B, H, K] (feature map applied); v [B, H, V]; state [B, H, K, V + 1] if normalize else [B, H, K, V]
    (its dtype is the work dtype); episode_start bool [B] or None. Returns (o [B, H, V] in the state dtype,
    new state). With keep = 0 on a start, 1 otherwise: q^T S from one matmul over the old state, then
        S' = keep S + k [v | 1]^T;  q^T S' = keep q^T S + (q . k) [v | 1]
    """
    B, H, K = q.shape
    W = v.shape[-1] + (1 if normalize else 0)
    if tuple(k.shape) != (B, H, K) or tuple(v.shape[:2]) != (B, H) or tuple(state.shape) != (B, H, K, W):
        raise ValueError(f"linear_attn_step: q, k [B, H, K], v [B, H, V], state [B, H, K, {'V + 1' if normalize else 'V'}]"
                         f" expected, got {tuple(q.shape)}, {tuple(k.shape)}, {tuple(v.shape)}, {tuple(state.shape)}")
    dt = state.dtype
    scale = 1.0 if scale is None else float(scale)
    qt, kt, vv = q.to(dt) * scale, k.to(dt), v.to(dt)
    if normalize:
        vv = torch.cat([vv, torch.ones_like(vv[..., :1])], dim=-1)
    read = (qt.unsqueeze(-2) @ state).squeeze(-2)  # [B, H, W]: (S^T q)^T, reading the state along its rows
    S = state
    if episode_start is not None:
        keep = (~episode_start).to(dt)[:, None, None]
        read = read * keep
        S = state * keep[..., None]
    S = torch.addcmul(S, kt.unsqueeze(-1), vv.unsqueeze(-2))
    num_den = read + (qt * kt).sum(-1, keepdim=True) * vv
    return _readout(num_den, v.shape[-1], normalize), S
