"""A LANav backbone state as habitat-baselines' recurrent hidden state, and back.

    layout = StateLayout.of(policy)                 # from policy.initial_state(1)
    h = layout.encode(state)                        # State [B] -> float32 [B, 1, layout.size]
    state = layout.decode(h)                        # float32 [B, 1, size] -> State [B] (same kind, dtypes)

habitat-baselines keeps a policy's memory as one float tensor ``[N, num_recurrent_layers,
recurrent_hidden_size]`` per step (its storage ``[T+1, N, layers, hidden]``, VER's aux buffer
``next_hidden_states`` ``[N, layers, hidden]``). A LANav :class:`~lanav.backbones.state.State` is a
mapping of named batch-first tensors (WSLA: per-layer matrices ``S`` [B, H, dk, dv]; the Transformer:
its KV window ``k``/``v`` [B, H, l-1, dh] and int64 counters ``len``/``pos``). The layout puts every
tensor's row, flattened, side by side in one float32 vector of ``size`` = sum of per-row element
counts (``num_recurrent_layers`` = 1). Integer counters are stored as float32, exactly: the layout
refuses (ValueError) a counter of magnitude >= 2**24, beyond which float32 would round it.

Sizes (``bytes_per_env``) at the paper's d = 512, 4 layers, fp32: WSLA 4 layers x S [16, 128, 128] x 4 B
= 4 MiB per env; the Transformer at l = 100: 4 layers x (k, v) [8, 99, 64] x 4 B + counters ~ 1.55 MiB.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lanav.backbones.state import State

_EXACT_INT = 2 ** 24


@dataclass(frozen=True)
class StateLayout:
    kind: str
    names: tuple[str, ...]
    shapes: tuple[tuple[int, ...], ...]     # per-row shape of each tensor
    dtypes: tuple[torch.dtype, ...]

    @staticmethod
    def of_state(template: State) -> "StateLayout":
        t = template.tensors
        return StateLayout(template.kind, tuple(t), tuple(tuple(v.shape[1:]) for v in t.values()),
                           tuple(v.dtype for v in t.values()))

    @staticmethod
    def of(policy) -> "StateLayout":
        """The layout of ``policy.initial_state``'s states (any LANav backbone)."""
        return StateLayout.of_state(policy.initial_state(1))

    @property
    def numels(self) -> tuple[int, ...]:
        return tuple(int(torch.Size(s).numel()) for s in self.shapes)

    @property
    def size(self) -> int:
        """Floats per env (habitat-baselines' ``recurrent_hidden_size``; ``num_recurrent_layers`` is 1)."""
        return sum(self.numels)

    @property
    def bytes_per_env(self) -> int:
        return 4 * self.size

    def encode(self, state: State) -> Tensor:
        if state.kind != self.kind or tuple(state.tensors) != self.names:
            raise ValueError(f"state of kind {state.kind!r} with tensors {list(state.tensors)} does not fit the layout "
                             f"of {self.kind!r} with tensors {list(self.names)}")
        parts = []
        for name, shape, dtype in zip(self.names, self.shapes, self.dtypes):
            v = state.tensors[name]
            if tuple(v.shape[1:]) != shape or v.dtype != dtype:
                raise ValueError(f"state tensor {name!r}: expected per-row shape {list(shape)} and {dtype}, "
                                 f"got {list(v.shape[1:])} and {v.dtype}")
            if not v.is_floating_point() and v.numel() and int(v.abs().max()) >= _EXACT_INT:
                raise ValueError(f"state counter {name!r} reached {int(v.abs().max())}, which float32 cannot hold "
                                 f"exactly (limit {_EXACT_INT})")
            parts.append(v.reshape(v.shape[0], -1).to(torch.float32))
        return torch.cat(parts, dim=1).unsqueeze(1)

    def decode(self, hidden: Tensor) -> State:
        if hidden.dim() != 3 or hidden.shape[1] != 1 or hidden.shape[2] != self.size:
            raise ValueError(f"recurrent hidden state must have shape [B, 1, {self.size}] for {self.kind!r}, "
                             f"got {list(hidden.shape)}")
        flat = hidden[:, 0]
        out, i = {}, 0
        for name, shape, dtype, n in zip(self.names, self.shapes, self.dtypes, self.numels):
            v = flat[:, i:i + n].reshape(flat.shape[0], *shape)
            out[name] = v.to(dtype) if dtype.is_floating_point else v.round().to(dtype)
            i += n
        return State(self.kind, out)


__all__ = ["StateLayout"]
