"""Causal windowed softmax self-attention with RoPE and a per-row KV cache (the Transformer's mixer).

Semantics (training and acting forms alike): token t of a row attends to the tokens tau of the same
episode with ``tau <= t`` and ``t - tau < context_length`` -- at most the last ``l`` tokens of its own
episode, itself included. At an episode start a token attends only to itself.

Positions for RoPE are the step index inside the episode (0 at a start), as DAgRL's position ids.
RoPE makes the score depend only on position differences, so where the count starts does not matter;
counting from the episode start keeps the angles small (no precision loss in long runs).

State (all batch-first) of one layer, W = l - 1 cache slots, right-aligned (slot W-1 is the newest):
    k, v  [B, H, W, dh]   rotated keys and values of the last ``len`` tokens of the current episode;
                          slots older than ``len`` are zero (canonical, so states can be compared)
    len   [B] int64       number of valid slots (0..W)
    pos   [B] int64       RoPE position of the next token
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lanav.layers.primitives import check_heads


def rope_angles(pos: Tensor, head_dim: int, theta: float, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """cos, sin of shape [*pos.shape, head_dim] for integer positions ``pos`` (LLaMA's rotate-half layout).

    Angles are computed in float64 for float64 inputs and in float32 otherwise.
    """
    work = torch.float64 if dtype == torch.float64 else torch.float32
    inv_freq = 1.0 / (theta ** (torch.arange(0, head_dim, 2, device=pos.device, dtype=work) / head_dim))
    ang = pos.to(work)[..., None] * inv_freq  # [..., dh/2]
    ang = torch.cat([ang, ang], dim=-1)
    return ang.cos().to(dtype), ang.sin().to(dtype)


def apply_rope(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate x [..., dh] by angles whose cos/sin broadcast against it."""
    h = x.shape[-1] // 2
    rot = torch.cat([-x[..., h:], x[..., :h]], dim=-1)
    return x * cos + rot * sin


class WindowedAttention(nn.Module):
    """LLaMA-style multi-head causal self-attention restricted to a window of ``context_length`` tokens.

    Mixer interface: ``forward(x [B,T,D], state, episode_start [B,T])``, ``step(x [B,D], state,
    episode_start [B])``, both returning ``(y, new_state)``; q/k/v/o projections have no bias.
    """

    def __init__(
        self,
        d_model: int,
        num_heads: int = 8,
        *,
        layer_idx: int = 0,
        context_length: int = 100,
        rope_theta: float = 10000.0,
    ):
        super().__init__()
        if check_heads(d_model, num_heads) % 2 != 0:
            raise ValueError(f"head dim d_model/num_heads={d_model // num_heads} must be even for RoPE")
        if not isinstance(context_length, int) or context_length < 1:
            raise ValueError(f"context_length must be a positive int, got {context_length!r}")
        self.d_model = d_model
        self.num_heads = num_heads
        self.head_dim = d_model // num_heads
        self.layer_idx = layer_idx
        self.context_length = context_length
        self.cache_slots = context_length - 1
        self.rope_theta = float(rope_theta)
        self.q_proj = nn.Linear(d_model, d_model, bias=False)
        self.k_proj = nn.Linear(d_model, d_model, bias=False)
        self.v_proj = nn.Linear(d_model, d_model, bias=False)
        self.o_proj = nn.Linear(d_model, d_model, bias=False)

    # ------------------------------------------------------------------ state
    def init_state(self, batch_size: int, device, dtype) -> dict[str, Tensor]:
        H, W, dh = self.num_heads, self.cache_slots, self.head_dim
        return {
            "k": torch.zeros(batch_size, H, W, dh, device=device, dtype=dtype),
            "v": torch.zeros(batch_size, H, W, dh, device=device, dtype=dtype),
            "len": torch.zeros(batch_size, dtype=torch.long, device=device),
            "pos": torch.zeros(batch_size, dtype=torch.long, device=device),
        }

    def _heads(self, t: Tensor) -> Tensor:
        """[B, T, D] -> [B, H, T, dh]."""
        B, T, _ = t.shape
        return t.view(B, T, self.num_heads, self.head_dim).transpose(1, 2)

    # --------------------------------------------------------- training form
    def forward(
        self, x: Tensor, state: dict[str, Tensor] | None, episode_start: Tensor
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """x [B, T, D], episode_start bool [B, T] -> y [B, T, D], state after token T-1.

        One masked attention over [cache slots ; T new tokens]: keys of length W + T. ``state=None``
        means an empty cache (positions from 0), and the W cache slots are left out of the
        attention altogether (the Transformer's recompute mode re-runs windows this way).
        """
        B, T, D = x.shape
        W, l = self.cache_slots, self.context_length
        dev = x.device
        if state is None:
            state = self.init_state(B, dev, x.dtype)
            Wc = 0  # cache slots taking part in the attention
        else:
            Wc = W
        idx = torch.arange(T, device=dev)
        # segment of each token: number of starts up to and including it (0 = continues the cache's episode)
        seg = episode_start.long().cumsum(1)  # [B, T]
        last_start = torch.where(episode_start, idx, -1).cummax(1).values  # [B, T]
        pos = torch.where(last_start >= 0, idx - last_start, state["pos"][:, None] + idx)  # [B, T]

        cos, sin = rope_angles(pos, self.head_dim, self.rope_theta, x.dtype)  # [B, T, dh]
        cos, sin = cos[:, None], sin[:, None]
        q = apply_rope(self._heads(self.q_proj(x)), cos, sin)
        k = apply_rope(self._heads(self.k_proj(x)), cos, sin)
        v = self._heads(self.v_proj(x))

        k_all = torch.cat([state["k"], k], dim=2)  # [B, H, W+T, dh]
        v_all = torch.cat([state["v"], v], dim=2)
        # key time index relative to the first new token: cache slot j -> j - W
        tau = torch.arange(W + T, device=dev) - W  # [W+T]
        key_seg = torch.cat([torch.zeros(B, W, dtype=torch.long, device=dev), seg], dim=1)  # [B, W+T]
        cache_valid = torch.arange(W, device=dev)[None, :] >= (W - state["len"])[:, None]  # [B, W]
        key_valid = torch.cat([cache_valid, torch.ones(B, T, dtype=torch.bool, device=dev)], dim=1)  # [B, W+T]
        t_q = idx[:, None]  # [T, 1]
        in_window = (tau[None, :] <= t_q) & (t_q - tau[None, :] < l)  # [T, W+T]
        mask = in_window[None] & key_valid[:, None, :] & (key_seg[:, None, :] == seg[:, :, None])  # [B, T, W+T]

        a = W - Wc  # first key taking part
        o = F.scaled_dot_product_attention(q, k_all[:, :, a:], v_all[:, :, a:], attn_mask=mask[:, None, :, a:])
        y = self.o_proj(o.transpose(1, 2).reshape(B, T, D))  # o: [B, H, T, dh]

        # new cache: the last W keys that belong to the episode of the last token
        keep = key_valid & (key_seg == seg[:, -1:])  # [B, W+T]; a suffix of the keys
        keep = keep[:, keep.shape[1] - W:]  # [B, W]
        km = keep[:, None, :, None]
        new_state = {
            "k": torch.where(km, k_all[:, :, k_all.shape[2] - W:], 0.0),
            "v": torch.where(km, v_all[:, :, v_all.shape[2] - W:], 0.0),
            "len": keep.sum(1),
            "pos": pos[:, -1] + 1,
        }
        return y, new_state

    # ----------------------------------------------------------- acting form
    def step(self, x: Tensor, state: dict[str, Tensor], episode_start: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """x [B, D], episode_start bool [B] -> y [B, D]: attend over the cached W slots plus itself.

        Memory traffic is what an acting step costs at large B*l, so the cache is read once by the two
        products (scores over the cache and over the new token are joined only as [B, H, 1, W+1]
        probabilities, never by concatenating keys) and written once into the new state.
        """
        B, D = x.shape
        W = self.cache_slots
        dev = x.device
        fresh = episode_start
        length = torch.where(fresh, 0, state["len"])  # a fresh row's cache is masked out entirely
        pos = torch.where(fresh, 0, state["pos"])

        cos, sin = rope_angles(pos, self.head_dim, self.rope_theta, x.dtype)  # [B, dh]
        cos, sin = cos[:, None, None], sin[:, None, None]
        x1 = x[:, None]
        q = apply_rope(self._heads(self.q_proj(x1)), cos, sin)  # [B, H, 1, dh]
        k = apply_rope(self._heads(self.k_proj(x1)), cos, sin)
        v = self._heads(self.v_proj(x1))

        k_old, v_old = state["k"], state["v"]  # [B, H, W, dh]
        valid = torch.arange(W, device=dev)[None, :] >= (W - length)[:, None]  # [B, W]
        scale = self.head_dim ** -0.5
        s_cache = (q @ k_old.transpose(-1, -2)) * scale  # [B, H, 1, W]
        s_cache = s_cache.masked_fill(~valid[:, None, None, :], float("-inf"))
        s_self = (q @ k.transpose(-1, -2)) * scale  # [B, H, 1, 1]
        p = torch.softmax(torch.cat([s_cache, s_self], dim=-1), dim=-1)
        o = p[..., :W] @ v_old + p[..., W:] @ v  # [B, H, 1, dh]; masked slots have p = 0 exactly
        y = self.o_proj(o.reshape(B, D))

        # drop the oldest slot (invalid, hence zero, or out of the window); zero what a reset cut off
        keep = valid[:, 1:, None].to(x.dtype)[:, None]  # [B, 1, W-1, 1]
        new_state = {
            "k": self._shift_in(k_old, keep, k),
            "v": self._shift_in(v_old, keep, v),
            "len": torch.clamp(length + 1, max=W),
            "pos": pos + 1,
        }
        return y, new_state

    @staticmethod
    def _shift_in(old: Tensor, keep: Tensor, new: Tensor) -> Tensor:
        """[old[:, :, 1:] * keep ; new] along the slot dim, in one pass when no gradient is needed."""
        if old.shape[2] == 0:
            return old
        if (torch.is_grad_enabled() and (old.requires_grad or new.requires_grad or keep.requires_grad)
                or torch.compiler.is_compiling()):   # compiled (lanav.policy.compiled): the compiler fuses the cat
            return torch.cat([old[:, :, 1:] * keep, new], dim=2)
        out = torch.empty_like(old)
        torch.mul(old[:, :, 1:], keep, out=out[:, :, :-1])
        out[:, :, -1:] = new
        return out

    # ------------------------------------------------------------------- cost
    def flops_per_step(self, window: int | None = None) -> int:
        """Matmul FLOPs of one acting step for one row with a full window of ``window`` (default l) keys:
        q, k, v, o projections 4 * 2*d*d, scores q.K^T 2*window*d, weighted sum of values 2*window*d.
        RoPE, softmax and masking (elementwise) are not counted."""
        n = self.context_length if window is None else window
        d = self.d_model
        return 4 * 2 * d * d + 2 * 2 * n * d
