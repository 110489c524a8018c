"""What the policy asks of an encoder.

Image encoders are ``nn.Module``s mapping RGB frames ``[B, H, W, 3]`` (uint8 0..255, or float 0..1)
to features ``[B, out_dim]``; ``trainable`` says whether they learn with the policy (the offline CNN)
or are frozen (SigLIP), in which case the trainer may cache their features in the rollout.

Text encoders map goal strings to ``[N, out_dim]`` float32 embeddings; they are always frozen, and the
policy wraps them in ``CachedTextEncoder`` so that each distinct goal string is encoded once.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch
from torch import Tensor, nn


class ImageEncoder(nn.Module):
    """Base class: subclasses set ``out_dim`` and ``trainable`` and implement ``forward``."""

    out_dim: int
    trainable: bool

    def forward(self, rgb: Tensor) -> Tensor:  # pragma: no cover - interface
        raise NotImplementedError


@runtime_checkable
class TextEncoder(Protocol):
    """``encode(texts) -> Tensor [len(texts), out_dim]`` (float32, any device)."""

    out_dim: int

    def encode(self, texts: list[str]) -> Tensor: ...


def rgb_unit_scale(rgb: Tensor) -> float:
    """What maps a frame's values to 0..1: 1 / 255 for uint8 (0..255), 1 for floating point (already 0..1);
    ValueError for any other dtype."""
    if rgb.dtype == torch.uint8:
        return 1.0 / 255.0
    if not rgb.is_floating_point():
        raise ValueError(f"rgb must be uint8 (0..255) or floating point (0..1), got {rgb.dtype}")
    return 1.0


def rgb_to_float(rgb: Tensor) -> Tensor:
    """[B, H, W, 3] uint8 (0..255) or float (0..1) -> float [B, 3, H, W] in 0..1 (channels first)."""
    if not isinstance(rgb, Tensor):
        raise ValueError(f"rgb must be a torch.Tensor [B, H, W, 3], got {type(rgb).__name__}")
    if rgb.dim() != 4 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must have shape [B, H, W, 3], got {tuple(rgb.shape)}")
    rgb_unit_scale(rgb)   # the dtype check
    x = rgb.permute(0, 3, 1, 2)
    return x.float() / 255.0 if rgb.dtype == torch.uint8 else x
