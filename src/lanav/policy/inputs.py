"""The policy's per-step inputs after encoding, as the trainer stores them in rollouts.

Frozen encoders' outputs are stored (SigLIP features: computed once, at acting time); a trainable
image encoder's input is stored instead (uint8 frames: the CNN runs again in the update so it learns).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class PolicyInputs:
    """Encoded observations with leading dims ``[*batch]`` ([B] per step, [B, T] for sequences).

    Attributes:
        image: uint8 frames ``[*batch, H, W, 3]`` when the image encoder is trainable, else float
            features ``[*batch, Dv]``.
        goal: float32 goal-text embeddings ``[*batch, Dg]``.
        prev_action: int64 ``[*batch]``, the previous action in -1..5 (-1 at an episode start).
    """

    image: Tensor
    goal: Tensor
    prev_action: Tensor

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.prev_action.shape)

    def map(self, fn) -> "PolicyInputs":
        return PolicyInputs(fn(self.image), fn(self.goal), fn(self.prev_action))

    def to(self, device) -> "PolicyInputs":
        return self.map(lambda t: t.to(device))

    def __getitem__(self, idx) -> "PolicyInputs":
        """Index the leading dims (rows of a rollout, a time slice, ...)."""
        return self.map(lambda t: t[idx])

    def flatten(self) -> "PolicyInputs":
        """[*batch, ...] -> [prod(batch), ...]."""
        n = len(self.batch_shape)
        return self.map(lambda t: t.reshape(-1, *t.shape[n:]))

    @staticmethod
    def stack(items: list["PolicyInputs"], dim: int = 1) -> "PolicyInputs":
        """Stack per-step inputs [B] along a new time dim (default: [B, T])."""
        if not items:
            raise ValueError("PolicyInputs.stack needs at least one item")
        return PolicyInputs(
            torch.stack([i.image for i in items], dim),
            torch.stack([i.goal for i in items], dim),
            torch.stack([i.prev_action for i in items], dim),
        )

    @staticmethod
    def cat(items: list["PolicyInputs"], dim: int = 0) -> "PolicyInputs":
        if not items:
            raise ValueError("PolicyInputs.cat needs at least one item")
        return PolicyInputs(
            torch.cat([i.image for i in items], dim),
            torch.cat([i.goal for i in items], dim),
            torch.cat([i.prev_action for i in items], dim),
        )
