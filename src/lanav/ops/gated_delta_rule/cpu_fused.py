"""The (gated) delta rule as one fused CPU kernel (numba): the token recurrence, forward and a hand-written
backward, with the state kept only at chunk boundaries.

Recurrence per row b and head h (S is K x V; the package docstring):
    P_t = [not start_t] S_{t-1}  (the entering state);  S~_t = exp(g_t) P_t;  r_t = v_t - S~_t^T k_t;
    u_t = beta_t r_t;  S_t = S~_t + k_t u_t^T;  o_t = S_t^T (scale q_t).
Forward, per (b, h), token after token in two fused passes over S (decay + prediction; update + readout);
the state entering every chunk of ``C`` tokens is kept ([B, H, N, K, V], N = ceil(T / C)), and r_t ([B, T, H, V]).
Backward, per (b, h), chunks last to first: recompute the chunk's P_t from its kept state (one fused pass per
token), then tokens last to first with dS = dL/dS_t (starting at the final state's gradient):
    dS += (scale q_t) do_t^T;  dq_t = scale S_t do_t;  du = dS^T k_t;  dk_t = dS u_t
    dv_t = beta_t du;  dbeta_t = du . r_t;  dS~ = dS - beta_t k_t du^T;  dk_t -= beta_t S~_t du
    dg_t = exp(g_t) <dS~, P_t>;  dS <- [not start_t] exp(g_t) dS~        (= dL/dS_{t-1})
and dL/dS_0 is what is left. Every step is O(K V) in two fused passes; nothing of size T x K x V is stored.

Why: with the small heads of the cpu preset (K = V = 16, T = 32) the chunked PyTorch form is bound by the
per-op cost of its many small batched ops; this kernel runs the same arithmetic in one compiled loop per
call. Serial (one thread: the trainers run one torch thread beside the simulator); ``chunk_gated_delta_rule``
routes CPU calls with heads up to ``lanav.ops.backend.CPU_FUSED_MAX_HEAD`` here (``benchmarks`` measure
both forms). Computed in the work dtype (float32, float64 for float64); fastmath reassociation lets LLVM
vectorise the sums, so float32 results differ from the chunked form's in the last bits (float64: ~1e-15).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch
from torch import Tensor

from lanav.ops.dtypes import work_dtype

# Tokens between the states kept for the backward (which recomputes one chunk's states at a time, in L1 cache).
# Measured on the cpu preset's minibatch (8 x 16 heads x 32 tokens, K = V = 16), forward + backward, one thread:
# C = 4 / 8 / 16 / 32 -> 7.6 / 7.4 / 6.7 / 6.0 ms (+-10 % between repeats), and keeping every state (C = 1, 4 MB
# written and read back) 11.6 ms: memory traffic, not the recompute, is what costs.
CHECKPOINT_CHUNK = 16
_FASTMATH = {"reassoc", "contract", "nsz"}   # vectorised sums and FMAs; no finite-math assumptions


@nb.njit(cache=True)
def _copy_kv(dst, src):  # pragma: no cover - compiled
    """dst[:, :] = src for two K x V arrays, element by element: an array assignment would compile numba's
    shape-mismatch error path (string formatting: ~5 s of a cold compile) for shapes that always agree here."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@nb.njit(cache=True, fastmath=_FASTMATH)
def _forward(q, k, v, g, beta, start, S0, scale, C, o, kept, final, R):  # pragma: no cover - compiled
    B, T, H, K = q.shape
    V = v.shape[3]
    zero, sc = q.dtype.type(0), q.dtype.type(scale)   # constants in the work dtype (no float64 promotion)
    S = np.empty((K, V), q.dtype)
    pred = np.empty(V, q.dtype)
    u = np.empty(V, q.dtype)
    ov = np.empty(V, q.dtype)
    for b in range(B):
        for h in range(H):
            _copy_kv(S, S0[b, h])
            for t in range(T):
                if t % C == 0:
                    _copy_kv(kept[b, h, t // C], S)
                a = zero if start[b, t] else np.exp(g[b, t, h])
                pred[:] = zero
                for i in range(K):
                    ki = k[b, t, h, i]
                    for j in range(V):
                        s = S[i, j] * a
                        S[i, j] = s
                        pred[j] += s * ki
                bt = beta[b, t, h]
                for j in range(V):
                    r = v[b, t, h, j] - pred[j]
                    R[b, t, h, j] = r
                    u[j] = bt * r
                ov[:] = zero
                for i in range(K):
                    ki = k[b, t, h, i]
                    qi = q[b, t, h, i] * sc
                    for j in range(V):
                        s = S[i, j] + ki * u[j]
                        S[i, j] = s
                        ov[j] += s * qi
                for j in range(V):
                    o[b, t, h, j] = ov[j]
            _copy_kv(final[b, h], S)


@nb.njit(cache=True, fastmath=_FASTMATH)
def _backward(q, k, v, g, beta, start, scale, C, kept, Rf, do, dfinal,
              dq, dk, dv, dg, dbeta, dS0):  # pragma: no cover - compiled
    B, T, H, K = q.shape
    V = v.shape[3]
    dt = q.dtype
    zero, sc = dt.type(0), dt.type(scale)
    S = np.empty((K, V), dt)
    dS = np.empty((K, V), dt)
    P = np.empty((C, K, V), dt)       # entering states (after the reset) of the chunk's tokens
    R = np.empty((C, V), dt)          # r_t = v_t - S~_t^T k_t
    U = np.empty((C, V), dt)          # u_t = beta_t r_t
    du = np.empty(V, dt)
    dp = np.empty(V, dt)
    dov = np.empty(V, dt)
    N = kept.shape[2]
    for b in range(B):
        for h in range(H):
            _copy_kv(dS, dfinal[b, h])
            for c in range(N - 1, -1, -1):
                t0 = c * C
                t1 = min(T, t0 + C)
                # the chunk's entering states P_t from its kept state (r_t was kept by the forward); the state after
                # the chunk's last token is not needed
                _copy_kv(S, kept[b, h, c])
                for t in range(t0, t1):
                    n = t - t0
                    if start[b, t]:
                        S[:, :] = zero
                    bt = beta[b, t, h]
                    for j in range(V):
                        R[n, j] = Rf[b, t, h, j]
                        U[n, j] = bt * R[n, j]
                    if t == t1 - 1:
                        _copy_kv(P[n], S)
                        break
                    a = np.exp(g[b, t, h])
                    for i in range(K):
                        ki = k[b, t, h, i]
                        for j in range(V):
                            p = S[i, j]
                            P[n, i, j] = p
                            S[i, j] = p * a + ki * U[n, j]
                # tokens last to first
                for t in range(t1 - 1, t0 - 1, -1):
                    n = t - t0
                    a = np.exp(g[b, t, h])
                    bt = beta[b, t, h]
                    for j in range(V):
                        dov[j] = do[b, t, h, j]
                    du[:] = zero
                    for i in range(K):
                        ki = k[b, t, h, i]
                        qi = q[b, t, h, i] * sc
                        acc_q = zero
                        acc_k = zero
                        for j in range(V):
                            st = a * P[n, i, j] + ki * U[n, j]     # S_t
                            d = dS[i, j] + qi * dov[j]             # + the output's use of S_t
                            dS[i, j] = d
                            acc_q += st * dov[j]
                            du[j] += d * ki
                            acc_k += d * U[n, j]
                        dq[b, t, h, i] = acc_q * sc
                        dk[b, t, h, i] = acc_k
                    db = zero
                    for j in range(V):
                        db += du[j] * R[n, j]
                        dv[b, t, h, j] = bt * du[j]
                        dp[j] = -bt * du[j]                        # dL/d(S~_t^T k_t)
                    dbeta[b, t, h] = db
                    ka = zero if start[b, t] else a
                    da = zero
                    for i in range(K):
                        ki = k[b, t, h, i]
                        acc_k = zero
                        for j in range(V):
                            p = P[n, i, j]
                            dsd = dS[i, j] + ki * dp[j]            # dL/dS~_t
                            acc_k += p * dp[j]
                            da += dsd * p
                            dS[i, j] = ka * dsd                    # dL/dS_{t-1}
                        dk[b, t, h, i] += a * acc_k
                    dg[b, t, h] = da * a
            _copy_kv(dS0[b, h], dS)


def _np(x: Tensor) -> np.ndarray:
    return x.detach().contiguous().numpy()


class _FusedCPU(torch.autograd.Function):
    """q, k [B, T, H, K], v [B, T, H, V], g, beta [B, T, H], start bool [B, T], S0 [B, H, K, V], all in the work
    dtype -> o [B, T, H, V], final state [B, H, K, V]. Saves its inputs and the kept chunk states."""

    @staticmethod
    def forward(ctx, q, k, v, g, beta, S0, start, scale, C):
        B, T, H, K = q.shape
        V = v.shape[-1]
        N = -(-T // C)
        o = q.new_empty(B, T, H, V)
        kept = q.new_empty(B, H, N, K, V)
        final = q.new_empty(B, H, K, V)
        R = q.new_empty(B, T, H, V)
        _forward(_np(q), _np(k), _np(v), _np(g), _np(beta), _np(start), _np(S0), float(scale), int(C),
                 o.numpy(), kept.numpy(), final.numpy(), R.numpy())
        ctx.save_for_backward(q, k, v, g, beta, start, kept, R)
        ctx.scale, ctx.C = float(scale), int(C)
        return o, final

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, do, dfinal):
        q, k, v, g, beta, start, kept, R = ctx.saved_tensors
        do = torch.zeros(*q.shape[:3], v.shape[-1], dtype=q.dtype) if do is None else do.to(q.dtype)
        dfinal = torch.zeros_like(kept[:, :, 0]) if dfinal is None else dfinal.to(q.dtype)
        dq, dk, dv = torch.empty_like(q), torch.empty_like(k), torch.empty_like(v)
        dg, dbeta, dS0 = torch.empty_like(g), torch.empty_like(beta), torch.empty_like(dfinal)
        _backward(_np(q), _np(k), _np(v), _np(g), _np(beta), _np(start), ctx.scale, ctx.C, _np(kept), R.numpy(),
                  _np(do), _np(dfinal), dq.numpy(), dk.numpy(), dv.numpy(), dg.numpy(), dbeta.numpy(), dS0.numpy())
        return dq, dk, dv, dg, dbeta, dS0, None, None, None


def fused_cpu_gated_delta_rule(q: Tensor, k: Tensor, v: Tensor, g: Tensor | None, beta: Tensor, scale: float | None,
                               initial_state: Tensor | None, episode_start: Tensor | None,
                               chunk: int | None = None) -> tuple[Tensor, Tensor]:
    """The gated delta rule on CPU tensors (already validated; no ``cu_seqlens``: the caller unpacks them).

    Same arguments as ``chunk_gated_delta_rule``; ``chunk``: tokens between the states kept for the backward
    (None: ``CHECKPOINT_CHUNK``; the result does not depend on it). Returns (o [B, T, H, V] in q's dtype, final
    state [B, H, K, V] in the work dtype). Differentiable in q, k, v, g, beta and the initial state."""
    B, T, H, K = q.shape
    V = v.shape[-1]
    if q.device.type != "cpu":
        raise ValueError(f"fused_cpu_gated_delta_rule runs on CPU tensors, got device {q.device}")
    if chunk is None:
        chunk = CHECKPOINT_CHUNK
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise ValueError(f"chunk must be a positive int or None, got {chunk!r}")
    out_dtype, dt = q.dtype, work_dtype(q)
    scale = K ** -0.5 if scale is None else float(scale)
    with torch.autocast("cpu", enabled=False):
        gw = torch.zeros(B, T, H, dtype=dt) if g is None else g.to(dt)
        S0 = torch.zeros(B, H, K, V, dtype=dt) if initial_state is None else initial_state.to(dt)
        start = (torch.zeros(B, T, dtype=torch.bool) if episode_start is None
                 else episode_start.to(torch.bool).contiguous())
        o, S = _FusedCPU.apply(q.to(dt).contiguous(), k.to(dt).contiguous(), v.to(dt).contiguous(), gw.contiguous(),
                               beta.to(dt).contiguous(), S0.contiguous(), start, scale, min(chunk, max(T, 1)))
    return o.to(out_dtype), S


__all__ = ["fused_cpu_gated_delta_rule", "CHECKPOINT_CHUNK"]
