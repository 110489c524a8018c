"""Inverse of a batch of unit lower-triangular matrices (the UT transform's T), for many small systems at once.

(I + A)^-1 for strictly-lower A [..., C, C] (C a power of two), by recursive block inversion (bottom-up):
    [[L11, 0], [L21, L22]]^-1 = [[L11^-1, 0], [-L22^-1 L21 L11^-1, L22^-1]]
The BASE x BASE diagonal blocks are inverted by one batched triangular solve (for tiny blocks, a batched matmul
costs more in overhead than in arithmetic), then each level doubles the block size with two batched matmuls over
all blocks of that size, written into one output (no concatenations). On CPU at C = 64 this takes about 60 % of
the time of ``torch.linalg.solve_triangular`` on the whole matrices, and about 60 % of the time of recursing
from 1 x 1 blocks. C that is not a power of two (or below BASE) uses ``solve_triangular`` directly.

Backward (hand-written, so autograd keeps only the result, not the levels of blocks): with
X = (I + A)^-1, dX = -X dA X, hence dL/dA = -X^T (dL/dX) X^T, kept on the strict lower triangle (the only part
of A that is read).
"""

from __future__ import annotations

import torch
from torch import Tensor


BASE = 16  # diagonal blocks solved directly


def _solve(A: Tensor) -> Tensor:
    C = A.shape[-1]
    eye = torch.eye(C, dtype=A.dtype, device=A.device).expand(A.shape)
    return torch.linalg.solve_triangular(A, eye, upper=False, unitriangular=True)  # reads the strict lower part


def _blocks(x: Tensor, size: int) -> Tensor:
    """The size x size diagonal blocks of x [..., C, C] as a view [..., C // size, size, size]."""
    nb = x.shape[-1] // size
    return torch.diagonal(x.view(*x.shape[:-2], nb, size, nb, size), dim1=-4, dim2=-2).movedim(-1, -3)


def _block_inverse(A: Tensor) -> Tensor:
    C = A.shape[-1]
    if C & (C - 1) or C <= BASE:
        return _solve(A)
    A = A.contiguous()
    X = torch.zeros_like(A)  # the upper triangle stays zero
    _blocks(X, BASE).copy_(_solve(_blocks(A, BASE)))
    s = BASE
    while s < C:
        XX, AA = _blocks(X, 2 * s), _blocks(A, 2 * s)
        # lower-left block of each 2s x 2s diagonal block: -L22^-1 L21 L11^-1
        XX[..., s:, :s] = -(XX[..., s:, s:] @ AA[..., s:, :s]) @ XX[..., :s, :s]
        s *= 2
    return X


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
