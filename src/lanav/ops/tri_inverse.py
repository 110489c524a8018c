"""Inverse of a batch of unit lower-triangular matrices with batched matmuls only (the UT transform's T).

(I + A)^-1 for strictly-lower A [..., C, C], by recursive block inversion (bottom-up, log2 C levels):
    [[L11, 0], [L21, L22]]^-1 = [[L11^-1, 0], [-L22^-1 L21 L11^-1, L22^-1]]
starting from 1 x 1 diagonal blocks (inverse 1). Each level is two batched matmuls over all blocks of
that size, so autograd and any device work without a triangular-solve kernel; on CPU this is much faster
than ``torch.linalg.solve_triangular`` for many small systems. C that is not a power of two falls back to
``solve_triangular``.
"""

from __future__ import annotations

import torch
from torch import Tensor


def unit_lower_inverse(A: Tensor) -> Tensor:
    """(I + A)^-1 for A [..., C, C] strictly lower triangular (the diagonal and upper part are ignored)."""
    C = A.shape[-1]
    lead = A.shape[:-2]
    eye = torch.eye(C, dtype=A.dtype, device=A.device)
    if C & (C - 1):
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
