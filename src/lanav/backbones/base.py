"""The interface every policy backbone implements, and the input checks they share.

    state = bb.initial_state(batch_size, device=..., dtype=...)
    y, state = bb(x, state, episode_start)              # x [B, T, D]; episode_start bool [B, T]
    y_t, state = bb.step(x_t, state, episode_start_t)   # x_t [B, D]; episode_start_t bool [B]

``episode_start[b, t]`` True: token t of row b begins a new episode, so nothing from before t in row b
may reach any output at or after t. ``state=None`` means ``initial_state``; ``episode_start=None``
means no starts inside the call (the state carries on).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lanav.backbones.state import State


class Backbone(nn.Module):
    """Base class: subclasses implement ``_initial_state``, ``_forward`` and ``_step``."""

    name: str = "backbone"

    def __init__(self, d_model: int, n_layers: int):
        super().__init__()
        self.d_model = d_model
        self.n_layers = n_layers

    # ---- public API (validated) ------------------------------------------------
    def initial_state(self, batch_size: int, device=None, dtype=None) -> State:
        if not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        p = next(self.parameters())
        return self._initial_state(batch_size, device or p.device, dtype or p.dtype)

    def forward(self, x: Tensor, state: State | None = None, episode_start: Tensor | None = None):
        x, state, episode_start = self.check_sequence(x, state, episode_start)
        return self._forward(x, state, episode_start)

    def step(self, x_t: Tensor, state: State | None = None, episode_start_t: Tensor | None = None):
        x_t, state, episode_start_t = self.check_step(x_t, state, episode_start_t)
        return self._step(x_t, state, episode_start_t)

    # ---- to implement ----------------------------------------------------------
    def _initial_state(self, batch_size: int, device, dtype) -> State:
        raise NotImplementedError

    def _forward(self, x: Tensor, state: State, episode_start: Tensor) -> tuple[Tensor, State]:
        raise NotImplementedError

    def _step(self, x_t: Tensor, state: State, episode_start_t: Tensor) -> tuple[Tensor, State]:
        raise NotImplementedError

    def flops_per_action(self) -> int:
        """Matmul FLOPs of one acting step for one row (see ``lanav.backbones.cost``)."""
        raise NotImplementedError

    # ---- validation ------------------------------------------------------------
    def _check_x(self, x: Tensor, rank: int, what: str) -> None:
        if not isinstance(x, Tensor):
            raise ValueError(f"{what} must be a torch.Tensor, got {type(x).__name__}")
        if x.dim() != rank or x.shape[-1] != self.d_model:
            shape = "[B, T, D]" if rank == 3 else "[B, D]"
            raise ValueError(f"{what} must have shape {shape} with D={self.d_model}, got {tuple(x.shape)}")
        if not x.is_floating_point():
            raise ValueError(f"{what} must be floating point, got {x.dtype}")
        p = next(self.parameters())
        if x.device.type != p.device.type:
            raise ValueError(f"{what} is on {x.device}, but the backbone's parameters are on {p.device}")
        # Under autocast the parameters' dtype need not match; otherwise a mismatch would only surface
        # as a matmul error deep inside a layer.
        if x.dtype != p.dtype and not torch.is_autocast_enabled(x.device.type):
            raise ValueError(f"{what} has dtype {x.dtype}, but the backbone's parameters are {p.dtype}")

    def _check_start(self, s: Tensor | None, shape: tuple[int, ...], device, what: str) -> Tensor:
        if s is None:
            return torch.zeros(shape, dtype=torch.bool, device=device)
        if not isinstance(s, Tensor):
            raise ValueError(f"{what} must be a bool tensor of shape {list(shape)}, got {type(s).__name__}")
        if s.dtype != torch.bool:
            raise ValueError(f"{what} must have dtype torch.bool, got {s.dtype}")
        if tuple(s.shape) != tuple(shape):
            raise ValueError(f"{what} must have shape {list(shape)} (the leading dims of x), got {list(s.shape)}")
        if s.device.type != torch.device(device).type:
            raise ValueError(f"{what} is on {s.device}, expected {device} (the device of x)")
        return s

    def _check_state(self, state: State | None, batch: int, x: Tensor) -> State:
        if state is None:
            return self.initial_state(batch, device=x.device, dtype=x.dtype)
        if not isinstance(state, State):
            raise ValueError(f"state must be a lanav State (from initial_state), got {type(state).__name__}")
        state.validate(self.state_kind, batch, x.device)
        return state

    @property
    def state_kind(self) -> str:
        """Identifies which backbone (and shape) a state belongs to."""
        return f"{self.name}(d={self.d_model},L={self.n_layers})"

    def check_sequence(self, x, state, episode_start):
        self._check_x(x, 3, "x")
        B, T, _ = x.shape
        episode_start = self._check_start(episode_start, (B, T), x.device, "episode_start")
        return x, self._check_state(state, B, x), episode_start

    def check_step(self, x_t, state, episode_start_t):
        self._check_x(x_t, 2, "x_t")
        B = x_t.shape[0]
        episode_start_t = self._check_start(episode_start_t, (B,), x_t.device, "episode_start_t")
        return x_t, self._check_state(state, B, x_t), episode_start_t
