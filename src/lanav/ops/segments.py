"""Episode starts inside a sequence, as masks the chunked kernels can use without a token loop.

Conventions shared by every kernel in ``lanav.ops``:

* ``episode_start``: bool ``[B, T]``; True at token t means the recurrent state is zero just before t
  (nothing from before t in that row may reach t or later). A start at t = 0 means ``initial_state`` is
  ignored for that row.
* ``cu_seqlens`` (fla / FlashAttention style): int ``[N + 1]`` offsets of N sequences packed into a
  batch of one. :func:`unpack_cu_seqlens` turns it into a right-padded batch ``[N, T_max]`` (padding at
  the end is neutral for every kernel here: beta = 0, g = 0, k = 0), which keeps fla's per-sequence
  initial and final states exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


def check_episode_start(episode_start: Tensor | None, B: int, T: int, device) -> Tensor | None:
    """Validate ``episode_start`` (None allowed) against the batch ``B`` and length ``T`` of the inputs."""
    if episode_start is None:
        return None
    if not isinstance(episode_start, Tensor):
        raise ValueError(f"episode_start must be a bool tensor [B, T], got {type(episode_start).__name__}")
    if episode_start.dtype != torch.bool:
        raise ValueError(f"episode_start must have dtype torch.bool, got {episode_start.dtype}")
    if tuple(episode_start.shape) != (B, T):
        raise ValueError(f"episode_start must have shape [B, T] = [{B}, {T}], got {list(episode_start.shape)}")
    return episode_start.to(device)


@dataclass
class ChunkSegments:
    """Per-chunk segment structure of the episode starts (all on the inputs' device).

    Attributes:
        same: bool ``[B, N, C, C]``; ``same[b, n, i, j]`` True iff tokens i and j of chunk n lie in the
            same episode segment (no start in (j, i] or (i, j]).
        first: bool ``[B, N, C]``; True iff token i is before the first start of chunk n, i.e. it still
            sees the state entering the chunk.
        last: bool ``[B, N, C]``; True iff token j is in the chunk's last segment (it reaches the state
            leaving the chunk).
        carry: bool ``[B, N]``; True iff the chunk has no start at all (the entering state survives it).
    """

    same: Tensor
    first: Tensor
    last: Tensor
    carry: Tensor


def chunk_segments(episode_start: Tensor, chunk_size: int) -> ChunkSegments:
    """Segment masks for ``episode_start`` [B, T] with T already a multiple of ``chunk_size``.

    seg_i = number of starts in the chunk up to and including i; tokens share a segment iff equal seg.
    """
    B, T = episode_start.shape
    if T % chunk_size:
        raise ValueError(f"chunk_segments needs T ({T}) to be a multiple of chunk_size ({chunk_size})")
    s = episode_start.view(B, T // chunk_size, chunk_size).to(torch.int32)
    seg = s.cumsum(-1)
    same = seg.unsqueeze(-1) == seg.unsqueeze(-2)
    first = seg == 0
    last = seg == seg[..., -1:]
    carry = seg[..., -1] == 0
    return ChunkSegments(same=same, first=first, last=last, carry=carry)


def pad_time(x: Tensor, pad: int, value: float | bool = 0) -> Tensor:
    """Pad dim 1 (time) of ``x`` [B, T, ...] at the end by ``pad`` entries of ``value``."""
    if pad == 0:
        return x
    shape = list(x.shape)
    shape[1] = pad
    return torch.cat([x, x.new_full(shape, value)], dim=1)


def check_cu_seqlens(cu_seqlens: Tensor, B: int, T: int) -> Tensor:
    """Validate fla-style offsets: 1-D int tensor starting at 0, non-decreasing, ending at T; batch 1."""
    if B != 1:
        raise ValueError(f"cu_seqlens needs the sequences packed into a batch of 1, got batch {B}")
    if not isinstance(cu_seqlens, Tensor) or cu_seqlens.dim() != 1 or cu_seqlens.numel() < 2:
        raise ValueError("cu_seqlens must be a 1-D integer tensor [N + 1] of offsets")
    if cu_seqlens.is_floating_point() or cu_seqlens.dtype == torch.bool:
        raise ValueError(f"cu_seqlens must be an integer tensor, got {cu_seqlens.dtype}")
    cu = cu_seqlens.to("cpu", torch.long)
    if int(cu[0]) != 0 or int(cu[-1]) != T or bool((cu[1:] < cu[:-1]).any()):
        raise ValueError(f"cu_seqlens must start at 0, be non-decreasing and end at T={T}, got {cu.tolist()}")
    return cu


def unpack_cu_seqlens(x: Tensor, cu: Tensor, value: float = 0.0) -> Tensor:
    """[1, T_total, ...] packed -> [N, T_max, ...] right-padded with ``value``."""
    lens = (cu[1:] - cu[:-1]).tolist()
    t_max = max(max(lens), 1)
    out = x.new_full((len(lens), t_max, *x.shape[2:]), value)
    for n, (a, ln) in enumerate(zip(cu[:-1].tolist(), lens)):
        out[n, :ln] = x[0, a:a + ln]
    return out


def pack_cu_seqlens(x: Tensor, cu: Tensor) -> Tensor:
    """Inverse of :func:`unpack_cu_seqlens`: [N, T_max, ...] -> [1, T_total, ...]."""
    lens = (cu[1:] - cu[:-1]).tolist()
    return torch.cat([x[n, :ln] for n, ln in enumerate(lens)], dim=0).unsqueeze(0)


def starts_to_cu_seqlens(episode_start: Tensor | None, B: int, T: int) -> tuple[Tensor, Tensor, Tensor]:
    """Split B rows of length T at their episode starts into packed sequences (for fla's varlen kernels).

    Returns:
        cu_seqlens: long [N + 1] offsets into the flattened ``B * T`` tokens (row boundaries included).
        first_of_row: long [N]; the row index of a segment if it is the row's first segment AND the row
            does not start an episode at t = 0 (so it inherits that row's initial state), else -1.
        last_of_row: long [B]; the index of each row's last segment (its state is the row's final state).
    """
    device = episode_start.device if episode_start is not None else torch.device("cpu")
    bound = torch.zeros(B, T, dtype=torch.bool, device=device)
    if episode_start is not None:
        bound |= episode_start
    bound[:, 0] = True
    flat = bound.reshape(-1).nonzero().squeeze(-1)
    cu = torch.cat([flat, flat.new_tensor([B * T])]).to(torch.long)
    row_of_seg = flat // T
    is_row_first = (flat % T) == 0
    inherits = is_row_first.clone()
    if episode_start is not None:
        inherits &= ~episode_start[:, 0][row_of_seg]
    first_of_row = torch.where(inherits, row_of_seg, torch.full_like(row_of_seg, -1))
    n_seg = bound.sum(-1)
    last_of_row = n_seg.cumsum(0) - 1
    return cu, first_of_row, last_of_row.to(torch.long)
