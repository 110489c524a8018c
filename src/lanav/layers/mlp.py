"""SwiGLU feed-forward block (LLaMA style): down( silu(gate(x)) * up(x) ), no biases."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


class SwiGLU(nn.Module):
    """x [..., d_model] -> [..., d_model] through a hidden width ``hidden``.

    Three bias-free projections (gate, up: d -> hidden; down: hidden -> d), as in LLaMA's MLP.
    """

    def __init__(self, d_model: int, hidden: int):
        super().__init__()
        if d_model < 1 or hidden < 1:
            raise ValueError(f"SwiGLU needs positive d_model and hidden, got d_model={d_model}, hidden={hidden}")
        self.d_model = d_model
        self.hidden = hidden
        self.gate = nn.Linear(d_model, hidden, bias=False)
        self.up = nn.Linear(d_model, hidden, bias=False)
        self.down = nn.Linear(hidden, d_model, bias=False)

    def forward(self, x: Tensor) -> Tensor:
        return self.down(F.silu(self.gate(x)) * self.up(x))

    def flops_per_token(self) -> int:
        """Matmul FLOPs for one token (2*m*n*k convention): three d x hidden products; the SiLU and the
        elementwise product are not counted."""
        return 2 * 3 * self.d_model * self.hidden
