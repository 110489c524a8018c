"""The (gated) delta rule, chunked form (training): per chunk, all chunks at once in batched matmuls.

The recurrence it computes is in ``lanav.ops.gated_delta_rule`` (package docstring); with chunk C, N chunks:
    G = inclusive cumsum of g in the chunk; seg_i = starts in the chunk up to and including i;
    M_ij = [seg_i == seg_j] (same episode segment); f_i = [seg_i == 0] (token sees the entering state);
    l_j = [seg_j == seg_last] (token reaches the leaving state); c = [no start in chunk].
    D_ij = exp(G_i - G_j) for j <= i and M_ij, else 0 (exp of the valid differences only: no inf).
    A = strict_lower(diag(beta) K K^T * D);  X = (I + A)^-1 (UT transform; the unit-lower inverse by a batched
        triangular solve of 16 x 16 blocks and block recursion, ``tri_inverse``)
    Kb = beta exp(G) f K;  Vb = beta V;  Qg = Q exp(G) f;  P = (Q K^T) * D;  Kd = K exp(G_last - G) l
Then the only sequential part, three matmuls per chunk (S_n = state entering chunk n):
    R_n = Vb_n - Kb_n S_n;  V'_n = X_n R_n;  S_{n+1} = c exp(G_last) S_n + Kd_n^T V'_n
(V' = U - W S of the WY form with U = X Vb, W = X Kb, without forming U and W), and, for every chunk at once
after the loop, O = Qg S_n + P V'_n. T is padded to a multiple of C with beta = 0, g = 0, k = q = v = 0 (padding
changes nothing).

Memory: with autograd on, the chunked form runs as one autograd Function (``_LeanChunk``) that saves only its inputs,
the state entering each chunk, V' and a few C x C matrices per chunk (X; also P and K K^T where 4 C^2 <= K V, see
``_kept_names``); the backward runs the state-gradient recursion by hand and recomputes the rest of the chunk-local
part (D, Kb, Qg, Kd, ...) a group of chunks at a time. Forward temporaries are also bounded by that group size.
``memory_lean=False`` gives the plain graph (kept for tests and comparisons). Gates, decays and the state are
computed in float32 (float64 stays float64); the output is cast back to the input dtype.

On CUDA with fla importable it calls fla's Triton kernel instead (see ``fla_glue``); on CPU with small heads the
fused numba kernel of ``cpu_fused`` (the same recurrence, token by token, with its own hand-written backward;
``lanav.ops.backend.use_cpu_fused`` says where, ``set_cpu_kernel`` overrides).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lanav.ops import backend
from lanav.ops.dtypes import work_dtype
from lanav.ops.gated_delta_rule.cpu_fused import fused_cpu_gated_delta_rule
from lanav.ops.gated_delta_rule.inputs import validate, via_unpacked
from lanav.ops.segments import chunk_segments, pad_time
from lanav.ops.tri_inverse import unit_lower_inverse


def chunk_gated_delta_rule(q: Tensor, k: Tensor, v: Tensor, g: Tensor | None, beta: Tensor, scale: float | None = None,
                           initial_state: Tensor | None = None, output_final_state: bool = False,
                           cu_seqlens: Tensor | None = None, episode_start: Tensor | None = None,
                           chunk_size: int | None = 64, memory_lean: bool = True) -> tuple[Tensor, Tensor | None]:
    """Chunked gated delta rule.

    Args:
        q, k: [B, T, H, K]; v: [B, T, H, V]; g: [B, T, H] log decay (<= 0) or None (no decay);
        beta: [B, T, H] write strength in (0, 1]; scale: query scale (default K ** -0.5);
        initial_state: [B, H, K, V] (or [N, H, K, V] with cu_seqlens);
        cu_seqlens: long [N + 1] offsets of N sequences packed in a batch of 1 (fla's varlen convention);
        episode_start: bool [B, T], True = the state is zero before that token;
        chunk_size: 16, 32, 64 (any positive int works on the PyTorch path); None: fla's 64 on its path, and
            :func:`auto_chunk_size` (by head size) on the PyTorch path;
        memory_lean: (PyTorch path, with autograd) keep only the inputs, one state per chunk, V' and a few C x C
            matrices per chunk for the backward and recompute the rest there (same gradients); False lets autograd
            keep every intermediate (and, on CPU in "auto" mode, picks the chunked form over the fused kernel).
    Returns:
        o [B, T, H, V] in q's dtype; final state [B, H, K, V] (float32, or float64 for float64 inputs) if
        ``output_final_state`` else None.
    """
    B, T, H, K, V, cu, episode_start = validate(q, k, v, g, beta, initial_state, episode_start, cu_seqlens)
    if chunk_size is not None and (not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive int or None, got {chunk_size!r}")
    if backend.use_fla(q, k, v):
        from lanav.ops.fla_glue import fla_chunk
        backend.record("chunk_gated_delta_rule", backend.FLA)
        return fla_chunk(q, k, v, g, beta, scale, initial_state, output_final_state, cu_seqlens, episode_start,
                         64 if chunk_size is None else chunk_size)
    if backend.use_cpu_fused(q, v, memory_lean):
        backend.record("chunk_gated_delta_rule", backend.CPU_FUSED)
        if cu is not None:
            o, s = via_unpacked(fused_cpu_gated_delta_rule, q, k, v, g, beta, cu,
                                dict(scale=scale, initial_state=initial_state, episode_start=None))
        else:
            o, s = fused_cpu_gated_delta_rule(q, k, v, g, beta, scale, initial_state, episode_start)
        return o, (s if output_final_state else None)
    backend.record("chunk_gated_delta_rule", backend.TORCH)
    if chunk_size is None:
        chunk_size = auto_chunk_size(K)
    if cu is not None:
        o, s = via_unpacked(_chunk_torch, q, k, v, g, beta, cu,
                             dict(scale=scale, initial_state=initial_state, episode_start=None, chunk_size=chunk_size,
                                  memory_lean=memory_lean))
    else:
        o, s = _chunk_torch(q, k, v, g, beta, scale=scale, initial_state=initial_state, episode_start=episode_start,
                            chunk_size=chunk_size, memory_lean=memory_lean)
    return o, (s if output_final_state else None)


def auto_chunk_size(head_dim: int) -> int:
    """The PyTorch path's chunk C for key size K when the caller names none: 64 for K >= 128, else 16.

    A chunk costs C x C work per head (the decay mask, K K^T, the UT inverse, Q K^T and their
    gradients: many elementwise passes) against K x V per head for the state; with small heads the
    C x C part dominates and smaller chunks win. Measured forward + backward on one CPU thread, with
    episode starts, on a shared 2-core machine (ms, B x H = 128 heads unless said): K = 16, T = 32: C = 8 /
    16 / 32 -> 6.5 / 8.1 / 8.3 (min of 15; another run 7.5 / 7.2 / 8.7, so 8 and 16 are within its noise);
    K = 32, T = 32: C = 16 / 32 / 64 -> 8.1 / 12.1 / 12.8; K = 64, T = 100 (B x H = 64): 51 / 52 / 61;
    K = 128, T = 100 (32 heads): 69 / 62 / 51 (so 64 for the paper's heads, as before)."""
    return 64 if head_dim >= 128 else 16


def _chunk_torch(q, k, v, g, beta, scale, initial_state, episode_start, chunk_size, memory_lean=True):
    # The kernel computes in its work dtype (fp32 at least) whatever autocast says: bf16 autocast would
    # otherwise run its matmuls in bf16 (the decayed states and the UT inverse need fp32) and clash with
    # the fp32 buffers the lean forward writes into. Callers get the input dtype back.
    with torch.autocast(q.device.type, enabled=False):
        return _chunk_torch_fp(q, k, v, g, beta, scale, initial_state, episode_start, chunk_size, memory_lean)


def _chunk_torch_fp(q, k, v, g, beta, scale, initial_state, episode_start, chunk_size, memory_lean=True):
    B, T, H, K = q.shape
    V = v.shape[-1]
    out_dtype, dt = q.dtype, work_dtype(q)
    scale = K ** -0.5 if scale is None else float(scale)
    # Short calls (e.g. a few acting tokens) need no full chunk: the result does not depend on C, only the padding.
    C = min(chunk_size, 1 << max(T - 1, 0).bit_length())
    N = -(-T // C)
    pad = N * C - T

    # Layout chunk-major, [N, B, H, C, ...], contiguous: a chunk's slice is a contiguous [B * H, C, ...] view
    # (no copies in the scans' matmuls) and all chunks together are one [N * B * H, C, ...] batch.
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


def _kept_names(C: int, K: int, V: int) -> tuple[str, ...]:
    """The C x C matrices of every chunk the lean forward keeps for its backward: always the UT inverse X; also
    P = (Q K^T) * D and K K^T (then the backward computes no Q K^T or K K^T) where those two are at most half the
    size of the K x V state the forward keeps per chunk anyway (K = V = 128 at C = 64: yes; small heads: no)."""
    return ("X", "P", "kk") if 4 * C * C <= K * V else ("X",)


def _chunk_local(qc, kc, vc, gc, bc, masks, kept: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
    """Everything of a run of chunks that does not need the entering state, for G chunks at once.

    qc (scaled), kc [G, B, H, C, K]; vc [G, B, H, C, V]; gc, bc [G, B, H, C]; masks () or (same [G, B, 1, C, C],
    first, last [G, B, 1, C], carry [G, B, 1]); ``kept`` a dict with some of X, P, kk if already known (the
    backward, which reads no Vb: then Vb is None).
    Returns a dict (see the module docstring): X = (I + A)^-1 [.., C, C], P [.., C, C], Kb = beta exp(G) f K,
    Vb = beta V, Qg = Q exp(G) f, Kd = K exp(G_last - G) l [.., C, K or V], c [G, B, H, 1], and the
    intermediates the hand-written backward reads: G, D, kk = K K^T, eG_f, a = beta exp(G) f, kd_w = exp(G_last - G) l.
    """
    C = kc.shape[-2]
    same, first, last, carry_seg = masks if masks else (None, None, None, None)
    G = gc.cumsum(-1)  # [G, B, H, C]
    causal = torch.ones(C, C, dtype=torch.bool, device=qc.device).tril()
    valid = causal if same is None else (same & causal)
    # exp only of the valid differences (those above the diagonal can overflow), zero elsewhere; two selects
    # are cheaper than a masked fill with -inf (exp is slow on -inf and other underflowing inputs)
    D = torch.where(valid, torch.where(valid, G.unsqueeze(-1) - G.unsqueeze(-2), 0.0).exp_(), 0.0)  # [G, B, H, C, C]
    backward = kept is not None
    kept = kept or {}
    inv, P, kk = kept.get("X"), kept.get("P"), kept.get("kk")
    if kk is None:
        kk = kc @ kc.transpose(-1, -2)
    if inv is None:
        # A = beta_i (k_i . k_j) D_ij; only its strict lower triangle is read by the inverse (no masking needed)
        inv = unit_lower_inverse(kk * D * bc.unsqueeze(-1))
    if P is None:
        P = (qc @ kc.transpose(-1, -2)) * D
    eG = torch.exp(G)
    eG_f = eG if first is None else eG * first
    a = bc * eG_f
    G_last = G[..., -1:]
    kd_w = torch.exp(G_last - G)  # G_last <= G: no overflow
    if last is not None:
        kd_w = kd_w * last
    c = torch.exp(G_last)  # [G, B, H, 1]
    if carry_seg is not None:
        c = c * carry_seg.unsqueeze(-1)
    return dict(X=inv, P=P, Kb=kc * a.unsqueeze(-1), Vb=None if backward else vc * bc.unsqueeze(-1),
                Qg=qc * eG_f.unsqueeze(-1), Kd=kc * kd_w.unsqueeze(-1), c=c, G=G, D=D, kk=kk, eG_f=eG_f, a=a, kd_w=kd_w)


def _heads(x: Tensor) -> Tensor:
    """[G, B, H, r, c] -> [G, B * H, r, c] (a view: the chunk-major tensors are contiguous)."""
    return x.flatten(1, 2)


def _scan(L: dict[str, Tensor], S: Tensor, out: tuple[Tensor, Tensor, Tensor] | None = None
          ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The sequential part over the G chunks of ``L`` (from :func:`_chunk_local`), entering state S [B, H, K, V]:
    per chunk R = Vb - Kb S (one baddbmm), V' = X R, S <- c S + Kd^T V'; then the outputs of all chunks at once,
    O = Qg S_n + P V'. Returns o [G, B, H, C, V], the entering states [G, B, H, K, V], the leaving state and
    V' [G, B, H, C, V].

    ``out`` = (o, states, V') preallocated (no autograd: the lean Function's forward): every result is written in
    place (no stacking copies). Without ``out`` the same ops run out of place, so autograd can differentiate them
    (and both give bitwise the same numbers)."""
    Kb, Vb, X, Kd = (_heads(L[n]) for n in ("Kb", "Vb", "X", "Kd"))
    c = _heads(L["c"].unsqueeze(-1))  # [G, BH, 1, 1]
    n_g, (B, H, K, V) = Kb.shape[0], S.shape
    S = S.reshape(B * H, K, V)
    if out is None:
        entering, v_new = [], []
        for n in range(n_g):
            entering.append(S)
            vn = torch.bmm(X[n], torch.baddbmm(Vb[n], Kb[n], S, alpha=-1.0))
            v_new.append(vn)
            S = torch.baddbmm(S * c[n], Kd[n].transpose(-1, -2), vn)
        St, Vn = torch.stack(entering), torch.stack(v_new)
        o = torch.baddbmm(torch.bmm(L["Qg"].flatten(0, 2), St.flatten(0, 1)), L["P"].flatten(0, 2), Vn.flatten(0, 1))
    else:
        o, St, Vn = out[0].flatten(0, 2), out[1].flatten(1, 2), out[2].flatten(1, 2)  # [GBH, C, V], [G, BH, ...]
        St[0].copy_(S)
        for n in range(n_g):
            S = St[n]
            torch.bmm(X[n], torch.baddbmm(Vb[n], Kb[n], S, alpha=-1.0), out=Vn[n])
            nxt = St[n + 1] if n + 1 < n_g else torch.empty_like(S)
            torch.mul(S, c[n], out=nxt).baddbmm_(Kd[n].transpose(-1, -2), Vn[n])
            S = nxt
        torch.bmm(L["Qg"].flatten(0, 2), St.flatten(0, 1), out=o).baddbmm_(L["P"].flatten(0, 2), Vn.flatten(0, 1))
    C = Vn.shape[-2]
    return o.view(n_g, B, H, C, V), St.view(n_g, B, H, K, V), S.view(B, H, K, V), Vn.view(n_g, B, H, C, V)


def _chunk_groups(qc, kc, vc, gc, bc, S, masks, group, keep: tuple[str, ...] = ()):
    """The chunked recurrence over all N chunks, ``group`` chunks' local parts at a time. Returns o [N, B, H, C, V],
    the entering states [N, B, H, K, V], the final state [B, H, K, V] and (``keep`` names, without autograd only)
    V' [N, B, H, C, V] and a dict of those C x C matrices [N, B, H, C, C] (:func:`_kept_names`) for the lean
    backward.
    Under autograd the groups' results are concatenated; without it (the lean Function's forward) they are
    written into preallocated outputs, so no second copy of o and the states exists at the peak."""
    N, C, V = qc.shape[0], qc.shape[-2], vc.shape[-1]
    fill = not torch.is_grad_enabled()
    if fill:
        o_all = qc.new_empty(*qc.shape[:-1], V)
        st_all = qc.new_empty(N, *S.shape)
        vn_all = qc.new_empty(*qc.shape[:-1], V)
        kept = {n: qc.new_empty(*qc.shape[:-1], C) for n in keep} if group < N else {}
    outs, states = [], []
    for a in range(0, N, group):
        sl = slice(a, min(a + group, N))
        L = _chunk_local(qc[sl], kc[sl], vc[sl], gc[sl], bc[sl], tuple(m[sl] for m in masks))
        if fill:
            _, _, S, _ = _scan(L, S, out=(o_all[sl], st_all[sl], vn_all[sl]))
            for n in keep:
                if group < N:
                    kept[n][sl] = L[n]
                else:  # one group: its matrices are the whole result
                    kept[n] = L[n]
        else:
            o, St, S, _ = _scan(L, S)
            outs.append(o)
            states.append(St)
        del L
    if fill:
        return o_all, st_all, S, ((vn_all, kept) if keep else None)
    return torch.cat(outs), torch.cat(states), S, None


def _local_backward(L: dict[str, Tensor], qc, kc, vc, bc, masks, dQg, dKb_neg, dR, dAneg, dP, dKd, dc):
    """Gradients of the chunk-local part (:func:`_chunk_local`) by hand, from those of its outputs to those of qc,
    kc, vc, gc, bc. Takes dQg, dKd [.., C, K], dR = dVb [.., C, V], dP [.., C, C], dc [G, B, H, 1] and, with the
    sign left to here (so no negation pass), dKb_neg = -dKb [.., C, K] and dAneg = -dA [.., C, C] (any upper and
    diagonal part is ignored). The UT step: V' = X R with X = (I + A)^-1 gives dA = -X^T dV' R^T X^T = -dR V'^T."""
    first = masks[1] if masks else None  # (last is inside kd_w)
    D, kk, eG_f, a, kd_w, P = L["D"], L["kk"], L["eG_f"], L["a"], L["kd_w"], L["P"]
    fl = lambda x: x.flatten(0, 2)  # noqa: E731  [G, B, H, r, c] -> [GBH, r, c] views for the batched matmuls
    # P = QK * D
    dQK = dP * D
    dGd = dP.mul_(P)  # dL/dD * D from P (dP is ours: reused in place)
    # Qg = q exp(G) f
    dq = dQg * eG_f.unsqueeze(-1)
    fl(dq).baddbmm_(fl(dQK), fl(kc))
    deG_f = (dQg * qc).sum(-1)
    dk = torch.bmm(fl(dQK).transpose(-1, -2), fl(qc)).view_as(kc)
    # Kb = k a, a = beta exp(G) f
    dk.addcmul_(dKb_neg, a.unsqueeze(-1), value=-1.0)
    da = (dKb_neg * kc).sum(-1).neg_()
    # Kd = k kd_w, kd_w = exp(G_last - G) l
    dk.addcmul_(dKd, kd_w.unsqueeze(-1))
    dterm = (dKd * kc).sum(-1).mul_(kd_w)
    # Vb = beta v
    dv = dR * bc.unsqueeze(-1)
    db = (dR * vc).sum(-1).addcmul_(da, eG_f)
    deG_f.addcmul_(da, bc)
    # A = beta_i (k_i . k_j) D_ij on the strict lower triangle
    dAD = dAneg.mul_(D).neg_()
    dAD.diagonal(dim1=-2, dim2=-1).zero_()  # D is lower incl. the diagonal: dA lives on the strict part only
    Y = dAD * kk
    db.add_(Y.sum(-1))
    dkk = dAD.mul_(bc.unsqueeze(-1))
    fl(dk).baddbmm_(fl(dkk + dkk.transpose(-1, -2)), fl(kc))
    dGd.addcmul_(Y, bc.unsqueeze(-1))
    # D_ij = exp(G_i - G_j): dG_i += sum_j dGd_ij, dG_j -= sum_i dGd_ij
    dG = dGd.sum(-1).sub_(dGd.sum(-2)).sub_(dterm)
    dG.addcmul_(deG_f if first is None else deG_f * first, eG_f)  # eG_f = exp(G) f
    # G_last enters kd_w and c = exp(G_last) carry
    dG[..., -1:].add_(dterm.sum(-1, keepdim=True)).addcmul_(dc, L["c"])
    dg = dG.flip(-1).cumsum(-1).flip(-1)  # G = cumsum(g)
    return dq, dk, dv, dg, db


class _LeanChunk(torch.autograd.Function):
    """The chunked recurrence with a memory-lean, hand-written backward: saves only its inputs, the state entering
    every chunk ([N, B, H, K, V]), V' ([N, B, H, C, V]) and the UT inverses ([N, B, H, C, C]); the backward
    recomputes the rest of the chunk-local part one group of chunks at a time.

    Backward of chunk n (S_n known, dS_{n+1} the gradient of the state leaving it, dO_n of its output), from
    R_n = Vb_n - Kb_n S_n, V'_n = X_n R_n, O_n = Qg_n S_n + P_n V'_n, S_{n+1} = c_n S_n + Kd_n^T V'_n:
        dV'_n = P_n^T dO_n + Kd_n dS_{n+1};  dR_n = X_n^T dV'_n;  dS_n = Qg_n^T dO_n + c_n dS_{n+1} - Kb_n^T dR_n
    (last chunk to first; P^T dO and Qg^T dO for the whole group before the loop), then for the group at once
    dQg = dO S^T, dKb = -dR S^T, dA = -dR V'^T, dKd = V' dS_{n+1}^T, dP = dO V'^T, dc = <dS_{n+1}, S_n> and
    :func:`_local_backward`.
    """

    @staticmethod
    def forward(ctx, group, qc, kc, vc, gc, bc, S0, *masks):
        names = _kept_names(qc.shape[-2], qc.shape[-1], vc.shape[-1])
        o, states, S, (vn, kept) = _chunk_groups(qc, kc, vc, gc, bc, S0, masks, group, keep=names)
        ctx.group, ctx.kept = group, names
        ctx.save_for_backward(qc, kc, vc, gc, bc, states, vn, *(kept[n] for n in names), *masks)
        return o, S

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, dO, dS):
        with torch.autocast(dO.device.type if dO is not None else dS.device.type, enabled=False):
            return _LeanChunk._backward(ctx, dO, dS)

    @staticmethod
    def _backward(ctx, dO, dS):
        qc, kc, vc, gc, bc, states, vn, *rest = ctx.saved_tensors
        kept, masks = dict(zip(ctx.kept, rest[:len(ctx.kept)])), rest[len(ctx.kept):]
        N, group = qc.shape[0], ctx.group
        B, H, C, K, V = qc.shape[1], qc.shape[2], qc.shape[3], qc.shape[4], vc.shape[-1]
        # dO arrives as the (permuted) gradient of the [B, T, H, V] output: one copy to chunk-major, else every
        # batched matmul that reads it copies each of its matrices
        dO = vn.new_zeros(vn.shape) if dO is None else dO.contiguous()
        dS = states.new_zeros(states.shape[1:]) if dS is None else dS
        dS = dS.reshape(B * H, K, V)
        want = ctx.needs_input_grad[1:6]
        grads = [torch.empty_like(x) if w and group < N else None for x, w in zip((qc, kc, vc, gc, bc), want)]
        fl = lambda x: x.flatten(0, 2)  # noqa: E731
        for a in reversed(range(0, N, group)):
            sl = slice(a, min(a + group, N))
            ms = tuple(m[sl] for m in masks)
            L = _chunk_local(qc[sl], kc[sl], vc[sl], gc[sl], bc[sl], ms, kept={n: x[sl] for n, x in kept.items()})
            St, Vn, dOg = states[sl], vn[sl], dO[sl]
            n_g = St.shape[0]
            Kb, X, Kd = (_heads(L[x]) for x in ("Kb", "X", "Kd"))
            c = _heads(L["c"].unsqueeze(-1))
            # dSb[n] = gradient of the state entering chunk n (n < n_g), dSb[n_g] = of the state leaving the group
            dSb = St.new_empty(n_g + 1, B * H, K, V)
            torch.bmm(fl(L["Qg"]).transpose(-1, -2), fl(dOg), out=dSb[:n_g].flatten(0, 1))
            dSb[n_g].copy_(dS)
            dVp = torch.bmm(fl(L["P"]).transpose(-1, -2), fl(dOg)).view(n_g, B * H, C, V)
            dR = torch.empty_like(dVp)
            for n in reversed(range(n_g)):
                dVp[n].baddbmm_(Kd[n], dSb[n + 1])
                torch.bmm(X[n].transpose(-1, -2), dVp[n], out=dR[n])
                dSb[n].addcmul_(dSb[n + 1], c[n]).baddbmm_(Kb[n].transpose(-1, -2), dR[n], alpha=-1.0)
            dS = dSb[0]
            del dVp
            dSn = dSb[1:].view(n_g, B, H, K, V)  # gradients of the states leaving each chunk
            dc = (dSn * St).sum((-1, -2)).unsqueeze(-1)  # [n_g, B, H, 1]
            St_t = fl(St).transpose(-1, -2)
            dR5 = dR.view(n_g, B, H, C, V)
            g5 = _local_backward(
                L, qc[sl], kc[sl], vc[sl], bc[sl], ms,
                dQg=torch.bmm(fl(dOg), St_t).view(n_g, B, H, C, K),
                dKb_neg=torch.bmm(fl(dR5), St_t).view(n_g, B, H, C, K),
                dR=dR5,
                dAneg=torch.bmm(fl(dR5), fl(Vn).transpose(-1, -2)).view(n_g, B, H, C, C),
                dP=torch.bmm(fl(dOg), fl(Vn).transpose(-1, -2)).view(n_g, B, H, C, C),
                dKd=torch.bmm(fl(Vn), fl(dSn).transpose(-1, -2)).view(n_g, B, H, C, K),
                dc=dc)
            if group >= N:  # one group: its gradients are the result (no copy)
                grads = [x if w else None for x, w in zip(g5, want)]
            else:
                for out, x in zip(grads, g5):
                    if out is not None:
                        out[sl] = x
            del L, g5, dSb, dR
        dS0 = dS.view(B, H, K, V) if ctx.needs_input_grad[6] else None
        return (None, *grads, dS0, *([None] * len(masks)))
