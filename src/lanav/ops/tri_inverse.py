"""Inverse of a batch of unit lower-triangular matrices with batched matmuls only (the UT transform's T).

(I + A)^-1 for strictly-lower A [..., C, C], by recursive block inversion (bottom-up, log2 C levels):
    [[L11, 0], [L21, L22]]^-1 = [[L11^-1, 0], [-L22^-1 L21 L11^-1, L22^-1]]
starting from 1 x 1 diagonal blocks (inverse 1). Each level is two batched matmuls over all blocks of
that size, so any device works without a triangular-solve kernel; on CPU this is much faster
than ``torch.linalg.solve_triangular`` for many small systems. C that is not a power of two falls back to
``solve_triangular``.

Backward (hand-written, so autograd keeps only the result, not the log2 C levels of blocks): with
X = (I + A)^-1, dX = -X dA X, hence dL/dA = -X^T (dL/dX) X^T, kept on the strict lower triangle (the only part
of A that is read).
"""

from __future__ import annotations

import torch
from torch import Tensor


def _block_inverse(A: Tensor) -> Tensor:
    C = A.shape[-1]
    lead = A.shape[:-2]
    if C & (C - 1):
        eye = torch.eye(C, dtype=A.dtype, device=A.device)
        return torch.linalg.solve_triangular(A, eye.expand(*lead, C, C), upper=False, unitriangular=True)
    inv = torch.ones(*lead, C, 1, 1, dtype=A.dtype, device=A.device)  # inverses of the 1 x 1 diagonal blocks
    s = 1
    while s < C:
        nb = C // (2 * s)
        # the 2s x 2s diagonal blocks of A: [..., nb, 2s, 2s]
        blocks = torch.diagonal(A.reshape(*lead, nb, 2 * s, nb, 2 * s), dim1=-4, dim2=-2).movedim(-1, -3)
        L21 = blocks[..., s:, :s]
        pair = inv.reshape(*lead, nb, 2, s, s)
        inv11, inv22 = pair[..., 0, :, :], pair[..., 1, :, :]
        X21 = -(inv22 @ L21) @ inv11
        top = torch.cat([inv11, torch.zeros_like(inv11)], dim=-1)
        bottom = torch.cat([X21, inv22], dim=-1)
        inv = torch.cat([top, bottom], dim=-2)  # [..., nb, 2s, 2s]
        s *= 2
    return inv.reshape(*lead, C, C)


class _UnitLowerInverse(torch.autograd.Function):
    @staticmethod
    def forward(ctx, A: Tensor) -> Tensor:
        X = _block_inverse(A)
        ctx.save_for_backward(X)
        return X

    @staticmethod
    def backward(ctx, dX: Tensor) -> Tensor:
        (X,) = ctx.saved_tensors
        Xt = X.transpose(-1, -2)
        return torch.tril(-(Xt @ dX @ Xt), diagonal=-1)


def unit_lower_inverse(A: Tensor) -> Tensor:
    """(I + A)^-1 for A [..., C, C] strictly lower triangular (the diagonal and upper part are ignored)."""
    if torch.is_grad_enabled() and A.requires_grad:
        return _UnitLowerInverse.apply(A)
    return _block_inverse(A)
