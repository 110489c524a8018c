"""The backbone state: a flat mapping of named tensors whose dim 0 is the batch (environment) row.

Every backbone returns one of these from ``initial_state`` / ``forward`` / ``step``. Because every
tensor is batch-first, a trainer can take rows (``state[idx]``), overwrite rows (``state[idx] = other``),
or reset rows (``state.masked_fill_rows(mask, fresh)``) without knowing what the backbone keeps
(recurrent matrices, a KV cache with per-row lengths, a convolution window, GRU hidden states).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import torch
from torch import Tensor


@dataclass
class State:
    """Backbone memory for a batch of rows.

    Attributes:
        kind: name of the backbone (and its shape signature) that made it, checked on use so that a
            state from another backbone is rejected with a clear error.
        tensors: name -> tensor with shape [B, ...]; all share B.
    """

    kind: str
    tensors: dict[str, Tensor] = field(default_factory=dict)

    # ------------------------------------------------------------------ shape
    @property
    def batch_size(self) -> int:
        if not self.tensors:
            raise ValueError(f"state of {self.kind!r} holds no tensors")
        return next(iter(self.tensors.values())).shape[0]

    def __iter__(self) -> Iterator[str]:
        return iter(self.tensors)

    def __contains__(self, key: str) -> bool:
        return key in self.tensors

    def __len__(self) -> int:
        return len(self.tensors)

    def get(self, key: str) -> Tensor:
        return self.tensors[key]

    # ----------------------------------------------------------- row access
    def __getitem__(self, idx) -> "State":
        """Rows ``idx`` (int, slice, bool mask or index tensor) of every tensor; an int keeps dim 0."""
        if isinstance(idx, str):
            return self.tensors[idx]  # type: ignore[return-value]
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        return State(self.kind, {k: v[idx] for k, v in self.tensors.items()})

    def __setitem__(self, idx, other: "State") -> None:
        """In-place: rows ``idx`` take the values of ``other`` (same kind)."""
        if isinstance(idx, str):
            raise TypeError("assign State rows, not single tensors")
        self._check_compatible(other)
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        for k, v in self.tensors.items():
            v[idx] = other.tensors[k].to(v.dtype)

    def where_rows(self, mask: Tensor, other: "State") -> "State":
        """Out of place: rows where ``mask`` [B] is True come from ``other``, the rest from self."""
        self._check_compatible(other)
        out = {}
        for k, v in self.tensors.items():
            m = mask.to(v.device).view(-1, *([1] * (v.dim() - 1)))
            out[k] = torch.where(m, other.tensors[k].to(v.dtype), v)
        return State(self.kind, out)

    @staticmethod
    def cat(states: list["State"]) -> "State":
        """Concatenate states of one kind along the batch dim."""
        if not states:
            raise ValueError("State.cat needs at least one state")
        for s in states[1:]:
            states[0]._check_compatible(s)
        return State(states[0].kind, {k: torch.cat([s.tensors[k] for s in states]) for k in states[0].tensors})

    # --------------------------------------------------------------- utility
    def map(self, fn) -> "State":
        return State(self.kind, {k: fn(v) for k, v in self.tensors.items()})

    def detach(self) -> "State":
        return self.map(lambda t: t.detach())

    def clone(self) -> "State":
        return self.map(lambda t: t.clone())

    def to(self, *args, **kwargs) -> "State":
        """Like Tensor.to; floating dtypes convert only float tensors (integer counters keep theirs)."""
        def conv(t: Tensor) -> Tensor:
            if not t.is_floating_point():
                kw = {k: v for k, v in kwargs.items() if k != "dtype"}
                a = [x for x in args if not isinstance(x, torch.dtype)]
                return t.to(*a, **kw)
            return t.to(*args, **kwargs)
        return self.map(conv)

    @property
    def device(self) -> torch.device:
        return next(iter(self.tensors.values())).device

    def state_dict(self) -> dict[str, Tensor]:
        """Flat dict for saving (e.g. into a checkpoint); ``State.from_state_dict`` inverts it."""
        return {f"{self.kind}/{k}": v for k, v in self.tensors.items()}

    @staticmethod
    def from_state_dict(d: dict[str, Tensor]) -> "State":
        kinds = {k.split("/", 1)[0] for k in d}
        if len(kinds) != 1:
            raise ValueError(f"state dict mixes kinds {sorted(kinds)}")
        kind = kinds.pop()
        return State(kind, {k.split("/", 1)[1]: v for k, v in d.items()})

    # ------------------------------------------------------------ validation
    def _check_compatible(self, other: "State") -> None:
        if not isinstance(other, State):
            raise ValueError(f"expected a State, got {type(other).__name__}")
        if other.kind != self.kind or set(other.tensors) != set(self.tensors):
            raise ValueError(f"state kinds differ: expected {self.kind!r}, got {other.kind!r}")

    def validate(self, kind: str, batch_size: int, device: torch.device | None = None) -> None:
        """Raise ValueError unless this state was made by backbone ``kind`` for ``batch_size`` rows."""
        if self.kind != kind:
            raise ValueError(f"state is from backbone {self.kind!r}, expected one from {kind!r}")
        for k, v in self.tensors.items():
            if v.shape[0] != batch_size:
                raise ValueError(
                    f"state tensor {k!r} has batch size {v.shape[0]}, expected {batch_size} (the batch of x)"
                )
            if device is not None and v.device.type != torch.device(device).type:
                raise ValueError(f"state tensor {k!r} is on {v.device}, expected {device} (the device of x)")
