"""WSLA: Weighted State-Expansion Linear Attention (paper Sec. "WSLA"), a token mixer.

Per head h (H heads, dk = dv = d / H), from the Gated DeltaNet input path:
    q^(h), k^(h) = SiLU(W_q z)^(h), SiLU(W_k z)^(h)      (short conv + SiLU instead, with use_short_conv)
    expansion:   q~^(h) = W_exp_q,h q^(h),  k~^(h) = W_exp_k,h k^(h)   in R^{E x dk}  (W_exp in R^{(E dk) x dk})
    q^(h,e), k^(h,e) = L2norm of the e-th sub-head vectors (after the expansion, so the kernel stays
                       well-conditioned);  v^(h) = W_v z is shared by the E sub-heads
    gates:       g^(h,e), beta^(h,e) with the Gated DeltaNet parameterisation, H*E of each
    state:       S^(h,e) [dk, dv], the gated delta rule per sub-head (ONE kernel call over H*E heads)
    readout:     u^(h) = sum_e softmax(lambda)_e o^(h,e),  lambda in R^E shared by heads and time
    output:      RMSNorm(u^(h)) * SiLU(W_g z)^(h) per head, concat, W_o
Options:
    expand E (default 4). E = 1 is the "no expansion" ablation: no expansion matrices at all (identity), which
        makes the mixer exactly Gated DeltaNet.
    weighting "learned" (lambda is a parameter, init 0 = uniform) or "uniform" (fixed equal weights 1/E).
    norm "head" (default: per-head RMSNorm with a weight shared by heads, as Gated DeltaNet, so E = 1 equals it)
        or "model" (one RMSNorm over the concatenated d channels, the literal reading of the paper's equation).
W_exp init: every [dk, dk] block a random orthogonal matrix, so sub-heads differ from the start and the
expansion preserves norms.

State keys: ``S`` [B, H*E, dk, dv] (float32, float64 for float64), plus ``conv_*`` with the short conv.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.utils.checkpoint import checkpoint

from lanav.layers.delta_rule import ChunkedDeltaMixer
from lanav.layers.fused_weights import cached, fused_linear
from lanav.layers.primitives import GDNGates, HeadRMSNorm, check_heads, l2norm, split_heads, state_dtype
from lanav.layers.short_conv import QKVInput
from lanav.ops import gated_delta_step

WEIGHTINGS = ("learned", "uniform")
# The training form recomputes the expanded q, k in the backward (activation checkpointing) only from this
# many elements of one of them ([B, T, H, E, dk]: 4 M floats = 16 MB, e.g. 16 rows x T = 500 at the paper's
# d = 512, E = 4); below it the recompute costs more time than the memory is worth (the cpu preset's
# minibatch, 8 x 32 x 4 x 4 x 16 = 65 k floats: forward + backward 10 % faster without it).
CHECKPOINT_MIN_ELEMENTS = 1 << 22
NORMS = ("head", "model")


def _orthogonal_blocks(n: int, dim: int) -> Tensor:
    """[n, dim, dim], each block a random orthogonal matrix (QR of a Gaussian, sign-fixed)."""
    q, r = torch.linalg.qr(torch.randn(n, dim, dim))
    return q * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1)).unsqueeze(-2)


class WSLAMixer(ChunkedDeltaMixer):
    """WSLA token mixer; see the module docstring."""

    name = "wsla"

    def __init__(self, d_model: int, num_heads: int = 4, *, layer_idx: int = 0, expand: int = 4,
                 weighting: str = "learned", norm: str = "head", use_short_conv: bool = False, conv_size: int = 4,
                 chunk_size: int | None = None, norm_eps: float = 1e-5):
        super().__init__()
        dk = check_heads(d_model, num_heads)
        if not isinstance(expand, int) or expand < 1:
            raise ValueError(f"expand must be a positive int, got {expand!r}")
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
        if norm not in NORMS:
            raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
        self.d_model, self.num_heads, self.layer_idx = d_model, num_heads, layer_idx
        self.head_dim = dk
        self.expand, self.weighting, self.norm = expand, weighting, norm
        self.chunk_size = chunk_size
        self.qkv = QKVInput(d_model, d_model, d_model, d_model, use_short_conv, conv_size)
        if expand > 1:
            # W_exp_{q,h} viewed as [E, dk, dk]: block e maps q^(h) to sub-head e.
            self.W_exp_q = nn.Parameter(_orthogonal_blocks(num_heads * expand, dk).view(num_heads, expand, dk, dk))
            self.W_exp_k = nn.Parameter(_orthogonal_blocks(num_heads * expand, dk).view(num_heads, expand, dk, dk))
        else:
            self.W_exp_q = self.W_exp_k = None
        self.gates = GDNGates(d_model, num_heads * expand, beta_bias=True)
        if weighting == "learned":
            self.readout_logits = nn.Parameter(torch.zeros(expand))
        else:
            self.register_buffer("readout_logits", torch.zeros(expand))
        self.g_proj = nn.Linear(d_model, d_model, bias=False)
        self.o_norm = HeadRMSNorm(dk if norm == "head" else d_model, norm_eps)
        self.o_proj = nn.Linear(d_model, d_model, bias=False)

    @property
    def sub_heads(self) -> int:
        return self.num_heads * self.expand

    def readout_weights(self) -> Tensor:
        """softmax(lambda) [E] (1/E each for "uniform")."""
        return torch.softmax(self.readout_logits, dim=0)

    def init_state(self, batch_size: int, device, dtype) -> dict[str, Tensor]:
        d = self.head_dim
        state = {"S": torch.zeros(batch_size, self.sub_heads, d, d, device=device, dtype=state_dtype(dtype))}
        state.update(self.qkv.init_state(batch_size, device, dtype))
        return state

    def _features(self, z: Tensor, qkv):
        """-> q, k [..., H*E, dk] (expanded, L2-normalised), v [..., H*E, dv] (shared), g, beta [..., H*E]."""
        H, E = self.num_heads, self.expand
        q, k, v = (split_heads(x, H) for x in qkv)
        if torch.is_grad_enabled() and E > 1 and q.dim() == 4 and q.numel() * E >= CHECKPOINT_MIN_ELEMENTS:
            # training form: recompute the E-times wider q, k path in the backward instead of keeping its
            # [B, T, H, E, dk] intermediates (the same ops, so the same numbers); not worth it when small
            q, k = checkpoint(self._expand_qk, q, k, use_reentrant=False)
        else:
            q, k = self._expand_qk(q, k)
        v = v.unsqueeze(-2).expand(*v.shape[:-1], E, v.shape[-1]).flatten(-3, -2)
        g, beta = self.gates(z)
        return q, k, v, g, beta

    def _expand_qk(self, q: Tensor, k: Tensor) -> tuple[Tensor, Tensor]:
        """q, k [..., H, dk] (projections) -> [..., H*E, dk]: feature map, expansion, L2 norm."""
        E = self.expand
        if not self.qkv.use_short_conv:
            q, k = F.silu(q), F.silu(k)
        if E > 1:
            q = torch.einsum("...hk,hejk->...hej", q, self.W_exp_q.to(q.dtype))
            k = torch.einsum("...hk,hejk->...hej", k, self.W_exp_k.to(k.dtype))
        else:
            q, k = q.unsqueeze(-2), k.unsqueeze(-2)
        return l2norm(q).flatten(-3, -2), l2norm(k).flatten(-3, -2)

    def _output(self, z: Tensor, o: Tensor) -> Tensor:
        """o [..., H*E, dv] -> y [..., D]."""
        H, E = self.num_heads, self.expand
        o = o.unflatten(-2, (H, E))
        # a broadcast product and a sum: autograd keeps o itself, not a permuted copy (as einsum did)
        u = (o * self.readout_weights().to(o.dtype).unsqueeze(-1)).sum(-2)
        if self.norm == "head":
            u = self.o_norm(u).flatten(-2)
        else:
            u = self.o_norm(u.flatten(-2))
        return self.o_proj(u * F.silu(self.g_proj(z)))

    def step(self, x: Tensor, state: dict[str, Tensor], episode_start: Tensor | None
             ) -> tuple[Tensor, dict[str, Tensor]]:
        """x [B, D], episode_start bool [B] -> (y [B, D], new state).

        The same equations as :meth:`forward` for one token, in few, large ops (batch-1 acting is per-op overhead
        bound): one matmul for all six input projections (q, k, v, output gate, a, beta), one SiLU for q and k,
        one batched matmul expanding q and k, one L2 norm, and the one-token recurrence of ``gated_delta_step``.
        """
        H, E, dk, d = self.num_heads, self.expand, self.head_dim, self.d_model
        HE = H * E
        lin = (self.qkv.q_proj, self.qkv.k_proj, self.qkv.v_proj, self.g_proj, self.gates.a_proj, self.gates.b_proj)
        W, b = fused_linear(self, "_step_in", lin)
        q, k, v, gate, a, bl = F.linear(x, W, b).split([d, d, d, d, HE, HE], dim=-1)
        qk, v, conv_state = self.qkv.activate_step(q, k, v, state, episode_start)
        qk = qk.view(-1, 2 * H, dk)
        if E > 1:
            W_exp = cached(self, "_step_exp", (self.W_exp_q, self.W_exp_k),
                           lambda: torch.cat([self.W_exp_q, self.W_exp_k]).flatten(1, 2))  # [2H, E dk, dk]
            qk = (W_exp.to(qk.dtype) @ qk.transpose(0, 1).transpose(1, 2)).permute(2, 0, 1)  # [B, 2H, E dk]
        qk = l2norm(qk.reshape(-1, 2, HE, dk))
        wd = state_dtype(x.dtype)
        g = self.gates.decay(a)
        beta = torch.sigmoid(bl.to(wd))
        vv = v.view(-1, H, 1, dk).expand(-1, H, E, dk).reshape(-1, HE, dk)
        o, S = gated_delta_step(qk[:, 0], qk[:, 1], vv, g, beta, state["S"], episode_start=episode_start)
        o = o.to(x.dtype)  # as the chunked kernel's output in forward
        u = self.readout_weights().to(o.dtype) @ o.view(-1, H, E, dk)  # [B, H, dv]: sum_e w_e o^(h,e)
        u = self.o_norm(u).flatten(-2) if self.norm == "head" else self.o_norm(u.flatten(-2))
        return F.linear(u * F.silu(gate), self.o_proj.weight), {"S": S, **conv_state}

    def flops_per_step(self) -> int:
        """One acting step, one row (matmul 2*m*n*k; elementwise vector ops not counted): q/k/v projections
        3 * 2 d^2 (+ short conv 3 * 2 * 4 d), expansion of q and k 2 * H * 2 E dk^2 (E > 1), gates
        2 d * 2 H E, recurrence 7 dk dv per sub-head (decay, prediction, rank-1 update, readout), weighted
        readout 2 H E dv, output gate 2 d^2, output projection 2 d^2."""
        d, H, E, dk = self.d_model, self.num_heads, self.expand, self.head_dim
        f = self.qkv.flops_per_step(d) + self.gates.flops_per_step(d) + 4 * d * d
        if E > 1:
            f += 2 * H * 2 * E * dk * dk
        return f + H * E * 7 * dk * dk + 2 * H * E * dk
