"""The offline default image encoder: a small CNN trained with the policy.

Conv(k, s) -> GroupNorm -> ReLU blocks, an adaptive average pool of what is left of the image to a
``pool`` x ``pool`` grid (so any resolution works), then Linear -> ReLU to ``out_dim``. Input
normalisation is fixed: (x - 0.5) * 2.

Goal conditioning (``goal_dim > 0``, FiLM): every block's normalised activations are scaled and
shifted per channel by a linear map of the goal embedding, x <- x * (1 + gamma(g)) + beta(g), before
the ReLU. Why: the paper's SigLIP image features live in the text encoder's space, so "is the goal in
view, and where" is a near-linear read-out of [v; g]; a CNN trained from scratch has no such
alignment, and with plain concatenation the policy must learn the image x text interaction through
the fusion layer alone. FiLM lets the first block become a detector of the goal's appearance
(measured on the cpu preset: see README, "Main job results"). The maps start at zero, so a fresh
conditioned encoder computes exactly the unconditioned one.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lanav.encoders.base import ImageEncoder, rgb_to_float


class CNNImageEncoder(ImageEncoder):
    """rgb [B, H, W, 3] (uint8 or float 0..1) -> features [B, out_dim]; trainable."""

    trainable = True

    def __init__(self, channels=(32, 64, 64), kernel_sizes=(5, 3, 3), strides=(2, 2, 2), out_dim: int = 256,
                 norm: str = "group", pool: int = 2, goal_dim: int = 0):
        super().__init__()
        if not (len(channels) == len(kernel_sizes) == len(strides)) or not channels:
            raise ValueError(
                f"cnn channels, kernel_sizes and strides must be non-empty and of one length, got "
                f"{list(channels)}, {list(kernel_sizes)}, {list(strides)}"
            )
        if norm not in ("group", "none"):
            raise ValueError(f"cnn norm must be 'group' or 'none', got {norm!r}")
        if goal_dim < 0:
            raise ValueError(f"cnn goal_dim must be >= 0 (0: no goal conditioning), got {goal_dim}")
        self.goal_dim = int(goal_dim)
        self.blocks = nn.ModuleList()
        self.film = nn.ModuleList()
        c_in = 3
        for c, k, s in zip(channels, kernel_sizes, strides):
            conv = nn.Conv2d(c_in, c, k, stride=s, padding=k // 2)
            self.blocks.append(nn.Sequential(conv, nn.GroupNorm(max(1, c // 16), c)) if norm == "group" else conv)
            if self.goal_dim:
                f = nn.Linear(self.goal_dim, 2 * c)
                nn.init.zeros_(f.weight)
                nn.init.zeros_(f.bias)
                self.film.append(f)
            c_in = c
        if pool < 1:
            raise ValueError(f"cnn pool must be >= 1 (the side of the pooled grid), got {pool}")
        # a pooled grid (pool x pool) keeps the layout (left / right, floor / ceiling) that a global mean
        # loses: where the goal object is decides whether to turn
        self.pool = nn.AdaptiveAvgPool2d(pool)
        self.fc = nn.Sequential(nn.Linear(c_in * pool * pool, out_dim), nn.ReLU(inplace=True))
        self.out_dim = int(out_dim)

    @property
    def conditioned(self) -> bool:
        """True when ``forward`` needs the goal embedding."""
        return self.goal_dim > 0

    def forward(self, rgb: Tensor, goal: Tensor | None = None) -> Tensor:
        """rgb [B, H, W, 3]; goal [B, goal_dim] (required iff ``conditioned``) -> [B, out_dim]."""
        if self.conditioned:
            if goal is None or goal.dim() != 2 or goal.shape != (rgb.shape[0], self.goal_dim):
                got = None if goal is None else tuple(goal.shape)
                raise ValueError(f"goal-conditioned CNN needs goal [B, goal_dim] = [{rgb.shape[0]}, {self.goal_dim}], got {got}")
        elif goal is not None:
            raise ValueError("this CNN is not goal-conditioned (goal_dim = 0) but a goal was given")
        dt = self.fc[0].weight.dtype
        x = ((rgb_to_float(rgb) - 0.5) * 2.0).to(dt)
        for i, block in enumerate(self.blocks):
            x = block(x)
            if self.conditioned:
                gamma, beta = self.film[i](goal.to(dt)).chunk(2, dim=-1)
                x = x * (1.0 + gamma[:, :, None, None]) + beta[:, :, None, None]
            x = torch.relu(x)
        return self.fc(self.pool(x).flatten(1))
