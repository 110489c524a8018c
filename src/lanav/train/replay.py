"""DAgger's aggregated dataset, bounded: the last few rollouts' rows beside the current one.

    replay = RolloutReplay(capacity=3)
    rows = replay.view(buffer)          # current + up to 3 past rollouts, as one buffer of rows
    dagger_update(policy, opt, rows, ...)
    replay.push(buffer)                 # keep a copy of this rollout's rows for the next updates

DAgger (Ross et al. 2011) trains on the union of every iteration's (state, expert label) pairs; the
update here otherwise sees only the rollout just collected. A bounded ring of past rollouts gives
the union of the last ``capacity + 1`` rollouts, labels included, at the cost of an update over more
rows (the same cost as more epochs over one rollout: ``epochs`` passes over ``capacity + 1``
rollouts cost ``capacity + 1`` times one pass).

What is kept of a rollout is what the DAgger loss reads (``RolloutBuffer.rows``): the stored policy
inputs (frozen image features, goal embeddings, previous actions), the expert's labels, episode
starts, validity, the executed actions and the backbone state before the rollout (``state0``). A
past rollout's ``state0`` was computed by the weights of its time, so its rows restart from a
slightly stale memory; a DAgger loss needs no exactness (PPO never uses a replay).

Resuming stays bit-exact if the replay is cleared where the trainer re-seeds (segment starts): a
resumed run starts there with an empty replay too.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import torch
from torch import Tensor


def _cat(values: list[Any]) -> Any:
    first = values[0]
    if isinstance(first, Tensor):
        return torch.cat(values, 0)
    cat = getattr(type(first), "cat", None)   # PolicyInputs.cat, State.cat: along the row dim
    if cat is None:
        raise ValueError(f"cannot concatenate replayed rows of type {type(first).__name__}")
    return cat(values)


class ReplayRows:
    """Rows of several rollouts as one buffer: ``num_envs`` rows, ``rows(idx)`` as ``RolloutBuffer.rows``."""

    def __init__(self, parts: list[dict[str, Any]]):
        if not parts:
            raise ValueError("ReplayRows needs at least one rollout")
        keys = set(parts[0])
        for p in parts[1:]:
            if set(p) != keys:
                raise ValueError(f"replayed rollouts hold different fields: {sorted(keys)} vs {sorted(p)}")
        self.rollouts = len(parts)
        self._rows = {k: _cat([p[k] for p in parts]) for k in parts[0]}
        self.num_envs = int(self._rows["expert"].shape[0])

    def rows(self, idx: Tensor) -> dict[str, Any]:
        return {k: v[idx] for k, v in self._rows.items()}


class RolloutReplay:
    """A ring of the last ``capacity`` rollouts' rows (module docstring)."""

    def __init__(self, capacity: int):
        if capacity < 0:
            raise ValueError(f"replay capacity must be >= 0 rollouts, got {capacity}")
        self.capacity = int(capacity)
        self._past: deque[dict[str, Any]] = deque(maxlen=max(self.capacity, 1))

    def __len__(self) -> int:
        return len(self._past) if self.capacity else 0

    def clear(self) -> None:
        self._past.clear()

    def push(self, buffer) -> None:
        """Keep a copy of ``buffer``'s rows (every row; indexing copies them)."""
        if self.capacity:
            self._past.append(buffer.rows(torch.arange(buffer.num_envs)))

    def view(self, buffer):
        """``buffer`` itself when nothing is kept, else its rows followed by the kept rollouts' rows."""
        if not len(self):
            return buffer
        return ReplayRows([buffer.rows(torch.arange(buffer.num_envs)), *self._past])
