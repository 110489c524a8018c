"""DeltaNet and Gated DeltaNet token mixers (paper S1), on ``lanav.ops``' chunked / recurrent kernels.

Per layer input z (already RMS-normed by the block), H heads, dk = dv = d / H:
    q, k = L2norm(SiLU(W_q z)), L2norm(SiLU(W_k z))       (per head; L2norm x = x / sqrt(sum x^2 + 1e-6))
    v    = W_v z
    DeltaNet:        beta = sigmoid(W_beta z)  (no bias, S1), no decay (g = 0)
    Gated DeltaNet:  g = -exp(A_log) * softplus(W_a z + dt_bias), beta = sigmoid(W_beta z + b_beta)  (S1 eq.
                     gdn-gates, computed in float32); gamma = exp(g)
    kernel: the (gated) delta rule with scale dk^-1/2, state S [B, H, dk, dv] (see lanav.ops.gated_delta_rule)
    Gated DeltaNet output: RMSNorm(o) * SiLU(W_g z) per head (S1 eq. gdn-output-gate), then W_o.
    DeltaNet output (our choice; S1 is silent): RMSNorm(o) per head with a learned weight and no gate, as fla's
    DeltaNet layer does when its gate is off, then W_o.
With ``use_short_conv`` q, k, v first go through a causal depthwise conv (kernel 4) with SiLU; its SiLU
replaces the SiLU on q and k (as fla), and v is the conv output.

State keys: ``S`` [B, H, dk, dv] (float32, or float64 for float64), plus ``conv_*`` with the short conv.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lanav.layers.fused_weights import fused_linear
from lanav.layers.primitives import GDNGates, HeadRMSNorm, check_heads, l2norm, split_heads, state_dtype
from lanav.layers.short_conv import QKVInput
from lanav.ops import chunk_gated_delta_rule, gated_delta_step


class ChunkedDeltaMixer(nn.Module):
    """The training form shared by the delta-rule mixers (DeltaNet, Gated DeltaNet, WSLA): inputs (with the
    optional short conv) -> ``_features`` (q, k, v, g, beta over the kernel's heads) -> one chunked kernel call
    -> ``_output`` (readout, norm, gate, projection). Subclasses define ``qkv``, ``_features``, ``_output``,
    ``chunk_size`` (None: the kernel picks it by head size, ``ops.gated_delta_rule.chunk.auto_chunk_size``) and
    their own one-token ``step``."""

    def forward(self, x: Tensor, state: dict[str, Tensor], episode_start: Tensor | None
                ) -> tuple[Tensor, dict[str, Tensor]]:
        """x [B, T, D], state from init_state, episode_start bool [B, T] -> (y [B, T, D], new state)."""
        qkv, conv_state = self.qkv(x, state, episode_start)
        q, k, v, g, beta = self._features(x, qkv)
        o, S = chunk_gated_delta_rule(q, k, v, g, beta, initial_state=state["S"], output_final_state=True,
                                      episode_start=episode_start, chunk_size=self.chunk_size)
        return self._output(x, o), {"S": S, **conv_state}


class DeltaRuleMixer(ChunkedDeltaMixer):
    """DeltaNet (``gated=False``) or Gated DeltaNet (``gated=True``) token mixer; see the module docstring."""

    def __init__(self, d_model: int, num_heads: int = 4, *, layer_idx: int = 0, gated: bool = True,
                 use_short_conv: bool = False, conv_size: int = 4, chunk_size: int | None = None,
                 norm_eps: float = 1e-5):
        super().__init__()
        self.d_model, self.num_heads, self.layer_idx = d_model, num_heads, layer_idx
        self.head_dim = check_heads(d_model, num_heads)
        self.gated = bool(gated)
        self.chunk_size = chunk_size
        self.qkv = QKVInput(d_model, d_model, d_model, d_model, use_short_conv, conv_size)
        if self.gated:
            self.gates = GDNGates(d_model, num_heads, beta_bias=True)
            self.g_proj = nn.Linear(d_model, d_model, bias=False)
        else:
            self.b_proj = nn.Linear(d_model, num_heads, bias=False)
        self.o_norm = HeadRMSNorm(self.head_dim, norm_eps)
        self.o_proj = nn.Linear(d_model, d_model, bias=False)

    @property
    def name(self) -> str:
        return "gated_deltanet" if self.gated else "deltanet"

    def init_state(self, batch_size: int, device, dtype) -> dict[str, Tensor]:
        H, d = self.num_heads, self.head_dim
        state = {"S": torch.zeros(batch_size, H, d, d, device=device, dtype=state_dtype(dtype))}
        state.update(self.qkv.init_state(batch_size, device, dtype))
        return state

    # -------------------------------------------------------------- shared pieces
    def _features(self, z: Tensor, qkv: tuple[Tensor, Tensor, Tensor]):
        """Projections -> per-head q, k (activated, L2-normalised), v, and the gates."""
        q, k, v = (split_heads(x, self.num_heads) for x in qkv)
        if not self.qkv.use_short_conv:
            q, k = F.silu(q), F.silu(k)
        q, k = l2norm(q), l2norm(k)
        if self.gated:
            g, beta = self.gates(z)
        else:
            g, beta = None, torch.sigmoid(self.b_proj(z).to(state_dtype(z.dtype)))
        return q, k, v, g, beta

    def _output(self, z: Tensor, o: Tensor) -> Tensor:
        """o [..., H, dv] -> y [..., D]."""
        o = self.o_norm(o)
        if self.gated:
            o = o * F.silu(split_heads(self.g_proj(z), self.num_heads))
        return self.o_proj(o.reshape(*o.shape[:-2], self.d_model))

    # ----------------------------------------------------------------- interface
    def step(self, x: Tensor, state: dict[str, Tensor], episode_start: Tensor | None
             ) -> tuple[Tensor, dict[str, Tensor]]:
        """x [B, D], episode_start bool [B] -> (y [B, D], new state); the token recurrence in few ops: one matmul
        for all input projections (q, k, v, [output gate, a,] beta), one SiLU and one L2 norm for q and k, and
        ``ops.gated_delta_step``."""
        H, dk, d = self.num_heads, self.head_dim, self.d_model
        q_, k_, v_ = self.qkv.q_proj, self.qkv.k_proj, self.qkv.v_proj
        lin = (q_, k_, v_, self.g_proj, self.gates.a_proj, self.gates.b_proj) if self.gated else (q_, k_, v_, self.b_proj)
        W, b = fused_linear(self, "_step_in", lin)
        parts = F.linear(x, W, b).split([d, d, d] + ([d, H, H] if self.gated else [H]), dim=-1)
        q, k, v = parts[:3]
        qk, v, conv_state = self.qkv.activate_step(q, k, v, state, episode_start)
        qk = l2norm(qk.view(-1, 2, H, dk))
        wd = state_dtype(x.dtype)
        if self.gated:
            gate, a, bl = parts[3:]
            g = self.gates.decay(a)
        else:
            gate, g, bl = None, None, parts[3]
        beta = torch.sigmoid(bl.to(wd))
        o, S = gated_delta_step(qk[:, 0], qk[:, 1], v.view(-1, H, dk), g, beta, state["S"],
                                episode_start=episode_start)
        o = self.o_norm(o.to(x.dtype))
        if self.gated:
            o = o * F.silu(gate.view(-1, H, dk))
        return F.linear(o.reshape(-1, d), self.o_proj.weight), {"S": S, **conv_state}

    def flops_per_step(self) -> int:
        """FLOPs of one acting step for one row (matmul 2*m*n*k; elementwise vector ops not counted):
        q/k/v projections 3 * 2 d^2 (+ short conv 3 * 2 * 4 d), beta 2 d H (gated: a and beta 4 d H, output
        gate 2 d^2), recurrence per head 6 dk dv (prediction S^T k, rank-1 update, readout S^T q; gated adds the
        decay dk dv), output projection 2 d^2."""
        d, H, dk = self.d_model, self.num_heads, self.head_dim
        f = self.qkv.flops_per_step(d) + 2 * d * d
        per_head = 6 * dk * dk
        if self.gated:
            f += self.gates.flops_per_step(d) + 2 * d * d
            per_head += dk * dk
        else:
            f += 2 * d * H
        return f + H * per_head
