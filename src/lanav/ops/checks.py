"""Shape checks shared by the kernels: clear ValueErrors naming what was expected and what was given."""

from __future__ import annotations

from torch import Tensor


def check_qkv(q: Tensor, k: Tensor, v: Tensor) -> tuple[int, int, int, int, int]:
    """q, k [B,T,H,K], v [B,T,H,V], all floating point; returns (B, T, H, K, V)."""
    for name, x in (("q", q), ("k", k), ("v", v)):
        if not isinstance(x, Tensor) or x.dim() != 4:
            got = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
            raise ValueError(f"{name} must be a 4-D tensor [B, T, H, D], got {got}")
        if not x.is_floating_point():
            raise ValueError(f"{name} must be floating point, got {x.dtype}")
    B, T, H, K = q.shape
    if tuple(k.shape) != (B, T, H, K):
        raise ValueError(f"k must have the shape of q {tuple(q.shape)}, got {tuple(k.shape)}")
    if tuple(v.shape[:3]) != (B, T, H):
        raise ValueError(f"v must have shape [B, T, H, V] = [{B}, {T}, {H}, V], got {tuple(v.shape)}")
    if T < 1:
        raise ValueError("sequences must have at least one token (T >= 1)")
    return B, T, H, K, v.shape[-1]


def check_gate(x: Tensor | None, name: str, B: int, T: int, H: int, optional: bool) -> None:
    """A per-token, per-head gate [B, T, H]."""
    if x is None:
        if optional:
            return
        raise ValueError(f"{name} is required: a tensor [B, T, H] = [{B}, {T}, {H}]")
    if not isinstance(x, Tensor) or tuple(x.shape) != (B, T, H):
        got = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
        raise ValueError(f"{name} must have shape [B, T, H] = [{B}, {T}, {H}], got {got}")


def check_state(s: Tensor | None, shape: tuple[int, ...], name: str = "initial_state") -> None:
    if s is None:
        return
    if not isinstance(s, Tensor) or tuple(s.shape) != tuple(shape):
        got = tuple(s.shape) if isinstance(s, Tensor) else type(s).__name__
        raise ValueError(f"{name} must have shape {list(shape)}, got {got}")
