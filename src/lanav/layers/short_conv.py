"""Causal depthwise short convolution (kernel 4, SiLU) that obeys episode starts, and the q/k/v input path.

``ShortConv``: y_t = SiLU(sum_{i=0}^{k-1} w[c, i] * x_{t-i}) per channel c, where x_{t-i} counts only if it is
in the same episode as t (the window is cut at starts) -- before the call it comes from a per-row cache of
the last k-1 inputs (zeros right after a start). ``w[:, 0]`` weights the current token. No bias (as fla).

``QKVInput``: the q/k/v projections (no bias) of the linear-attention family, optionally followed by a
ShortConv on each of q, k, v (``use_short_conv``; off by default to match paper S1). Without the conv the
projections are returned raw and the mixer applies its own feature map; with it the conv's SiLU output is
returned (the mixer still applies its feature map / normalisation on top).

State keys (batch-first): ``conv_q``, ``conv_k``, ``conv_v`` of shape [B, k-1, channels], oldest first.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class ShortConv(nn.Module):
    """Depthwise causal conv over time on x [B, T, channels] with SiLU, episode-aware."""

    def __init__(self, channels: int, kernel_size: int = 4):
        super().__init__()
        if kernel_size < 1:
            raise ValueError(f"kernel_size must be >= 1, got {kernel_size}")
        self.channels = channels
        self.kernel_size = kernel_size
        # weight[c, i] multiplies x_{t-i}; init as nn.Conv1d (uniform, bound 1/sqrt(fan_in = kernel_size)).
        bound = 1.0 / math.sqrt(kernel_size)
        self.weight = nn.Parameter(torch.empty(channels, kernel_size).uniform_(-bound, bound))

    def init_cache(self, batch_size: int, device, dtype) -> Tensor:
        return torch.zeros(batch_size, self.kernel_size - 1, self.channels, device=device, dtype=dtype)

    def forward(self, x: Tensor, cache: Tensor, episode_start: Tensor | None) -> tuple[Tensor, Tensor]:
        """x [B, T, C]; cache [B, k-1, C]; episode_start bool [B, T] or None -> (y [B, T, C], new cache)."""
        B, T, C = x.shape
        km1 = self.kernel_size - 1
        xp = torch.cat([cache.to(x.dtype), x], dim=1)  # [B, k-1+T, C]; xp[:, km1 + t] = x_t
        if episode_start is not None and bool(episode_start.any()):
            # age_t = tokens since the latest start at or before t (large if none in this call): lag i is
            # allowed iff i <= age_t.
            t_idx = torch.arange(T, device=x.device)
            last = torch.where(episode_start, t_idx, torch.full_like(t_idx, -(km1 + 1))).cummax(dim=1).values
            age = t_idx - last  # [B, T]
        else:
            age = None
        y = x * self.weight[:, 0]
        for i in range(1, self.kernel_size):
            term = xp[:, km1 - i:km1 - i + T] * self.weight[:, i]
            if age is not None:
                term = term * (age >= i).unsqueeze(-1).to(x.dtype)
            y = y + term
        new_cache = xp[:, T:]  # the last k-1 inputs (x_{T-k+1} .. x_{T-1})
        if age is not None and km1 > 0:
            # keep cached inputs only if they are in the episode of the last token: lag j = km1 - slot.
            lag = torch.arange(km1, 0, -1, device=x.device) - 1  # slot s holds lag km1-1-s
            new_cache = new_cache * (lag.unsqueeze(0) <= age[:, -1:]).unsqueeze(-1).to(x.dtype)
        return F.silu(y), new_cache

    def step(self, x: Tensor, cache: Tensor, episode_start: Tensor | None) -> tuple[Tensor, Tensor]:
        """x [B, C]; cache [B, k-1, C]; episode_start bool [B] or None -> (y [B, C], new cache)."""
        if episode_start is not None:
            cache = cache * (~episode_start).to(cache.dtype)[:, None, None]
        window = torch.cat([cache.to(x.dtype), x.unsqueeze(1)], dim=1)  # [B, k, C], oldest first
        y = (window * self.weight.flip(-1).T.unsqueeze(0)).sum(1)
        return F.silu(y), window[:, 1:]

    def flops_per_step(self) -> int:
        """2 * kernel_size * channels (one multiply-add per tap and channel)."""
        return 2 * self.kernel_size * self.channels


class QKVInput(nn.Module):
    """q, k, v = projections of z [.., D] (no bias), each optionally through a ShortConv."""

    KEYS = ("conv_q", "conv_k", "conv_v")

    def __init__(self, d_model: int, q_dim: int, k_dim: int, v_dim: int, use_short_conv: bool = False,
                 conv_size: int = 4):
        super().__init__()
        self.dims = (q_dim, k_dim, v_dim)
        self.q_proj = nn.Linear(d_model, q_dim, bias=False)
        self.k_proj = nn.Linear(d_model, k_dim, bias=False)
        self.v_proj = nn.Linear(d_model, v_dim, bias=False)
        self.use_short_conv = bool(use_short_conv)
        self.convs = nn.ModuleList([ShortConv(d, conv_size) for d in self.dims]) if self.use_short_conv else None

    def init_state(self, batch_size: int, device, dtype) -> dict[str, Tensor]:
        if not self.use_short_conv:
            return {}
        return {key: c.init_cache(batch_size, device, dtype) for key, c in zip(self.KEYS, self.convs)}

    def forward(self, z: Tensor, state: dict[str, Tensor], episode_start: Tensor | None
                ) -> tuple[tuple[Tensor, Tensor, Tensor], dict[str, Tensor]]:
        """z [B, T, D] -> ((q, k, v) each [B, T, dim], new conv state)."""
        qkv = (self.q_proj(z), self.k_proj(z), self.v_proj(z))
        if not self.use_short_conv:
            return qkv, {}
        outs, new = [], {}
        for x, key, conv in zip(qkv, self.KEYS, self.convs):
            y, new[key] = conv(x, state[key], episode_start)
            outs.append(y)
        return tuple(outs), new

    def step(self, z: Tensor, state: dict[str, Tensor], episode_start: Tensor | None
             ) -> tuple[tuple[Tensor, Tensor, Tensor], dict[str, Tensor]]:
        """z [B, D] -> ((q, k, v) each [B, dim], new conv state)."""
        return self.conv_step((self.q_proj(z), self.k_proj(z), self.v_proj(z)), state, episode_start)

    def conv_step(self, qkv: tuple[Tensor, Tensor, Tensor], state: dict[str, Tensor], episode_start: Tensor | None
                  ) -> tuple[tuple[Tensor, Tensor, Tensor], dict[str, Tensor]]:
        """The conv part of :meth:`step` on projections computed elsewhere (the mixers' fused projection):
        (q, k, v) each [B, dim] -> (the same, through the convs if any; new conv state)."""
        if not self.use_short_conv:
            return tuple(qkv), {}
        outs, new = [], {}
        for x, key, conv in zip(qkv, self.KEYS, self.convs):
            y, new[key] = conv.step(x, state[key], episode_start)
            outs.append(y)
        return tuple(outs), new

    def activate_step(self, q: Tensor, k: Tensor, v: Tensor, state: dict[str, Tensor], episode_start: Tensor | None
                      ) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        """The delta-rule mixers' one-token q/k activation: (q, k, v) each [B, dim] -> (qk [B, 2, dim] after the
        short conv's SiLU, or a plain SiLU without it; v; new conv state)."""
        if self.use_short_conv:
            (q, k, v), conv_state = self.conv_step((q, k, v), state, episode_start)
            return torch.stack([q, k], dim=1), v, conv_state
        return F.silu(torch.stack([q, k], dim=1)), v, {}

    def flops_per_step(self, d_model: int) -> int:
        """2 * d_model * (q_dim + k_dim + v_dim) for the projections, plus the convs'."""
        f = 2 * d_model * sum(self.dims)
        if self.use_short_conv:
            f += sum(c.flops_per_step() for c in self.convs)
        return f
