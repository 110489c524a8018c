"""GRU backbone: a stack of n_layers GRUs of width d (one ``nn.GRU``), no norms, no MLP.

State: ``h`` [B, n_layers, D] (batch-first; nn.GRU wants [n_layers, B, D]).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lanav.backbones.base import Backbone
from lanav.backbones.state import State


class GRUBackbone(Backbone):
    name = "gru"

    def __init__(self, d_model: int, n_layers: int, context_length: int | None = None):
        super().__init__(d_model, n_layers)
        self.context_length = context_length
        self.gru = nn.GRU(d_model, d_model, num_layers=n_layers, batch_first=True)

    def _initial_state(self, batch_size, device, dtype):
        return State(self.state_kind, {"h": torch.zeros(batch_size, self.n_layers, self.d_model, device=device, dtype=dtype)})

    def _forward(self, x: Tensor, state: State, episode_start: Tensor) -> tuple[Tensor, State]:
        """x [B, T, D] -> y [B, T, D] (top layer's output).

        nn.GRU runs over spans between the time indices where any row starts an episode; at a span
        boundary the starting rows' hidden states are zeroed. Without starts this is one nn.GRU call.
        """
        T = x.shape[1]
        h = state.get("h").transpose(0, 1).contiguous()  # [L, B, D]
        cut = torch.nonzero(episode_start.any(0)).flatten().tolist()
        bounds = sorted(set([0, *cut, T]))
        outs = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            if a in cut:
                h = torch.where(episode_start[:, a][None, :, None], 0.0, h)
            y, h = self.gru(x[:, a:b], h)
            outs.append(y)
        y = outs[0] if len(outs) == 1 else torch.cat(outs, dim=1)
        return y, State(self.state_kind, {"h": h.transpose(0, 1)})

    def _step(self, x_t: Tensor, state: State, episode_start_t: Tensor) -> tuple[Tensor, State]:
        """x_t [B, D] -> y_t [B, D]."""
        h = state.get("h").transpose(0, 1)
        h = torch.where(episode_start_t[None, :, None], 0.0, h).contiguous()
        y, h = self.gru(x_t[:, None], h)
        return y[:, 0], State(self.state_kind, {"h": h.transpose(0, 1)})

    def flops_per_action(self) -> int:
        """Matmul FLOPs of one step for one row: per layer the input and hidden products of the three
        gates, 2 * 3 * (d*d + d*d). Biases, sigmoids and the gate arithmetic are not counted."""
        d = self.d_model
        return self.n_layers * 2 * 3 * (d * d + d * d)
