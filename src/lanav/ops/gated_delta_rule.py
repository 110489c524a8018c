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
g = 0, k = q = v = 0 (padding changes nothing).

Memory: with autograd on, the chunked form runs as one autograd Function (``_LeanChunk``) that saves only its inputs
and the state entering each chunk; the backward runs the state-gradient recursion by hand and recomputes the
chunk-local part (D, the UT transform, P, ...) a group of chunks at a time. Forward temporaries are also bounded by
that group size. ``memory_lean=False`` gives the plain graph (kept for tests and comparisons). Gates, decays and the state are computed in float32
(float64 stays float64); the output is cast back to the input dtype.

On CUDA with fla importable both functions call fla's Triton kernels instead (see ``fla_glue``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lanav.ops import backend
from lanav.ops.checks import check_gate, check_qkv, check_state
from lanav.ops.segments import (check_cu_seqlens, check_episode_start, chunk_segments, pack_cu_seqlens,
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
                           chunk_size: int = 64, memory_lean: bool = True) -> tuple[Tensor, Tensor | None]:
    """Chunked gated delta rule.

    Args:
        q, k: [B, T, H, K]; v: [B, T, H, V]; g: [B, T, H] log decay (<= 0) or None (no decay);
        beta: [B, T, H] write strength in (0, 1]; scale: query scale (default K ** -0.5);
        initial_state: [B, H, K, V] (or [N, H, K, V] with cu_seqlens);
        cu_seqlens: long [N + 1] offsets of N sequences packed in a batch of 1 (fla's varlen convention);
        episode_start: bool [B, T], True = the state is zero before that token;
        chunk_size: 16, 32, 64 (any positive int works on the PyTorch path);
        memory_lean: (PyTorch path, with autograd) keep only the inputs and one state per chunk for the backward
            and recompute the rest there (same gradients); False lets autograd keep every intermediate.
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
                             dict(scale=scale, initial_state=initial_state, episode_start=None, chunk_size=chunk_size,
                                  memory_lean=memory_lean))
    else:
        o, s = _chunk_torch(q, k, v, g, beta, scale=scale, initial_state=initial_state, episode_start=episode_start,
                            chunk_size=chunk_size, memory_lean=memory_lean)
    return o, (s if output_final_state else None)


def _chunk_torch(q, k, v, g, beta, scale, initial_state, episode_start, chunk_size, memory_lean=True):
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
        return pad_time(x.to(dt), pad).view(B, N, C, H).permute(1, 0, 3, 2).contiguous()

    qc, kc, vc = heads(q, K) * scale, heads(k, K), heads(v, V)
    gc, bc = gate(g), gate(beta)
    masks: tuple[Tensor, ...] = ()
    if episode_start is not None and bool(episode_start.any()):
        seg = chunk_segments(pad_time(episode_start, pad, False), C)
        # [B, N, ...] -> [N, B, 1, ...] (broadcast over heads)
        masks = tuple(x.transpose(0, 1).unsqueeze(2).contiguous() for x in (seg.same, seg.first, seg.last, seg.carry))
    S0 = (torch.zeros(B, H, K, V, dtype=dt, device=q.device) if initial_state is None
          else initial_state.to(device=q.device, dtype=dt))
    group = _group_size(N, B * H * C * (C + K + V))
    inputs = (qc, kc, vc, gc, bc, S0)
    if memory_lean and torch.is_grad_enabled() and any(x.requires_grad for x in inputs):
        o, S = _LeanChunk.apply(group, *inputs, *masks)
    else:
        o, _, S, _ = _chunk_groups(qc, kc, vc, gc, bc, S0, masks, group)
    o = o.permute(1, 0, 3, 2, 4).reshape(B, N * C, H, V)[:, :T]
    return o.to(out_dtype), S


# Chunks per group: the chunk-local tensors of one group ([G, B, H, C, C + K + V] and a few of that size) stay
# under about this many elements, so neither the forward's temporaries nor one group's recompute graph in the
# backward grows with T (the group is all chunks at small sizes: the batched matmuls stay large).
GROUP_ELEMENTS = 1 << 24


def _group_size(N: int, per_chunk: int) -> int:
    return max(1, min(N, GROUP_ELEMENTS // max(per_chunk, 1)))


def _chunk_local(qc, kc, vc, gc, bc, masks, inv=None) -> dict[str, Tensor]:
    """Everything of a run of chunks that does not need the entering state, for G chunks at once.

    qc (scaled), kc [G, B, H, C, K]; vc [G, B, H, C, V]; gc, bc [G, B, H, C]; masks () or (same [G, B, 1, C, C],
    first, last [G, B, 1, C], carry [G, B, 1]); ``inv`` the UT inverse if already known (the backward).
    Returns a dict: U [.., C, V], W [.., C, K], P [.., C, C], Qg [.., C, K], Kd_t [.., K, C], carry [G, B, H, 1, 1]
    (see the module docstring) and the intermediates the hand-written backward reads: G, D, kk, QK, eG_f, kd_w, rhs,
    inv, UW.
    """
    C, K, V = kc.shape[-2], kc.shape[-1], vc.shape[-1]
    same, first, last, carry_seg = masks if masks else (None, None, None, None)
    G = gc.cumsum(-1)  # [G, B, H, C]
    causal = torch.ones(C, C, dtype=torch.bool, device=qc.device).tril()
    valid = causal if same is None else (same & causal)
    D = torch.exp((G.unsqueeze(-1) - G.unsqueeze(-2)).masked_fill(~valid, float("-inf")))  # [G, B, H, C, C]
    kk = kc @ kc.transpose(-1, -2)
    if inv is None:
        strict = torch.ones(C, C, dtype=torch.bool, device=qc.device).tril(-1)
        inv = unit_lower_inverse((bc.unsqueeze(-1) * kk * D).masked_fill(~strict, 0.0))  # (I + A)^-1
    eG = torch.exp(G)
    eG_f = eG if first is None else eG * first
    rhs = torch.cat([bc.unsqueeze(-1) * vc, (bc * eG_f).unsqueeze(-1) * kc], dim=-1)
    UW = inv @ rhs  # [U | W] = (I + A)^-1 [beta V | beta K exp(G) f]
    U, W = UW.split([V, K], dim=-1)
    QK = qc @ kc.transpose(-1, -2)
    P = QK * D
    Qg = qc * eG_f.unsqueeze(-1)  # queries that read the entering state
    G_last = G[..., -1:]
    kd_w = torch.exp(G_last - G)
    if last is not None:
        kd_w = kd_w * last
    Kd_t = (kc * kd_w.unsqueeze(-1)).transpose(-1, -2)  # keys that reach the leaving state
    carry = torch.exp(G_last).unsqueeze(-1)  # [G, B, H, 1, 1]
    if carry_seg is not None:
        carry = carry * carry_seg[..., None, None]
    return dict(U=U, W=W, P=P, Qg=Qg, Kd_t=Kd_t, carry=carry, G=G, D=D, kk=kk, QK=QK, eG_f=eG_f, kd_w=kd_w, rhs=rhs,
                inv=inv, UW=UW)


def _scan(L: dict[str, Tensor], S: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The sequential part over the G chunks of ``L`` (from :func:`_chunk_local`), entering state S [B, H, K, V].
    Returns o [G, B, H, C, V], the entering states [G, B, H, K, V], the leaving state and V' [G, B, H, C, V]."""
    U, W, Kd_t, carry = L["U"], L["W"], L["Kd_t"], L["carry"]
    entering, v_new = [], []
    for n in range(U.shape[0]):  # two matmuls per chunk
        entering.append(S)
        vn = U[n] - W[n] @ S  # V' [B, H, C, V]
        v_new.append(vn)
        S = carry[n] * S + Kd_t[n] @ vn
    St, Vn = torch.stack(entering), torch.stack(v_new)
    return L["Qg"] @ St + L["P"] @ Vn, St, S, Vn  # the outputs of all chunks at once


def _chunk_groups(qc, kc, vc, gc, bc, S, masks, group, keep=False):
    """The chunked recurrence over all N chunks, ``group`` chunks' local parts at a time. Returns o [N, B, H, C, V],
    the entering states [N, B, H, K, V], the final state [B, H, K, V] and (``keep``, without autograd only) the UT
    inverses [N, B, H, C, C] and V' [N, B, H, C, V] for the lean backward.
    Under autograd the groups' results are concatenated; without it (the lean Function's forward) they are
    written into preallocated outputs, so no second copy of o and the states exists at the peak."""
    N, C, V, K = qc.shape[0], qc.shape[-2], vc.shape[-1], kc.shape[-1]
    if group >= N:  # one group: its results are the outputs, nothing to assemble
        L = _chunk_local(qc, kc, vc, gc, bc, masks)
        o, St, S, Vn = _scan(L, S)
        return o, St, S, ((L["inv"], Vn) if keep else None)
    fill = not torch.is_grad_enabled()
    if fill:
        o_all = qc.new_empty(*qc.shape[:-1], V)
        st_all = qc.new_empty(N, *S.shape)
        inv_all = qc.new_empty(*qc.shape[:-1], C) if keep else None
        vn_all = qc.new_empty(*qc.shape[:-1], V) if keep else None
    outs, states = [], []
    for a in range(0, N, group):
        sl = slice(a, min(a + group, N))
        L = _chunk_local(qc[sl], kc[sl], vc[sl], gc[sl], bc[sl], tuple(m[sl] for m in masks))
        o, St, S, Vn = _scan(L, S)
        if fill:
            o_all[sl], st_all[sl] = o, St
            if keep:
                inv_all[sl], vn_all[sl] = L["inv"], Vn
        else:
            outs.append(o)
            states.append(St)
        del L, o, St, Vn
    if fill:
        return o_all, st_all, S, ((inv_all, vn_all) if keep else None)
    return torch.cat(outs), torch.cat(states), S, None


def _local_backward(L: dict[str, Tensor], qc, kc, vc, bc, masks, dU, dW, dP, dQg, dKd_t, dcarry):
    """Gradients of the chunk-local part (:func:`_chunk_local`) by hand: from the gradients of its outputs
    U, W, P, Qg, Kd_t, carry to those of qc, kc, vc, gc, bc. The UT step uses d(I + A)^-1 = -X dA X, so
    dA = -(X^T dUW) UW^T = -drhs UW^T on the strict lower triangle."""
    V = vc.shape[-1]
    first = masks[1] if masks else None  # (last is already inside kd_w)
    D, kk, eG_f, kd_w, inv = L["D"], L["kk"], L["eG_f"], L["kd_w"], L["inv"]
    # Qg = qc * eG_f;  P = QK * D
    dq = dQg * eG_f.unsqueeze(-1)
    deG_f = (dQg * qc).sum(-1)
    dQK = dP * D
    dq = dq + dQK @ kc
    dk = dQK.transpose(-1, -2) @ qc
    # UW = inv @ rhs, rhs = [beta v | beta eG_f k]
    inv_t = inv.transpose(-1, -2)
    drv, drk = inv_t @ dU, inv_t @ dW  # d rhs, by halves (no concatenated copy)
    dA = torch.tril(-(drv @ L["U"].transpose(-1, -2) + drk @ L["W"].transpose(-1, -2)), diagonal=-1)
    dv = drv * bc.unsqueeze(-1)
    db = (drv * vc).sum(-1)
    dk = dk + drk * (bc * eG_f).unsqueeze(-1)
    dbe = (drk * kc).sum(-1)
    db = db + dbe * eG_f
    deG_f = deG_f + dbe * bc
    # A = beta_i (k_i . k_j) D_ij on the strict lower triangle (dA is zero elsewhere)
    dAD = dA * D
    X = dAD * kk
    db = db + X.sum(-1)
    dkk = dAD * bc.unsqueeze(-1)
    dk = dk + (dkk + dkk.transpose(-1, -2)) @ kc
    # D_ij = exp(G_i - G_j) where valid (0 elsewhere): dL/dD * D from P = QK * D and from A
    dGd = dP * L["P"] + X * bc.unsqueeze(-1)
    dG = dGd.sum(-1) - dGd.sum(-2)
    # eG_f = exp(G) * first
    dG = dG + (deG_f if first is None else deG_f * first) * eG_f
    # Kd_t = (k * kd_w)^T, kd_w = exp(G_last - G) * last
    dKd = dKd_t.transpose(-1, -2)
    dk = dk + dKd * kd_w.unsqueeze(-1)
    dterm = (dKd * kc).sum(-1) * kd_w
    dG_last = dterm.sum(-1)
    dG = dG - dterm
    # carry = exp(G_last) * c
    dG_last = dG_last + (dcarry * L["carry"]).flatten(-3)
    dG = torch.cat([dG[..., :-1], (dG[..., -1] + dG_last).unsqueeze(-1)], dim=-1)
    dg = dG.flip(-1).cumsum(-1).flip(-1)  # G = cumsum(g)
    return dq, dk, dv, dg, db


class _LeanChunk(torch.autograd.Function):
    """The chunked recurrence with a memory-lean, hand-written backward: saves only its inputs, the state entering
    every chunk ([N, B, H, K, V]) and the UT inverses ([N, B, H, C, C]); the backward recomputes the rest of the
    chunk-local part one group of chunks at a time.

    Backward of chunk n (S_n known, dS_{n+1} the gradient of the state leaving it, dO_n of its output), from
    V'_n = U_n - W_n S_n, O_n = Qg_n S_n + P_n V'_n, S_{n+1} = c_n S_n + Kd_n V'_n:
        dV'_n = P_n^T dO_n + Kd_n^T dS_{n+1};   dS_n = Qg_n^T dO_n + c_n dS_{n+1} - W_n^T dV'_n
    (last chunk to first), then :func:`_local_backward` for the group's chunk-local part.
    """

    @staticmethod
    def forward(ctx, group, qc, kc, vc, gc, bc, S0, *masks):
        o, states, S, (inv, vn) = _chunk_groups(qc, kc, vc, gc, bc, S0, masks, group, keep=True)
        ctx.group = group
        ctx.save_for_backward(qc, kc, vc, gc, bc, states, inv, vn, *masks)
        return o, S

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, dO, dS):
        qc, kc, vc, gc, bc, states, inv, vn, *masks = ctx.saved_tensors
        N, group = qc.shape[0], ctx.group
        if dO is None:
            dO = states.new_zeros(*states.shape[:3], qc.shape[-2], vc.shape[-1])
        dS = torch.zeros_like(states[0]) if dS is None else dS
        want = ctx.needs_input_grad[1:6]
        grads = [torch.empty_like(x) if w else None for x, w in zip((qc, kc, vc, gc, bc), want)]
        for a in reversed(range(0, N, group)):
            sl = slice(a, min(a + group, N))
            ms = tuple(m[sl] for m in masks)
            L = _chunk_local(qc[sl], kc[sl], vc[sl], gc[sl], bc[sl], ms, inv=inv[sl])
            St, dOg = states[sl], dO[sl]
            P, Qg, W, Kd_t, carry = L["P"], L["Qg"], L["W"], L["Kd_t"], L["carry"]
            n_g = St.shape[0]
            dS_next, dvs = [None] * n_g, [None] * n_g
            for n in reversed(range(n_g)):
                dS_next[n] = dS
                dvs[n] = P[n].transpose(-1, -2) @ dOg[n] + Kd_t[n].transpose(-1, -2) @ dS
                dS = Qg[n].transpose(-1, -2) @ dOg[n] + carry[n] * dS - W[n].transpose(-1, -2) @ dvs[n]
            dSn, dV = torch.stack(dS_next), torch.stack(dvs)
            Vn = vn[sl]
            dcarry = (dSn * St).sum((-1, -2), keepdim=True)
            g5 = _local_backward(L, qc[sl], kc[sl], vc[sl], bc[sl], ms, dU=dV, dW=-(dV @ St.transpose(-1, -2)),
                                 dP=dOg @ Vn.transpose(-1, -2), dQg=dOg @ St.transpose(-1, -2),
                                 dKd_t=dSn @ Vn.transpose(-1, -2), dcarry=dcarry)
            for out, x in zip(grads, g5):
                if out is not None:
                    out[sl] = x
            del L, g5
        return (None, *grads, dS if ctx.needs_input_grad[6] else None, *([None] * len(masks)))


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


def gated_delta_step(q: Tensor, k: Tensor, v: Tensor, g: Tensor | None, beta: Tensor, state: Tensor,
                     scale: float | None = None, episode_start: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """One token of the (gated) delta rule in a few batched ops (the acting step; PyTorch on every device).

    q, k [B, H, K]; v [B, H, V]; g (log decay, None = none), beta [B, H]; state [B, H, K, V] (its dtype is the
    work dtype); episode_start bool [B] or None. Returns (o [B, H, V] in the state dtype, new state).
    With gamma = exp(g) (0 on a start): S^T k and S^T q come from one matmul over the old state, then
        u = beta (v - gamma S^T k);  S' = gamma S + k u^T;  o = S'^T q = gamma S^T q + (k . q) u
    so the state is read twice (matmul, update) and written once.
    """
    B, H, K = q.shape
    V = v.shape[-1]
    if tuple(k.shape) != (B, H, K) or tuple(v.shape[:2]) != (B, H) or tuple(state.shape) != (B, H, K, V):
        raise ValueError(f"gated_delta_step: q, k [B, H, K], v [B, H, V], state [B, H, K, V] expected, got "
                         f"{tuple(q.shape)}, {tuple(k.shape)}, {tuple(v.shape)}, {tuple(state.shape)}")
    dt = state.dtype
    scale = K ** -0.5 if scale is None else float(scale)
    kt, qt = k.to(dt), q.to(dt) * scale
    gamma = None if g is None else torch.exp(g.to(dt))  # [B, H]
    if episode_start is not None:
        keep = (~episode_start).to(dt)[:, None]
        gamma = keep.expand(B, H) if gamma is None else gamma * keep
    # [k q]^T S, not S^T [k q]: the row-major state is then read along its rows (several times faster on CPU)
    r = torch.stack([kt, qt], dim=-2) @ state  # [B, H, 2, V]: (S^T k)^T, (S^T q)^T
    if gamma is not None:
        r = r * gamma[..., None, None]
    pred, read = r.unbind(-2)
    u = beta.to(dt)[..., None] * (v.to(dt) - pred)  # [B, H, V]
    kcol, urow = kt.unsqueeze(-1), u.unsqueeze(-2)
    if gamma is None:
        S = torch.addcmul(state, kcol, urow)  # S + k u^T in one pass
    else:
        S = state * gamma[..., None, None]
        # in place on our own fresh tensor when no graph is recorded (saves one write of the state)
        S = torch.addcmul(S, kcol, urow) if torch.is_grad_enabled() else S.addcmul_(kcol, urow)
    o = read + (kt * qt).sum(-1, keepdim=True) * u
    return o, S
